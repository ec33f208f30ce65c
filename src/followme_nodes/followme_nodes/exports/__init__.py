"""Exports of a recorded flight for other tools: KML, GeoJSON, ns-2, BonnMotion and CSV.

:func:`export_bag` reads the bag's vehicle odometry (:mod:`.tracks`) and writes one format.
"""
from __future__ import annotations

from pathlib import Path

from .geo import write_geojson, write_kml
from .mobility import bonnmotion_params, write_bonnmotion, write_ns2
from .table import write_csv
from .tracks import ExportError, ExportTracks, load_tracks

# format -> file suffix of its default output
SUFFIXES = {"kml": ".kml", "geojson": ".geojson", "ns2": ".ns_movements", "bonnmotion": ".movements", "csv": ".csv"}
FORMATS = tuple(SUFFIXES)


def write_tracks(tracks: ExportTracks, fmt: str, out: Path, three_d: bool = False) -> list[Path]:
    """Write ``tracks`` as ``fmt`` to ``out``; returns the files written (BonnMotion adds ``.params``)."""
    if fmt == "kml":
        write_kml(tracks, out)
    elif fmt == "geojson":
        write_geojson(tracks, out)
    elif fmt in ("ns2", "bonnmotion", "csv"):
        with open(out, "w", newline="") as f:
            if fmt == "ns2":
                write_ns2(tracks, f)
            elif fmt == "csv":
                write_csv(tracks, f)
            else:
                write_bonnmotion(tracks, f, three_d=three_d)
        if fmt == "bonnmotion":
            params = out.with_suffix(".params")
            params.write_text(bonnmotion_params(tracks, three_d=three_d))
            return [out, params]
    else:
        raise ExportError(f"unknown export format {fmt!r} (choose {', '.join(FORMATS)})")
    return [out]


def export_bag(bag: str | Path, fmt: str, out: str | Path | None = None, rate_hz: float | None = None,
               three_d: bool = False) -> list[Path]:
    """Export the FollowMe bag ``bag`` as ``fmt`` (one of :data:`FORMATS`) to ``out`` (default: the
    bag's name with the format's suffix), at most ``rate_hz`` samples a second per UAV."""
    if fmt not in SUFFIXES:
        raise ExportError(f"unknown export format {fmt!r} (choose {', '.join(FORMATS)})")
    if rate_hz is not None and not rate_hz > 0:
        raise ExportError(f"the export rate must be a positive number of Hz, got {rate_hz}")
    target = Path(out) if out is not None else Path(bag).with_suffix(SUFFIXES[fmt])
    if not target.parent.is_dir():
        raise ExportError(f"{target}: the folder {target.parent} does not exist")
    tracks = load_tracks(bag).resampled(rate_hz)
    return write_tracks(tracks, fmt, target, three_d=three_d)


__all__ = ["FORMATS", "SUFFIXES", "ExportError", "ExportTracks", "export_bag", "load_tracks", "write_tracks"]
