"""Parameter sweeps: a grid of FollowMe flights, each an independent seeded ``followme fly`` command.

A :class:`Grid` is the cartesian product of the axes formation × uavs × distance × period ×
controller × loss × firmware × seed, plus ``fixed`` options passed unchanged to every run
(``duration``, ``telemetry-hz``, ``speed``, ``dt``, ...: any ``followme fly`` flag, without the
dashes).  :func:`expand` turns it into :class:`Run` s with stable ids (readable parameters plus a
hash of everything that changes the flight), so a campaign can be resumed and two grids that share
an output folder share runs.

:class:`ResultsTable` is the campaign's ``results.csv`` (one row per finished run, appended
atomically) and :func:`markdown_summary` its table.  The runner that flies the runs lives with the
command line (``followme_nodes.sweep_runner``).
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import pathlib
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import yaml

from followme_core.formations import make_formation

from .mission import Mission, MissionError

# axis -> (fly flag, Mission field, type)
AXES: dict[str, tuple[str, str, type]] = {
    "formation": ("--formation", "formation", str),
    "uavs": ("--uavs", "uavs", int),
    "distance": ("--distance", "distance_m", float),
    "period": ("--period", "period_s", float),
    "controller": ("--controller", "controller", str),
    "loss": ("--loss", "loss", str),
    "firmware": ("--firmware", "firmware", str),
    "seed": ("--seed", "seed", int),
}
# fixed fly options that map onto Mission fields (validated here); others are checked by the CLI
FIXED_FIELDS: dict[str, tuple[str, type]] = {
    "duration": ("duration_s", float), "telemetry-hz": ("telemetry_hz", float), "speed": ("speed_mps", float),
    "dt": ("dt_s", float), "pilot": ("pilot", str), "altitude": ("altitude_m", float),
    "extra-latency": ("extra_latency_s", float), "gps-noise": ("gps_noise_m", float),
    "start-layout": ("start_layout", str), "trace": ("trace", str), "custom-formation": ("custom_formation", str),
    "record-rate": ("record_rate_hz", float),
}
ENGINES = ("batch", "ros")
SUMMARY_COLUMNS = ("sigma_mean", "sigma_max", "sigma_std", "epsilon_mean", "epsilon_max", "epsilon_std")
CSV_COLUMNS = ("id", *AXES, "fixed", "engine", "status", "ok", "returncode", *SUMMARY_COLUMNS, "collisions",
               "coordinates_missed", "sim_time_s", "wall_time_s", "real_time_factor", "finished_at", "bag")
FIRMWARE_TAG = {"arducopter-4.7": "ac47", "arducopter-3.5": "ac35"}


class SweepError(ValueError):
    """A bad grid: unknown axis or option, an impossible value, an empty axis."""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _as_list(key: str, value: Any) -> list:
    if isinstance(value, (list, tuple)):
        values = list(value)
    elif isinstance(value, str) and "," in value:
        values = [v.strip() for v in value.split(",") if v.strip()]
    else:
        values = [value]
    if not values:
        raise SweepError(f"axis '{key}' has no values")
    return values


def _convert(key: str, value: Any, typ: type) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, (dict, list)):
        raise SweepError(f"'{key}': {value!r} is not a {typ.__name__}")
    try:
        if typ is int:
            f = float(value)
            if f != int(f):
                raise ValueError
            return int(f)
        return typ(value)
    except (TypeError, ValueError):
        raise SweepError(f"'{key}': {value!r} is not a {typ.__name__}") from None


@dataclass(frozen=True)
class Run:
    """One flight of the grid: its axis values, the fixed options and the engine."""

    params: dict[str, Any]
    fixed: dict[str, Any]
    engine: str = "batch"

    @property
    def id(self) -> str:
        p = self.params
        fw = FIRMWARE_TAG.get(p["firmware"], p["firmware"])
        canon = json.dumps({"p": p, "f": self.fixed, "e": self.engine}, sort_keys=True, default=str)
        digest = hashlib.sha1(canon.encode()).hexdigest()[:6]
        return (f"{p['formation']}-n{p['uavs']}-d{_fmt(p['distance'])}-T{_fmt(p['period'])}-{p['controller']}"
                f"-{p['loss']}-{fw}-s{p['seed']}-{digest}")

    def mission(self) -> Mission:
        kw = {AXES[k][1]: v for k, v in self.params.items()}
        for k, v in self.fixed.items():
            if k in FIXED_FIELDS:
                kw[FIXED_FIELDS[k][0]] = v
        return Mission(**kw)

    def fly_args(self, bag: str | os.PathLike) -> list[str]:
        """The ``followme fly`` arguments (after ``fly``) of this run."""
        args: list[str] = []
        for k, v in self.params.items():
            args += [AXES[k][0], _fmt(v)]
        for k, v in self.fixed.items():
            if v is True:
                args.append(f"--{k}")
            elif v is not False and v is not None:
                args += [f"--{k}", _fmt(v)]
        # --insecure: a sweep reproduces the paper's protocol, and each run's bag bit for bit (an
        # authenticated flight signs with a key of its own, new at every run)
        return ["fly", *args, "--engine", self.engine, "--insecure", "--bag", str(bag), "--json", "--no-progress"]


@dataclass
class Grid:
    """``axes`` maps an axis name to its values; ``fixed`` holds options common to every run."""

    axes: dict[str, list]
    fixed: dict[str, Any] = field(default_factory=dict)
    engine: str = "batch"
    name: str = "sweep"

    @classmethod
    def from_dict(cls, data: Any, name: str = "sweep") -> Grid:
        if not isinstance(data, dict):
            raise SweepError("a grid is a mapping with 'grid:' (axes) and optional 'fixed:', 'engine:', 'name:'")
        unknown = set(data) - {"grid", "fixed", "engine", "name", "description", "out"}
        if unknown:
            raise SweepError(f"unknown grid key(s) {', '.join(sorted(map(str, unknown)))} "
                             "(use grid, fixed, engine, name, description, out)")
        axes = data.get("grid") or {}
        fixed = data.get("fixed") or {}
        if not isinstance(axes, dict) or not isinstance(fixed, dict):
            raise SweepError("'grid' and 'fixed' must be mappings")
        return cls(axes={str(k): v for k, v in axes.items()}, fixed={str(k): v for k, v in fixed.items()},
                   engine=str(data.get("engine", "batch")), name=str(data.get("name", name)))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Grid:
        p = pathlib.Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise SweepError(f"cannot read grid {p}: {exc.strerror or exc}") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "syntax error"
            raise SweepError(f"grid {p} is not valid YAML: {first}") from None
        return cls.from_dict(data, name=p.stem)

    def with_axes(self, **axes: Any) -> Grid:
        """A copy with some axes replaced (values may be lists or comma strings); None keeps an axis."""
        merged = dict(self.axes)
        merged.update({k: v for k, v in axes.items() if v is not None})
        return Grid(axes=merged, fixed=dict(self.fixed), engine=self.engine, name=self.name)


def expand(grid: Grid, validate: bool = True) -> list[Run]:
    """Every run of the grid, in axis order (formation slowest, seed fastest); duplicates dropped.

    Axes left out take the Mission default.  With ``validate`` every combination is checked by
    building its :class:`Mission` and formation, so a bad grid fails before anything flies.
    """
    unknown = set(grid.axes) - set(AXES)
    if unknown:
        raise SweepError(f"unknown axis {', '.join(sorted(unknown))} (axes: {', '.join(AXES)})")
    if grid.engine not in ENGINES:
        raise SweepError(f"unknown engine '{grid.engine}' (choose {', '.join(ENGINES)})")
    clash = set(grid.fixed) & set(AXES)
    if clash:
        raise SweepError(f"{', '.join(sorted(clash))} is an axis: put it under 'grid', not 'fixed'")
    for bad in ("bag", "json", "engine", "no-progress", "from-bag"):
        if bad in grid.fixed:
            raise SweepError(f"'{bad}' is set by the sweep itself, not in 'fixed'")
    fixed: dict[str, Any] = {}
    for k, v in grid.fixed.items():
        if k in FIXED_FIELDS and v is not None:
            v = _convert(k, v, FIXED_FIELDS[k][1])
        fixed[k] = v
    default = Mission()
    values: list[list] = []
    for k, (_flag, fname, typ) in AXES.items():
        if k in grid.axes:
            values.append([_convert(k, v, typ) for v in _as_list(k, grid.axes[k])])
        else:
            values.append([getattr(default, fname)])
    runs: list[Run] = []
    seen: set[str] = set()
    for combo in itertools.product(*values):
        run = Run(params=dict(zip(AXES, combo)), fixed=fixed, engine=grid.engine)
        if run.id in seen:
            continue
        seen.add(run.id)
        if validate:
            validate_run(run)
        runs.append(run)
    return runs


def validate_run(run: Run) -> None:
    try:
        m = run.mission()
        if m.formation != "custom":
            make_formation(m.formation, m.n_slaves, m.distance_m)
    except (MissionError, ValueError) as exc:
        raise SweepError(f"run {run.id}: {exc}") from None


# --- paths -------------------------------------------------------------------------------------

def bag_path(out: pathlib.Path, run: Run) -> pathlib.Path:
    return out / "runs" / f"{run.id}.mcap"


# --- results table -----------------------------------------------------------------------------

def _num(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4f}" if v == v else "nan"
    return str(v)


def row_from_summary(run: Run, summary: dict | None, returncode: int, bag: pathlib.Path) -> dict[str, str]:
    row = {"id": run.id, **{k: _fmt(v) for k, v in run.params.items()},
           "fixed": json.dumps(run.fixed, sort_keys=True, default=str), "engine": run.engine,
           "returncode": str(returncode), "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"), "bag": str(bag)}
    if summary is None:
        row.update(status="failed", ok="")
        return {c: row.get(c, "") for c in CSV_COLUMNS}
    row.update(status="done", ok=str(bool(summary.get("ok"))).lower())
    for metric in ("sigma", "epsilon"):
        for stat in ("mean", "max", "std"):
            row[f"{metric}_{stat}"] = _num((summary.get(metric) or {}).get(stat))
    row["collisions"] = _num(summary.get("collisions"))
    missed = summary.get("coordinates_missed") or {}
    row["coordinates_missed"] = str(sum(int(v) for v in missed.values()))
    for k in ("sim_time_s", "wall_time_s", "real_time_factor"):
        row[k] = _num(summary.get(k))
    return {c: row.get(c, "") for c in CSV_COLUMNS}


class ResultsTable:
    """``results.csv``: one row per finished run, appended atomically and flushed to disk per row."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path

    def rows(self) -> dict[str, dict[str, str]]:
        """The last row of each run id (a retried run appends a new row)."""
        if not self.path.exists():
            return {}
        out: dict[str, dict[str, str]] = {}
        with open(self.path, newline="") as f:
            for row in csv.DictReader(f):
                if row.get("id") and row.get("status"):  # a torn last line has no status
                    out[row["id"]] = row
        return out

    def append(self, row: dict[str, str]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
        new = not self.path.exists() or self.path.stat().st_size == 0
        if new:
            w.writeheader()
        w.writerow(row)
        data = buf.getvalue().encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            if not new:
                # a campaign killed mid-write may have left a line without its newline
                with open(self.path, "rb") as f:
                    f.seek(-1, os.SEEK_END)
                    if f.read(1) != b"\n":
                        data = b"\n" + data
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)


def markdown_summary(rows: Iterable[dict[str, str]], title: str = "Sweep results") -> str:
    """A markdown table of the finished rows: the axes that vary, then σ and ε (mean/max/std)."""
    rows = [r for r in rows if r.get("status") == "done"]
    lines = [f"# {title}", ""]
    if not rows:
        return "\n".join(lines + ["(no finished runs)", ""])
    varying = [a for a in AXES if len({r.get(a) for r in rows}) > 1] or ["formation"]
    constant = [f"{a}={rows[0].get(a)}" for a in AXES if a not in varying]
    fixed = rows[0].get("fixed", "{}")
    lines += [f"{len(rows)} runs; constant: {', '.join(constant)}; fixed options: `{fixed}`.", "",
              "σ, ε: mean / max / std across slaves of each slave's time-mean error (m), the paper's layout.", ""]
    head = [*varying, "σ mean", "σ max", "σ std", "ε mean", "ε max", "ε std", "ok", "collisions", "RTF"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))

    def key(r: dict) -> tuple:
        out = []
        for a in varying:
            v = r.get(a, "")
            try:
                out.append((0, float(v), ""))
            except ValueError:
                out.append((1, 0.0, v))
        return tuple(out)

    for r in sorted(rows, key=key):
        cells = [r.get(a, "") for a in varying]
        for c in SUMMARY_COLUMNS:
            try:
                cells.append(f"{float(r[c]):.2f}")
            except (KeyError, ValueError):
                cells.append("")
        rtf = r.get("real_time_factor", "")
        cells += [r.get("ok", ""), r.get("collisions", ""), f"{float(rtf):.0f}" if rtf else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
