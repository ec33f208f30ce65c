"""Vectorised ArduCopter-like dynamics for N multicopters.

Frames and units: positions ENU metres (x east, y north, z up) about the
mission origin, velocities ENU m/s, yaw is COMPASS radians (0 = north,
clockwise, as MAVLink), time in seconds of simulated time.

Structure (per step, all vehicles at once, no per-vehicle Python loop):

1. planner: per mode, a kinematic desired state (position ``pd``, velocity
   ``vd``, acceleration ``ad``) - GUIDED (4.7 jerk-limited shaping or 3.5
   AC_WPNav leg restart), LOITER (stick -> acceleration with drag and brake),
   BRAKE/LAND/hold (velocity shaped to zero);
2. position controller (PSC): position P, velocity PI plus acceleration
   feed-forward, lean-angle limit;
3. airframe: thrust tilt follows the command with a first-order lag, drag
   ``c1*v + c2*v|v|`` against the air-relative velocity (fitted per profile),
   vertical channel with its own lag, ground contact.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from followme_core.headings import body_to_map, map_to_body

from . import kernels as K
from .drive import SnapshotClock, Snapshots, StickSchedule, snapshot_capacity
from .modes import Mode
from .noise import GpsNoise, Wind
from .params import FirmwareProfile, load_profile
from .rc import climb_rate_demand, sticks
from .shaping import inv_sqrt_controller, limit_norm, norm2, sqrt_controller, tilt_heading_change, wrap_pi

GRAVITY = 9.80665
LIFTOFF_MARGIN_US = 50.0
LOITER_CORRECTION_SPEED = 2.0  # m/s, 4.x AC_Loiter's LOITER_VEL_CORRECTION_MAX (200 cm/s)
Index = int | Sequence[int] | np.ndarray | slice

_GUIDED = int(Mode.GUIDED)
# GUIDED sub-modes (the ``sub`` column)
SUB_POS, SUB_TAKEOFF, SUB_POSVEL = K.SUB_POS, K.SUB_TAKEOFF, K.SUB_POSVEL

# planner group ids
_G_NONE, _G_GUIDED, _G_TAKEOFF, _G_LOITER, _G_BRAKE, _G_LAND, _G_RTL = range(7)


BACKENDS = ("auto", "numpy", "numba")

# column views of the packed state (kernels.py layout): (attribute, first column, width)
_F_VIEWS = (("pos", K.POS, 3), ("vel", K.VEL, 3), ("yaw", K.YAW, 1), ("yaw_rate", K.YAW_RATE, 1),
            ("ground_z", K.GROUND_Z, 1), ("home", K.HOME, 3), ("_acc_thr", K.ACC_THR, 2),
            ("_acc_f", K.ACC_F, 2), ("_vi", K.VI, 2), ("_lim", K.LIM, 2), ("pd", K.PD, 2),
            ("vd", K.VD, 2), ("ad", K.AD, 2), ("zd", K.ZD, 1), ("vzd", K.VZD, 1), ("tgt", K.TGT, 3),
            ("tgt_v", K.TGT_V, 3), ("tgt_t", K.TGT_T, 1), ("tgt_yaw", K.TGT_YAW, 1),
            ("_org", K.ORG, 2), ("_u", K.U, 2), ("_L", K.LEN, 1), ("_tdes", K.TDES, 1),
            ("_lspd", K.LSPD, 1), ("_wp_upd", K.WP_UPD, 1), ("rc", K.RC, 4),
            ("_pred_acc", K.PRED_ACC, 2), ("_brk_acc", K.BRK_ACC, 1), ("_brk_t", K.BRK_T, 1),
            ("_noise", K.NOISE, 3), ("_gps_x", K.GPS_X, 3), ("_wind_mean", K.WIND_MEAN, 3),
            ("_perr", K.PERR, 2), ("_verr", K.VERR, 2),
            ("_gust_x", K.GUST_X, 2), ("_w", K.WIND, 3))
_B_VIEWS = (("armed", K.ARMED), ("landed", K.LANDED), ("has_yaw", K.HAS_YAW))
_I_VIEWS = (("mode", K.MODE), ("sub", K.SUB))
_VIEW_NAMES = frozenset([v[0] for v in _F_VIEWS] + [v[0] for v in _B_VIEWS] + [v[0] for v in _I_VIEWS])
_R_CHUNK = 32768          # random draws buffered per kernel call: steps * n <= this


def _pos_part(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Component of rows of ``v`` along unit rows ``u`` where positive (k, 2)."""
    c = np.maximum(v[:, 0] * u[:, 0] + v[:, 1] * u[:, 1], 0.0)
    return u * c[:, None]


def _unlimit(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Remove from ``v`` its positive component along the saturation direction ``u``."""
    return v - _pos_part(v, u)


def _limit_correction(ac: np.ndarray, vc: np.ndarray, a_lim: float) -> np.ndarray:
    """Limit the velocity-correcting accelerations ``ac`` (k,2) m/s^2 for velocity inputs ``vc``
    (k,2) m/s as AP_Math shape_vel_accel_xy: where the along-``vc`` part dominates, the cross
    part is limited to a_lim/sqrt(2) and the along part to what is left of a_lim; elsewhere
    (or for a zero ``vc``) the vector is limited in magnitude."""
    spd = norm2(vc)
    u = vc / np.maximum(spd, 1e-9)[:, None]
    along = ac[:, 0] * u[:, 0] + ac[:, 1] * u[:, 1]
    cross = ac - u * along[:, None]
    split = (spd > 0.0) & (along * along > cross[:, 0] ** 2 + cross[:, 1] ** 2)
    if not split.any():
        return limit_norm(ac, a_lim)
    cross = limit_norm(cross, K.CORNER_ACCEL_RATIO * a_lim)
    along_max = np.sqrt(np.maximum(a_lim * a_lim - (cross[:, 0] ** 2 + cross[:, 1] ** 2), 0.0))
    kept = cross + u * np.clip(along, -along_max, along_max)[:, None]
    return np.where(split[:, None], kept, limit_norm(ac, a_lim))


def airframe_drag(vair: np.ndarray, psi: np.ndarray, c1: float, c2: float) -> np.ndarray:
    """Horizontal drag deceleration (k,2) ENU m/s^2 of air-relative velocities ``vair`` (k,2)
    ENU m/s at compass headings ``psi`` (k,) rad: ``c1·v`` (rotor momentum drag, the same in
    every direction) plus ``c2·u|u|`` on each body axis' air speed u (right, forward), as
    SITL's airframe (``SIM_Frame``) takes its quadratic drag.  Along a body axis it is
    c1·v + c2·v|v|; flying diagonally across the axes the quadratic part is 1/√2 of that."""
    body = map_to_body(vair, psi)
    return c1 * vair + body_to_map(c2 * body * np.abs(body), psi)


def _pitch_roll(a: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The NED Euler pitch and roll (rad) whose thrust gives the horizontal accelerations ``a``
    (k,2) ENU m/s^2 at compass headings ``psi`` (k,) rad: forward a = -g·tanθ, right
    a = g·tanφ/cosθ."""
    body = map_to_body(a, psi)
    rgt, fwd = body[:, 0], body[:, 1]
    th = -np.arctan(fwd / GRAVITY)
    return th, np.arctan(rgt * np.cos(th) / GRAVITY)


class SwarmModel:
    """N ArduCopter-like multicopters stepped together.

    Args:
        n: number of vehicles.
        profile: :class:`FirmwareProfile` (default ``load_profile("arducopter-4.7")``).
        dt: fixed step, s (0.02 = 50 Hz, the SITL recording rate).
        seed: RNG seed for GPS noise and gusts.
        initial_positions: ``(n, 3)`` ENU m. z = 0 is the ground; a vehicle
            starting above 0.5 m starts armed, flying, in GUIDED holding there.
        initial_yaw: ``(n,)`` compass rad.
        gps_noise_std_m: std of the (correlated) GPS/EKF position error, m.
            The controllers fly on the noisy estimate, as the firmware does.
        wind_enu_mps: constant wind ``(3,)`` or ``(n, 3)`` ENU m/s (direction the air moves to).
        params_override: ArduCopter parameters (firmware units) to override.
        wind_gust_std_mps, wind_gust_tau_s: horizontal gust std and correlation time.
        backend: ``"numba"`` (compiled per-step kernel, ``kernels.py``), ``"numpy"`` (the
            vectorised reference implementation) or ``"auto"`` (default: numba if it
            imports; the environment variable ``FOLLOWME_VEHICLE_BACKEND`` = numpy/numba
            overrides ``"auto"``).  Both give the same trajectories (to ~1e-12 m).

    The state arrays (``pos``, ``vel``, ``yaw``, ``yaw_rate``, ``armed``, ``landed``,
    ``mode``, ...) are plain writable numpy arrays (column views of packed
    per-vehicle arrays); writes into them between steps are used by the next step.
    Assigning a new array to one of them copies the values in.  The firmware
    constants are read once, at construction.
    """

    def __init__(self, n: int, profile: FirmwareProfile | None = None, dt: float = 0.02,
                 seed: int = 0, initial_positions: np.ndarray | None = None,
                 initial_yaw: np.ndarray | None = None, gps_noise_std_m: float = 0.0,
                 wind_enu_mps: np.ndarray | None = None,
                 params_override: Mapping[str, float] | None = None,
                 wind_gust_std_mps: float = 0.0, wind_gust_tau_s: float = 5.0,
                 backend: str = "auto") -> None:
        self.n = int(n)
        self.dt = float(dt)
        prof = profile if profile is not None else load_profile()
        self.profile = prof.with_params(params_override)
        self._rng = np.random.default_rng(seed)
        self.time = 0.0
        self._load_constants()

        n = self.n
        # Packed per-vehicle state (layout in kernels.py): the public and private arrays
        # below are column views of F (float64), B (bool) and I (int64), so that the
        # compiled kernel gets three arrays and callers' in-place writes are seen by it.
        self.backend = self._resolve_backend(backend)
        if self.backend == "numba":
            # row per vehicle (C order): the kernel's loop reads one vehicle's state contiguously
            self._F = np.zeros((n, K.NF))
            self._B = np.zeros((n, K.NB), bool)
            self._I = np.zeros((n, K.NI), np.int64)
        else:
            # column per quantity (Fortran order): numpy's whole-swarm operations run on
            # contiguous columns, as with separate arrays
            self._F = np.zeros((K.NF, n)).T
            self._B = np.zeros((K.NB, n), bool).T
            self._I = np.zeros((K.NI, n), np.int64).T
        self._bind_views()
        if initial_positions is not None:
            self.pos[:] = np.array(initial_positions, float).reshape(n, 3)
        if initial_yaw is not None:
            self.yaw[:] = np.array(initial_yaw, float).reshape(n) % (2 * np.pi)
        self.home[:] = self.pos
        air = self.pos[:, 2] > 0.5
        self.armed[:] = air
        self.landed[:] = ~air
        self.mode[:] = np.where(air, int(Mode.GUIDED), int(Mode.STABILIZE))

        # _acc_thr: horizontal thrust acceleration (tilt), ENU m/s^2; _acc_f: filtered
        # acceleration command (3.5 PSC); _vi: velocity-loop integrator, m/s^2; _lim: unit
        # direction of lean saturation (0 if none)
        self._any_lim = False
        self._lim_was = False
        # desired (kinematic) position/velocity/accel pd, vd, ad, zd, vzd; GUIDED target tgt,
        # tgt_v, tgt_t, tgt_yaw, has_yaw; sub: GUIDED sub-mode (SUB_POS position, SUB_TAKEOFF
        # takeoff, SUB_POSVEL the 3.5 position + velocity controller)
        self.pd[:] = self.pos[:, :2]
        self.zd[:] = self.pos[:, 2]
        self.tgt[:] = self.pos
        self.tgt_yaw[:] = self.yaw
        # 3.5 AC_WPNav leg state
        self._org[:] = self.pos[:, :2]
        self._wp_upd[:] = -1e9
        # LOITER state: RC override PWM (roll, pitch, throttle, yaw)
        self.rc[:] = 1500.0
        # noise and wind: the Gauss-Markov states live in F too
        self._gps = GpsNoise(n, gps_noise_std_m, self._rng)
        self._gps_on = gps_noise_std_m > 0
        self._wind = Wind(n, wind_enu_mps, wind_gust_std_mps, wind_gust_tau_s, self._rng)
        self._gps_x[:] = self._gps.proc.x
        self._gps.proc.x = self._gps_x
        self._wind_mean[:] = self._wind.mean
        self._wind.mean = self._wind_mean
        self._gust_x[:] = self._wind.gust.x
        self._wind.gust.x = self._gust_x
        self._dirty = True
        self._groups: dict = {}
        self._snap = b""
        self._init_backend()

    def _bind_views(self) -> None:
        F, B, I = self._F, self._B, self._I
        for name, col, w in _F_VIEWS:
            object.__setattr__(self, name, F[:, col:col + w] if w > 1 else F[:, col])
        for name, col in _B_VIEWS:
            object.__setattr__(self, name, B[:, col])
        for name, col in _I_VIEWS:
            object.__setattr__(self, name, I[:, col])

    def __getstate__(self) -> dict:
        # views would be pickled as independent copies: rebuild them from the packed arrays
        d = {k: v for k, v in self.__dict__.items() if k not in _VIEW_NAMES and k not in ("_kern", "_snap_buf")}
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._bind_views()
        self._gps.proc.x = self._gps_x
        self._wind.mean = self._wind_mean
        self._wind.gust.x = self._gust_x
        object.__setattr__(self, "_kern", K.step_kernel if self.backend == "numba" else None)

    def __setattr__(self, name, value) -> None:
        # the state arrays are views into the packed arrays the kernel reads: assigning
        # a new array copies it in instead of detaching the attribute from the kernel
        if name in _VIEW_NAMES:
            cur = self.__dict__.get(name)
            if cur is not None:
                if value is not cur:
                    cur[...] = value
                return
        object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ backend
    @staticmethod
    def _resolve_backend(backend: str) -> str:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
        if backend == "auto":
            env = os.environ.get("FOLLOWME_VEHICLE_BACKEND", "").strip().lower()
            backend = env if env in ("numpy", "numba") else ("numba" if K.AVAILABLE else "numpy")
        if backend == "numba" and not K.AVAILABLE:
            raise ImportError("backend='numba' needs numba (pip install numba)")
        return backend

    def _init_backend(self) -> None:
        self._kern = K.step_kernel if self.backend == "numba" else None
        self._P = self._kernel_params()
        self._S = np.zeros(K.NS)
        self._gust_on = self._wind.active and self._wind.gust.std > 0
        self._random = bool(self._gps_on or self._gust_on)
        self._R0 = np.zeros((1, 1, 5))
        self._no_yaw = np.zeros(0)
        self._R_steps = max(1, _R_CHUNK // max(self.n, 1))
        self._R = np.zeros((self._R_steps, self.n, 5)) if self._random and self._kern is not None else self._R0

    def _kernel_params(self) -> np.ndarray:
        """The constants vector ``P`` of kernels.py, computed with the same float operations as
        the numpy backend (so both backends use bit-identical constants)."""
        P = np.zeros(K.NP)
        p = self.profile.p
        P[K.P_DT] = self.dt
        for idx, name in ((K.P_V_MAX, "v_max"), (K.P_A_MAX, "a_max"), (K.P_JERK, "jerk"),
                          (K.P_V_UP, "v_up"), (K.P_V_DN, "v_dn"), (K.P_A_Z, "a_z"),
                          (K.P_KP_POS, "kp_pos"), (K.P_KP_VEL, "kp_vel"), (K.P_KI_VEL, "ki_vel"),
                          (K.P_I_MAX, "i_max"), (K.P_KP_Z, "kp_z"), (K.P_A_LEAN, "a_lean"),
                          (K.P_LOIT_SPEED, "loit_speed"), (K.P_LOIT_ACC, "loit_acc"),
                          (K.P_BRK_ACC, "brk_acc"), (K.P_BRK_JERK, "brk_jerk"),
                          (K.P_BRK_DELAY, "brk_delay"), (K.P_LOIT_ANG, "loit_ang"),
                          (K.P_PILOT_YRATE, "pilot_yrate"), (K.P_LAND_SPEED, "land_speed"),
                          (K.P_LAND_SPEED_HIGH, "land_speed_high"), (K.P_LAND_ALT_LOW, "land_alt_low"),
                          (K.P_YAW_SLEW, "yaw_slew"), (K.P_YAW_ACC, "yaw_acc"), (K.P_YAW_P, "yaw_p"),
                          (K.P_GUID_TIMEOUT, "guid_timeout"), (K.P_WP_YAW, "wp_yaw"),
                          (K.P_RTL_ALT, "rtl_alt"), (K.P_C1, "c1"), (K.P_C2, "c2"),
                          (K.P_ATT_ALPHA, "att_alpha"), (K.P_Z_ALPHA, "z_alpha"),
                          (K.P_TC_ALPHA, "tc_alpha"), (K.P_ACCF_ALPHA, "accf_alpha"),
                          (K.P_LEASH, "leash"), (K.P_SLOW_DIST, "slow_dist"),
                          (K.P_LOIT_LEASH, "loit_leash")):
            P[idx] = getattr(self, name)
        P[K.P_WPNAV35] = 1.0 if self.wpnav35 else 0.0
        P[K.P_TILT_HEADING] = 1.0 if self.tilt_heading else 0.0
        P[K.P_LEASH2] = self.leash ** 2
        P[K.P_LOIT_DRAG] = GRAVITY * np.tan(self.loit_ang)
        P[K.P_VT_LO] = -max(self.v_dn, self.land_speed_high) - 1.0
        P[K.P_VT_HI] = self.v_up + 1.0
        for ch, (ia, idup, ib, iddn) in ((1, (K.P_RC1_A, K.P_RC1_DUP, K.P_RC1_B, K.P_RC1_DDN)),
                                         (2, (K.P_RC2_A, K.P_RC2_DUP, K.P_RC2_B, K.P_RC2_DDN)),
                                         (4, (K.P_RC4_A, K.P_RC4_DUP, K.P_RC4_B, K.P_RC4_DDN))):
            lo, trim, hi, dz = (p(f"RC{ch}_MIN"), p(f"RC{ch}_TRIM"), p(f"RC{ch}_MAX"), p(f"RC{ch}_DZ"))
            P[ia] = trim + dz
            P[idup] = max(hi - (trim + dz), 1.0)
            P[ib] = trim - dz
            P[iddn] = max((trim - dz) - lo, 1.0)
        lo, hi, dz3 = p("RC3_MIN"), p("RC3_MAX"), p("RC3_DZ")
        P[K.P_RC3_A] = lo + dz3
        P[K.P_RC3_D] = max(hi - (lo + dz3), 1.0)
        up = p("PILOT_SPEED_UP") / 100.0
        P[K.P_CL_UP] = up
        P[K.P_CL_DN] = p("PILOT_SPEED_DN") / 100.0 or up
        dz = p("THR_DZ") / 1000.0
        P[K.P_CL_HI_A] = 0.5 + dz
        P[K.P_CL_HI_D] = 1.0 - (0.5 + dz)
        P[K.P_CL_LO_A] = 0.5 - dz
        gm = self._gps.proc
        P[K.P_GPS_ON] = 1.0 if self._gps_on else 0.0
        phi = np.exp(-self.dt / gm.tau)
        P[K.P_GPS_PHI] = phi
        P[K.P_GPS_C] = gm.std * np.sqrt(1.0 - phi * phi)
        gu = self._wind.gust
        P[K.P_WIND_ON] = 1.0 if self._wind.active else 0.0
        P[K.P_GUST_ON] = 1.0 if (self._wind.active and gu.std > 0) else 0.0
        phi = np.exp(-self.dt / gu.tau)
        P[K.P_GUST_PHI] = phi
        P[K.P_GUST_C] = gu.std * np.sqrt(1.0 - phi * phi)
        return P

    # ------------------------------------------------------------------ constants
    def _load_constants(self) -> None:
        p = self.profile.p
        a = self.profile.airframe
        self.v_max = p("WPNAV_SPEED") / 100.0
        self.a_max = p("WPNAV_ACCEL") / 100.0
        self.jerk = p("PSC_JERK_XY", 5.0)
        self.v_up = p("WPNAV_SPEED_UP") / 100.0
        self.v_dn = p("WPNAV_SPEED_DN") / 100.0
        self.a_z = p("WPNAV_ACCEL_Z") / 100.0
        self.kp_pos = p("PSC_POSXY_P")
        self.kp_vel = p("PSC_VELXY_P")
        self.ki_vel = p("PSC_VELXY_I")
        self.i_max = p("PSC_VELXY_IMAX") / 100.0
        self.kp_z = p("PSC_POSZ_P")
        self.lean_max = np.radians(p("ANGLE_MAX") / 100.0)
        self.a_lean = GRAVITY * np.tan(self.lean_max)
        self.loit_speed = p("LOIT_SPEED") / 100.0
        self.loit_acc = p("LOIT_ACC_MAX") / 100.0
        self.brk_acc = p("LOIT_BRK_ACCEL") / 100.0
        self.brk_jerk = p("LOIT_BRK_JERK") / 100.0
        self.brk_delay = p("LOIT_BRK_DELAY")
        lam = p("LOIT_ANG_MAX", 0.0)
        # LOIT_ANG_MAX is in degrees in ArduCopter 4.x (AC_Loiter::_angle_max_deg); 0: 2/3 of ANGLE_MAX
        self.loit_ang = np.radians(lam) if lam > 0 else self.lean_max * 2.0 / 3.0
        self.pilot_acc_z = p("PILOT_ACCEL_Z", 250.0) / 100.0
        self.pilot_yrate = np.radians(p("PILOT_Y_RATE", 202.5))
        self.land_speed = p("LAND_SPEED") / 100.0
        hs = p("LAND_SPEED_HIGH", 0.0) / 100.0
        self.land_speed_high = hs if hs > 0 else self.v_dn
        self.land_alt_low = p("LAND_ALT_LOW") / 100.0
        self.yaw_slew = np.radians(p("ATC_SLEW_YAW") / 100.0)
        self.yaw_acc = np.radians(p("ATC_ACCEL_Y_MAX") / 100.0)
        self.yaw_p = p("ATC_ANG_YAW_P")
        self.guid_timeout = p("GUID_TIMEOUT")
        self.wp_yaw = p("WP_YAW_BEHAVIOR")
        self.rtl_alt = p("RTL_ALT") / 100.0
        self.c1 = a["drag_lin_per_s"]
        self.c2 = a["drag_quad_per_m"]
        self.setpoint_latency_s = float(a.get("setpoint_latency_s", 0.0))
        self.att_alpha = 1.0 - np.exp(-self.dt / a["att_tau_s"])
        self.z_alpha = 1.0 - np.exp(-self.dt / a["vel_z_tau_s"])
        self.tc_alpha = 1.0 - np.exp(-self.dt / max(p("ATC_INPUT_TC", 0.15), 1e-3))
        fhz = p("PSC_ACC_XY_FILT", 0.0)
        self.accf_alpha = 1.0 - np.exp(-self.dt * 2 * np.pi * fhz) if fhz > 0 else 1.0
        self.wpnav35 = self.profile.planner == "wpnav35"
        # 4.x attitude input: thrust vector + body-frame yaw rate (3.5: Euler angles + Euler yaw rate)
        self.tilt_heading = not self.wpnav35
        # 3.5 leash and slow-down distance (AC_WPNav)
        # (4.x: the same is the largest error GUIDED's position controller keeps, AC_P_2D's
        # error_max from its correction limits WPNAV_SPEED and WPNAV_ACCEL)
        self.leash = inv_sqrt_controller(self.v_max, self.kp_pos, self.a_max)
        # 4.x AC_Loiter's correction limits (LOITER): 2 m/s and LOIT_ACC_MAX
        self.loit_leash = inv_sqrt_controller(LOITER_CORRECTION_SPEED, self.kp_pos, self.loit_acc)
        self.slow_dist = self.v_max ** 2 / (4 * self.a_max)

    def set_params(self, params: Mapping[str, float]) -> None:
        """Set ArduCopter parameters (firmware units) in flight, as PARAM_SET does: the
        constants derived from them apply from the next step.  The parameters are the swarm's;
        LOITER's (LOIT_*, PILOT_Y_RATE) only act on vehicles flown in LOITER (the master)."""
        self.profile = self.profile.with_params(params)
        self._load_constants()
        self._P = self._kernel_params()
        self._dirty = True

    # ------------------------------------------------------------------ helpers
    def _idx(self, idx: Index) -> np.ndarray:
        if isinstance(idx, slice):
            return np.arange(self.n)[idx]
        return np.atleast_1d(np.asarray(idx, dtype=np.int64))

    def _reset_planner(self, i: np.ndarray) -> None:
        """Start a planner from the current (estimated) state of vehicles ``i``."""
        est = self.pos[i] + self._noise[i]
        self.pd[i] = est[:, :2]
        self.vd[i] = self.vel[i, :2]
        self.ad[i] = 0.0
        self.zd[i] = est[:, 2]
        self.vzd[i] = self.vel[i, 2]
        self._brk_acc[i] = 0.0
        self._brk_t[i] = self.time
        self._pred_acc[i] = 0.0
        self._dirty = True

    def measured_pos(self, i: int | None = None) -> np.ndarray:
        """Position as the vehicle reports it (GPS/EKF estimate): ``(n, 3)`` ENU m, or ``(3,)``
        for vehicle ``i``."""
        if i is None:
            return self.pos + self._noise
        return self.pos[i] + self._noise[i]

    # ------------------------------------------------------------------ commands
    def arm(self, idx: Index) -> None:
        """Arm vehicles (only those landed; airborne ones are already armed)."""
        i = self._idx(idx)
        self.armed[i] = True
        self._dirty = True

    def disarm(self, idx: Index) -> None:
        """Disarm vehicles. An airborne vehicle disarmed falls (motors stop)."""
        i = self._idx(idx)
        self.armed[i] = False
        self._dirty = True

    def set_mode(self, idx: Index, mode: int | Mode) -> None:
        """Change flight mode (ArduCopter numbers); planners restart from the current state."""
        i = self._idx(idx)
        m = int(mode)
        if m not in {int(x) for x in Mode}:
            raise ValueError(f"unsupported mode {m}")
        self.mode[i] = m
        self.sub[i] = SUB_POS
        self._reset_planner(i)
        est = self.pos[i] + self._noise[i]
        self.tgt[i] = est
        self.tgt_v[i] = 0.0
        self.has_yaw[i] = False
        self._wp_upd[i] = -1e9
        if m == Mode.GUIDED and self.wpnav35:
            self._new_leg(i, est[:, :2])

    def takeoff(self, idx: Index, alt_m: float | np.ndarray) -> None:
        """GUIDED takeoff to ``alt_m`` metres above the current ground, climbing at WPNAV_SPEED_UP.

        Switches to GUIDED if needed; vehicles must be armed (disarmed ones are ignored).
        """
        i = self._idx(idx)
        i = i[self.armed[i]]
        if i.size == 0:
            return
        notg = i[self.mode[i] != Mode.GUIDED]
        if notg.size:
            self.set_mode(notg, Mode.GUIDED)
        self.landed[i] = False
        self.sub[i] = SUB_TAKEOFF
        self._reset_planner(i)
        self.tgt[i, :2] = self.pos[i, :2] + self._noise[i, :2]
        self.tgt[i, 2] = self.ground_z[i] + np.broadcast_to(np.asarray(alt_m, float), i.shape)
        self.tgt_v[i] = 0.0
        self._dirty = True

    def land(self, idx: Index) -> None:
        """LAND mode: hold xy, descend at LAND_SPEED_HIGH (WPNAV_SPEED_DN if 0) above
        LAND_ALT_LOW, LAND_SPEED below; disarm on touchdown."""
        self.set_mode(idx, Mode.LAND)
        # already on the ground: LAND's touchdown check passes at once and the motors disarm
        i = self._idx(idx)
        self.armed[i[self.landed[i]]] = False

    def hold(self, idx: Index) -> None:
        """BRAKE: stop as fast as the lean limit allows and hold position and altitude."""
        self.set_mode(idx, Mode.BRAKE)

    def set_rc(self, idx: Index, pwm: np.ndarray) -> None:
        """RC override, ``(k, 4)`` PWM µs in RCMAP order roll, pitch, throttle, yaw (used in LOITER)."""
        i = self._idx(idx)
        self.rc[i] = np.asarray(pwm, float).reshape(len(i), 4)

    def set_position_target(self, idx: Index, pos_enu: np.ndarray, vel_enu: np.ndarray | None = None,
                            yaw: np.ndarray | None = None) -> None:
        """GUIDED position target (MAVLink type_mask 3576), or position+velocity (3520).

        Args:
            idx: vehicle index or index array (k vehicles).
            pos_enu: ``(k, 3)`` ENU m.
            vel_enu: ``(k, 3)`` ENU m/s feed-forward, or None for position only.
            yaw: ``(k,)`` compass rad, or None (yaw follows WP_YAW_BEHAVIOR).
        Ignored for vehicles not in GUIDED.  On the 3.5 profile a position-only target
        restarts the AC_WPNav leg from the current position target, and a target with a
        velocity runs 3.5's position + velocity controller (``_plan_posvel35``).

        A target reaches the autopilot's controller ``setpoint_latency_s`` (the profile's
        airframe constant: MAVLink link and scheduler) after it is sent, and is then taken
        as the position of that moment; with a velocity, it is applied now at
        ``pos - vel * latency``, the same target from the moment it arrives on (GUIDED
        propagates it by its velocity).
        """
        if vel_enu is not None and self.setpoint_latency_s > 0.0:
            pos_enu = np.asarray(pos_enu, float) - np.asarray(vel_enu, float) * self.setpoint_latency_s
        if self._kern is not None:
            i = np.ascontiguousarray(self._idx(idx))
            k = i.shape[0]
            pos = np.ascontiguousarray(pos_enu, dtype=float).reshape(k, 3)
            vel = pos if vel_enu is None else np.ascontiguousarray(vel_enu, dtype=float).reshape(k, 3)
            yw = self._no_yaw if yaw is None else np.ascontiguousarray(yaw, dtype=float).reshape(k)
            if K.set_target_kernel(i, pos, vel, yw, vel_enu is not None, yaw is not None, self.time,
                                   self._F, self._B, self._I, self._P):
                self._dirty = True
            return
        i = self._idx(idx)
        g = self.mode[i] == _GUIDED
        if not g.all():
            i = i[g]
            pos_enu = np.asarray(pos_enu, float).reshape(-1, 3)[g]
            vel_enu = None if vel_enu is None else np.asarray(vel_enu, float).reshape(-1, 3)[g]
            yaw = None if yaw is None else np.asarray(yaw, float).reshape(-1)[g]
        if i.size == 0:
            return
        pos_enu = np.asarray(pos_enu, float).reshape(len(i), 3)
        self.tgt[i] = pos_enu
        if vel_enu is None:
            self.tgt_v[i] = 0.0
        else:
            self.tgt_v[i] = np.asarray(vel_enu, float).reshape(len(i), 3)
        self.tgt_t[i] = self.time
        if yaw is None:
            self.has_yaw[i] = False
        else:
            self.tgt_yaw[i] = np.asarray(yaw, float).reshape(len(i)) % (2 * np.pi)
            self.has_yaw[i] = True
        sub = SUB_POSVEL if (self.wpnav35 and vel_enu is not None) else SUB_POS
        if (self.sub[i] != sub).any():
            self.sub[i] = sub
            self._dirty = True
        if self.wpnav35 and vel_enu is None:
            self._new_leg(i, pos_enu[:, :2])

    # ------------------------------------------------------------------ 3.5 AC_WPNav
    def _new_leg(self, i: np.ndarray, dest: np.ndarray) -> None:
        """AC_WPNav::set_wp_destination: origin = current position target if the
        planner ran in the last second, else the stopping point; the leg's speed
        restarts at the vehicle's speed along the new track."""
        recent = (self.time - self._wp_upd[i]) < 1.0
        v = self.vel[i, :2]
        est = self.pos[i, :2] + self._noise[i, :2]
        sp = norm2(v)
        stop = est + v * (sp / (2 * self.a_max))[:, None]
        org = np.where(recent[:, None], self.pd[i], stop)
        d = dest - org
        L = norm2(d)
        u = d / np.maximum(L, 1e-9)[:, None]
        self._org[i] = org
        self._u[i] = u
        self._L[i] = L
        self._tdes[i] = 0.0
        self._lspd[i] = np.clip(np.einsum("ij,ij->i", v, u), 0.0, self.v_max)
        self._wp_upd[i] = self.time
        self.pd[i] = org
        self.vd[i] = 0.0
        self.ad[i] = 0.0

    def _plan_wpnav35(self, g, est_xy: np.ndarray) -> None:
        dt = self.dt
        org, u = self._org[g], self._u[g]
        rel = est_xy[g] - org
        cov = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1]
        terr = norm2(rel - u * cov[:, None])
        slack = np.sqrt(np.maximum(self.leash ** 2 - terr ** 2, 0.0))
        tdes = self._tdes[g]
        reached = tdes > cov + slack
        v = self.vel[g, :2]
        sa = v[:, 0] * u[:, 0] + v[:, 1] * u[:, 1]
        lin_v = self.a_max / self.kp_pos
        ls = np.where(reached, self._lspd[g], self._lspd[g] + 2.0 * self.a_max * dt)
        ls = np.clip(ls, 0.0, self.v_max)
        dist = self._L[g] - tdes
        slow = np.maximum(np.sqrt(4 * self.a_max * np.maximum(dist, 0)), 0.5)
        ls = np.where(dist <= self.slow_dist, np.minimum(ls, slow), ls)
        ls = np.where(np.abs(sa) < lin_v, np.clip(ls, sa - lin_v, sa + lin_v), ls)
        ls = np.where(sa < -lin_v, 0.0, ls)
        tdes = np.where(reached, tdes, np.minimum(tdes + ls * dt, self._L[g]))
        self._lspd[g] = ls
        self._tdes[g] = tdes
        self._wp_upd[g] = self.time
        self.pd[g] = org + u * tdes[:, None]
        self.vd[g] = 0.0
        self.ad[g] = 0.0

    def _plan_guided35(self, g, est_xy: np.ndarray) -> None:
        """3.5 GUIDED: the AC_WPNav leg for position targets, the position + velocity
        controller for targets with a velocity."""
        idx = np.arange(self.n)[g]
        pv = self.sub[idx] == SUB_POSVEL
        if pv.any():
            self._plan_posvel35(idx[pv])
            idx = idx[~pv]
        if idx.size:
            self._plan_wpnav35(idx, est_xy)

    def _plan_posvel35(self, g) -> None:
        """3.5 guided_posvel_control_run: the target's velocity (zeroed once no target came for
        GUID_TIMEOUT) moves the position target on; AC_PosControl then takes that position
        with the velocity as feed-forward (XY_MODE_POS_AND_VEL_FF), its ``desired_vel_to_pos``
        first stepping the position on by one more ``dt`` of it.  No acceleration feed-forward
        and no leash on the target (the controller limits the error it acts on, not the
        target).  ENU m, m/s."""
        dt = self.dt
        live = (self.time - self.tgt_t[g]) < self.guid_timeout
        tv = self.tgt_v[g, :2] * live[:, None]
        self.tgt[g, :2] += tv * dt
        self.pd[g] = self.tgt[g, :2] + tv * dt
        self.vd[g] = tv
        self.ad[g] = 0.0

    # ------------------------------------------------------------------ 4.7 shaping
    def _shape_accel(self, g, vc: np.ndarray, a_lim: float) -> None:
        """AP_Math shape_vel_accel_xy: the jerk-limited acceleration ``ad`` toward velocity
        ``vc`` (k,2) m/s.  The correction is limited to ``a_lim`` m/s^2 as the firmware does:
        when it lies mostly along ``vc``, the cross-track part keeps up to a_lim/sqrt(2) and
        the along-track part gets what is left; otherwise, its magnitude."""
        dt, j = self.dt, self.jerk
        vd, ad = self.vd[g], self.ad[g]
        ve = vc - vd
        dv = norm2(ve)
        ac = ve * (sqrt_controller(dv, j / a_lim, j, dt) / np.maximum(dv, 1e-9))[:, None]
        # (4.x AP_Math; the 3.5 profile keeps a magnitude limit)
        ac = limit_norm(ac, a_lim) if self.wpnav35 else _limit_correction(ac, vc, a_lim)
        ad = ad + limit_norm(ac - ad, j * dt)
        if self._any_lim and self.wpnav35:
            ad = _unlimit(ad, self._lim[g])
        self.ad[g] = ad

    def _advance_desired(self, g) -> None:
        """AP_Math update_pos_vel_accel_xy: (pd, vd) one step on along ``ad``.  On 4.x, while the
        position controller is saturated (limit vector ``_lim``), a step of the desired position
        that would go along the limit while the position error also does is not taken, nor a
        step of the desired velocity that would do so while the velocity error does (and the
        desired velocity is not against the limit): the desired state waits for the vehicle
        instead of running ahead of it (the 3.5 profile takes the limit off the acceleration)."""
        dt = self.dt
        vd, ad = self.vd[g], self.ad[g]
        dp = vd * dt + 0.5 * dt * dt * ad
        dv = ad * dt
        if self._any_lim and not self.wpnav35:
            lim = self._lim[g]

            def along(a: np.ndarray) -> np.ndarray:
                return a[:, 0] * lim[:, 0] + a[:, 1] * lim[:, 1]

            hold_p = (along(dp) > 0.0) & (along(self._perr[g]) > 0.0)
            hold_v = (along(dv) > 0.0) & (along(self._verr[g]) > 0.0) & (along(vd) >= 0.0)
            dp = np.where(hold_p[:, None], 0.0, dp)
            dv = np.where(hold_v[:, None], 0.0, dv)
        self.pd[g] += dp
        self.vd[g] = vd + dv

    def _shape(self, g, vc: np.ndarray, a_lim: float) -> None:
        """Jerk-limited shaping of (pd, vd, ad) toward velocity ``vc`` (k,2), the desired state
        then stepped on by the new acceleration (hold, brake and land planners)."""
        self._shape_accel(g, vc, a_lim)
        self._advance_desired(g)

    def _plan_pva(self, g) -> None:
        """4.x GUIDED, in AC_PosControl::input_pos_vel_accel_NE's order: the desired state is
        stepped to now, shaped toward the target as it is now, then the target is propagated
        by its velocity; the position controller then tracks the desired state of now.  (A
        target propagated before shaping and a desired state stepped past now put the vehicle
        2·v·dt ahead of a moving target at 50 Hz, where the firmware's 400 Hz loop is 2·v·2.5 ms.)"""
        dt = self.dt
        self._advance_desired(g)
        tv = self.tgt_v[g, :2]
        if self._any_vel:
            live = (self.time - self.tgt_t[g]) < self.guid_timeout
            tv = tv * live[:, None]
        e = self.tgt[g, :2] - self.pd[g]
        d = norm2(e)
        vm = np.minimum(sqrt_controller(d, self.kp_pos, 0.5 * self.a_max, dt), self.v_max)
        vc = e * (vm / np.maximum(d, 1e-9))[:, None] + tv
        self._shape_accel(g, vc, self.a_max)
        if self._any_vel:
            self.tgt[g, :2] += tv * dt

    def _plan_loiter(self, g) -> None:
        """4.x AC_Loiter: sticks -> lean -> accel, predicted by the attitude input
        shaper, with speed-proportional drag and the sticks-centred brake."""
        dt = self.dt
        r, p, thr, y = sticks(self.rc[g], self.profile)
        ang = self.loit_ang
        ra, pa = r * ang, p * ang
        tot = np.hypot(ra, pa)
        sc = np.where(tot > ang, ang / np.maximum(tot, 1e-9), 1.0)
        ra, pa = ra * sc, pa * sc
        fwd = -GRAVITY * np.tan(pa)
        right = GRAVITY * np.tan(ra)
        sy, cy = np.sin(self.yaw[g]), np.cos(self.yaw[g])
        a_des = np.stack([fwd * sy + right * cy, fwd * cy - right * sy], axis=1)
        a_des = limit_norm(a_des, self.loit_acc)
        pred = self._pred_acc[g] + (a_des - self._pred_acc[g]) * self.tc_alpha
        self._pred_acc[g] = pred
        if self._any_lim:
            pred = _unlimit(pred, self._lim[g])
        vdl = self.vd[g] + pred * dt
        sp = norm2(vdl)
        unit = vdl / np.maximum(sp, 1e-9)[:, None]
        drag = GRAVITY * np.tan(ang) * sp / self.loit_speed
        centred = (r == 0.0) & (p == 0.0)
        bt = np.where(centred, self._brk_t[g], self.time)
        self._brk_t[g] = bt
        on = centred & (self.time - bt > self.brk_delay)
        btgt = np.where(on, np.clip(sqrt_controller(sp, self.kp_vel * 0.5, self.brk_acc, dt), 0.0, self.brk_acc), 0.0)
        ba = self._brk_acc[g]
        ba = ba + np.clip(btgt - ba, -self.brk_jerk * dt, self.brk_jerk * dt)
        self._brk_acc[g] = ba
        sp2 = np.minimum(np.maximum(sp - (drag + ba) * dt, 0.0), self.loit_speed)
        vdl = unit * sp2[:, None]
        step = vdl * dt
        if self._any_lim:
            lim = self._lim[g]
            ahead = ((self.pd[g] - self.pos[g, :2]) * lim).sum(axis=1) > 0.0
            step = np.where(ahead[:, None], _unlimit(step, lim), step)
        self.pd[g] += step
        self.vd[g] = vdl
        self.ad[g] = a_des - unit * ba[:, None]
        # vertical and yaw demands
        self._loit_vz = climb_rate_demand(thr, self.profile)
        self._loit_yr = y * self.pilot_yrate

    # ------------------------------------------------------------------ grouping
    def _regroup(self) -> None:
        flying = self.armed & ~self.landed
        kind = np.full(self.n, _G_NONE)
        m = self.mode
        kind[flying & (m == Mode.GUIDED) & (self.sub != SUB_TAKEOFF)] = _G_GUIDED
        kind[flying & (m == Mode.GUIDED) & (self.sub == SUB_TAKEOFF)] = _G_TAKEOFF
        kind[flying & (m == Mode.LOITER)] = _G_LOITER
        kind[flying & ((m == Mode.BRAKE) | (m == Mode.STABILIZE) | (m == Mode.ALT_HOLD))] = _G_BRAKE
        kind[flying & (m == Mode.LAND)] = _G_LAND
        kind[flying & (m == Mode.RTL)] = _G_RTL

        def sel(mask):
            c = int(mask.sum())
            if c == 0:
                return None
            if c == self.n:
                return slice(None)
            return np.flatnonzero(mask)

        self._kind = kind
        self._groups = {k: sel(kind == k) for k in range(1, 7)}
        self._fly = sel(flying)
        self._falling = sel(~self.armed & ~self.landed)
        self._any_vel = True
        self._dirty = False
        self._snap = self._B[:, :2].tobytes() + self._I.tobytes()

    # ------------------------------------------------------------------ step
    def _loiter_liftoff(self) -> None:
        """LOITER take-off: an armed copter on the ground leaves it once the throttle stick is
        above the mid-stick deadzone (THR_DZ 100 = ±50 µs about 1500), as ArduCopter does."""
        waiting = self.armed & self.landed
        if not waiting.any():  # the usual case once airborne: two tiny array ops, no more
            return
        lift = waiting & (self.mode == Mode.LOITER) & (self.rc[:, 2] > 1500.0 + LIFTOFF_MARGIN_US)
        if lift.any():
            self.landed[lift] = False

    def step(self, k: int = 1) -> None:
        """Advance ``k`` fixed steps of ``dt`` seconds (commands and sticks held)."""
        k = int(k)
        self._loiter_liftoff()
        kern = self._kern
        if kern is None:
            for _ in range(k):
                self._step_once()
        elif not self._random:
            self.time = kern(k, self.time, self._F, self._B, self._I, self._P, self._S, self._R0)
        else:
            while k > 0:
                kk = min(k, self._R_steps)
                self.time = kern(kk, self.time, self._F, self._B, self._I, self._P, self._S, self._draw(kk))
                k -= kk

    def advance(self, k: int, sticks: StickSchedule | None = None,
                clock: SnapshotClock | None = None) -> Snapshots:
        """Advance ``k`` steps like :meth:`step`, applying ``sticks`` as their samples fall due and
        copying the state out whenever a ``clock`` stream fires (see :mod:`.drive`).  Both
        schedules are updated in place (cursor, next times); returns the snapshots taken, as
        views of a buffer that the next call overwrites (copy what you keep)."""
        k = int(k)
        clock = clock if clock is not None else SnapshotClock()
        # one buffer for the model's life: fresh memory costs page faults on every call
        need = snapshot_capacity(k, self.dt, clock)
        snaps = self.__dict__.get("_snap_buf")
        if snaps is None or len(snaps) < need:
            snaps = Snapshots.empty(max(need, 2 * len(snaps) if snaps is not None else 64), self.n)
            object.__setattr__(self, "_snap_buf", snaps)
        count = np.zeros(1, np.int64)
        self._loiter_liftoff()
        if sticks is not None:
            row, rc_t, rc_pwm, start, cur = sticks.row, sticks.t, sticks.pwm, float(sticks.start), sticks.cursor
        else:
            row, rc_t, rc_pwm, start, cur = -1, self._no_yaw, np.zeros((0, 4)), 0.0, np.zeros(1, np.int64)
        if self._kern is None:  # numpy reference: the same schedule, one step at a time
            for _ in range(k):
                if row >= 0:
                    c = int(np.searchsorted(rc_t, self.time - start, side="right"))
                    if c > cur[0]:
                        self.rc[row] = rc_pwm[c - 1]
                        cur[0] = c
                self._loiter_liftoff()
                self._step_once()
                kind = 0
                for q in range(len(clock.next)):
                    if self.time + 1e-9 >= clock.next[q]:
                        kind |= 1 << q
                        clock.next[q] = self.time + clock.period[q]
                if kind:
                    if count[0] < len(snaps):
                        K.take_snapshot(self._F, self._B, self.time, kind, int(count[0]), snaps.t, snaps.kind,
                                      snaps.pos, snaps.vel, snaps.yaw, snaps.yaw_rate, snaps.landed)
                    count[0] += 1
            return snaps.head(min(int(count[0]), len(snaps)))
        while True:
            kk = min(k, self._R_steps) if self._random else k
            R = self._draw(kk) if self._random else self._R0
            self.time = K.drive_kernel(kk, self.time, self._F, self._B, self._I, self._P, self._S, R, self._random,
                                     row, rc_t, rc_pwm, start, cur, LIFTOFF_MARGIN_US, clock.next, clock.period,
                                     count, snaps.t, snaps.kind, snaps.pos, snaps.vel, snaps.yaw, snaps.yaw_rate,
                                     snaps.landed)
            k -= kk
            if k <= 0:  # k = 0 still calls the kernel once: warm_up() loads it before a flight
                break
        if count[0] > len(snaps):  # pragma: no cover - snapshot_capacity bounds the rows
            raise RuntimeError(f"snapshot buffer too small: {int(count[0])} > {len(snaps)}")
        return snaps.head(int(count[0]))

    def warm_up(self) -> None:
        """Load the compiled kernels now (from numba's cache, ~0.3 s), not in the first step."""
        if self._kern is not None:
            self.advance(0, StickSchedule(0, np.zeros(1), np.full((1, 4), 1500.0), start=np.inf),
                         SnapshotClock())
            self.step(0)

    def _draw(self, k: int) -> np.ndarray:
        """Standard normal draws for ``k`` steps, ``(k, n, 5)``, in the numpy backend's order
        (per step: GPS ``(n, 3)`` then gusts ``(n, 2)``)."""
        R = self._R[:k]
        n, rng = self.n, self._rng
        if self._gps_on and self._gust_on:
            for s in range(k):
                R[s, :, :3] = rng.standard_normal((n, 3))
                R[s, :, 3:] = rng.standard_normal((n, 2))
        elif self._gps_on:
            R[:, :, :3] = rng.standard_normal((k, n, 3))
        else:
            R[:, :, 3:] = rng.standard_normal((k, n, 2))
        return R

    def _flags_changed(self) -> bool:
        """Did armed/landed/mode/sub change since the groups were built (e.g. a caller wrote
        ``landed[i] = False`` for a LOITER take-off)?"""
        return self._B[:, :2].tobytes() + self._I.tobytes() != self._snap

    def _step_once(self) -> None:
        """One step of the numpy reference backend."""
        if self._dirty or self._flags_changed():
            self._regroup()
        dt = self.dt
        if self._gps_on:
            self._noise[:] = self._gps.step(dt)
        if self._wind.active:
            self._w[:] = self._wind.step(dt)
        G = self._groups
        est_xy = self.pos[:, :2] + self._noise[:, :2] if self._gps_on else self.pos[:, :2]
        # ---- horizontal planners
        g = G[_G_GUIDED]
        if g is not None:
            if self.wpnav35:
                self._plan_guided35(g, est_xy)
            else:
                self._plan_pva(g)
        for key in (_G_TAKEOFF, _G_RTL):
            g = G[key]
            if g is not None:
                if key == _G_RTL:
                    self._rtl_update(g)
                self._plan_pva_hold(g)
        for key, a_lim in ((_G_BRAKE, 7.5), (_G_LAND, self.brk_acc)):
            g = G[key]
            if g is not None:
                self._shape(g, np.zeros((self.n, 2))[g], a_lim)
        gl = G[_G_LOITER]
        if gl is not None:
            self._plan_loiter(gl)
        fl = self._fly
        if fl is not None:
            self._vertical(G, gl)
            self._psc(fl, est_xy)
            self._yaw(G, gl)
        if self._falling is not None:
            self._fall(self._falling)
        self._ground(G)
        self.time += dt

    def _plan_pva_hold(self, g) -> None:
        e = self.tgt[g, :2] - self.pd[g]
        d = norm2(e)
        vm = np.minimum(sqrt_controller(d, self.kp_pos, 0.5 * self.a_max, self.dt), self.v_max)
        self._shape(g, e * (vm / np.maximum(d, 1e-9))[:, None], self.a_max)

    def _rtl_update(self, g) -> None:
        i = np.arange(self.n)[g]
        self.tgt[i, :2] = self.home[i, :2]
        self.tgt[i, 2] = np.maximum(self.tgt[i, 2], self.rtl_alt)
        climbing = self.pos[i, 2] < self.rtl_alt - 0.5
        self.tgt[i[climbing], :2] = self.pd[i[climbing]]
        done = (norm2(self.pos[i, :2] - self.home[i, :2]) < 1.0) & (norm2(self.vel[i, :2]) < 0.3)
        if done.any():
            self.set_mode(i[done], Mode.LAND)

    def _vertical(self, G, gl) -> None:
        dt = self.dt
        fl = self._fly
        # vertical speed demand per group
        vzc = np.zeros(self.n)
        err = self.tgt[:, 2] - self.zd
        vpos = np.sign(err) * sqrt_controller(np.abs(err), self.kp_z, self.a_z, dt)
        vzc[:] = np.clip(vpos, -self.v_dn, self.v_up)
        for key in (_G_BRAKE,):
            g = G[key]
            if g is not None:
                vzc[g] = 0.0
        if gl is not None:
            vzc[gl] = self._loit_vz
        g = G[_G_LAND]
        if g is not None:
            h = self.pos[g, 2] - self.ground_z[g]
            vzc[g] = -np.where(h > self.land_alt_low, self.land_speed_high, self.land_speed)
        a_lim = self.a_z
        self.vzd += np.clip(vzc - self.vzd, -a_lim * dt, a_lim * dt)
        self.zd += self.vzd * dt
        z = self.pos[fl, 2] + self._noise[fl, 2]
        vt = self.kp_z * (self.zd[fl] - z) + self.vzd[fl]
        vt = np.clip(vt, -max(self.v_dn, self.land_speed_high) - 1.0, self.v_up + 1.0)
        vz = self.vel[fl, 2]
        vz = vz + (vt - vz) * self.z_alpha
        self.vel[fl, 2] = vz
        self.pos[fl, 2] += vz * dt

    def _psc(self, fl, est_xy: np.ndarray) -> None:
        """Position controller and airframe response for flying vehicles."""
        dt = self.dt
        ep = self.pd[fl] - est_xy[fl]
        if self.wpnav35:
            d = norm2(ep)
            d = np.minimum(d, self.leash)
            vm = sqrt_controller(d, self.kp_pos, self.a_max, dt)
            vt = ep * (vm / np.maximum(norm2(ep), 1e-9))[:, None] + self.vd[fl]
            # 3.5 pos_to_rate_xy: the correction plus the feed-forward held to WPNAV_SPEED
            # (a no-op on AC_WPNav legs, whose correction at the leash is that speed)
            vt = limit_norm(vt, self.v_max)
        else:
            ep, vm = self._position_correction(fl, ep, est_xy)
            vt = ep * vm[:, None] + self.vd[fl]
        v = self.vel[fl, :2]
        ev = vt - v
        self._perr[fl] = ep   # the errors' directions, for the next step's limit (4.x)
        self._verr[fl] = ev
        vi = limit_norm(self._vi[fl] + self.ki_vel * dt * ev, self.i_max)
        self._vi[fl] = vi
        acmd = self.kp_vel * ev + vi + self.ad[fl]
        an = norm2(acmd)
        sat = an > self.a_lean
        self._any_lim = bool(sat.any())
        if self._any_lim:
            # direction the demand is saturated in: planners stop pushing that way
            # (the firmware's limit vector / anti-windup)
            self._lim[fl] = acmd * (sat / np.maximum(an, 1e-9))[:, None]
            acmd = acmd * np.minimum(1.0, self.a_lean / np.maximum(an, 1e-9))[:, None]
        elif self._lim_was:
            self._lim[:] = 0.0
        self._lim_was = self._any_lim
        if self.accf_alpha < 1.0:
            af = self._acc_f[fl]
            acmd = af + (acmd - af) * self.accf_alpha
            self._acc_f[fl] = acmd
        at0 = self._acc_thr[fl].copy()  # (a view when fl is a slice)
        at = at0 + (acmd - at0) * self.att_alpha
        self._acc_thr[fl] = at
        if self.tilt_heading:
            self._heading_from_tilt(fl, at0, at)
        vair = v - self._w[fl, :2] if self._wind.active else v
        acc = at - airframe_drag(vair, self.yaw[fl], self.c1, self.c2)
        v = v + acc * dt
        self.vel[fl, :2] = v
        self.pos[fl, :2] += v * dt

    def _position_correction(self, fl, ep: np.ndarray, est_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """4.x AC_P_2D ``update_all``: the position error ``ep`` (k,2) m is limited to the mode's
        leash, the desired position pulled back to the vehicle to match (the firmware moves its
        target), and the correction speed is the square-root controller of the error with the
        mode's correction acceleration (LOIT_ACC_MAX in LOITER, else WPNAV_ACCEL; BRAKE's own
        limits, its entry speed and 7.5 m/s^2, are left at GUIDED's).
        Returns the limited error and the speed per metre of it (1/s)."""
        loit = self._kind[fl] == _G_LOITER
        leash = np.where(loit, self.loit_leash, self.leash)
        d = norm2(ep)
        over = d > leash
        if over.any():
            ep = ep * np.minimum(1.0, leash / np.maximum(d, 1e-9))[:, None]
            self.pd[fl] = np.where(over[:, None], est_xy[fl] + ep, self.pd[fl])
            d = np.minimum(d, leash)
        acc = np.where(loit, self.loit_acc, self.a_max)
        return ep, sqrt_controller(d, self.kp_pos, acc, self.dt) / np.maximum(d, 1e-9)

    def _heading_from_tilt(self, fl, at0: np.ndarray, at1: np.ndarray) -> None:
        """The heading a tilt change carries with it (4.x): the attitude controller tilts the
        thrust vector with body roll and pitch rates and takes the pilot's yaw as a body-frame
        rate, so with no body yaw rate the NED Euler heading moves by dθ·tanφ/cosθ as the
        airframe goes from tilt ``at0`` to ``at1`` (thrust accelerations, ENU m/s^2).  It is
        zero while roll or pitch stays zero; the yaw controllers that hold a heading (GUIDED,
        BRAKE, LAND, RTL) take it back, LOITER's rate input keeps it.  On ArduCopter 4.7 SITL
        this reproduces the LOITER master's desired heading (DataFlash ATT.DesYaw) about its
        10 s mean to a correlation of 1.00 (0.10° std, 0.58° drift in 150 s)."""
        psi = self.yaw[fl]
        th0, ph0 = _pitch_roll(at0, psi)
        th1, ph1 = _pitch_roll(at1, psi)
        self.yaw[fl] = (psi + tilt_heading_change(th0, ph0, th1, ph1)) % (2 * np.pi)

    def _yaw(self, G, gl) -> None:
        dt = self.dt
        fl = self._fly
        ytgt = self.tgt_yaw
        g = G[_G_GUIDED]
        if g is not None and self.wp_yaw != 0:
            vdg = self.vd[g]
            if self.wpnav35:
                vdg = self.vel[g, :2]
            spd = norm2(vdg)
            face = (spd > 1.0) & ~self.has_yaw[g]
            if face.any():
                brg = np.arctan2(vdg[:, 0], vdg[:, 1]) % (2 * np.pi)
                ytgt = ytgt.copy()
                cur = ytgt[g]
                ytgt[g] = np.where(face, brg, cur)
                self.tgt_yaw[g] = ytgt[g]
        err = wrap_pi(ytgt[fl] - self.yaw[fl])
        rc = np.sign(err) * sqrt_controller(np.abs(err), self.yaw_p, self.yaw_acc, dt)
        rc = np.clip(rc, -self.yaw_slew, self.yaw_slew)
        if gl is not None:
            full = np.zeros(self.n)
            full[fl] = rc
            full[gl] = self._loit_yr
            rc = full[fl]
        yr = self.yaw_rate[fl]
        yr = yr + np.clip(rc - yr, -self.yaw_acc * dt, self.yaw_acc * dt)
        self.yaw_rate[fl] = yr
        self.yaw[fl] = (self.yaw[fl] + yr * dt) % (2 * np.pi)
        if gl is not None:
            self.tgt_yaw[gl] = self.yaw[gl]

    def _fall(self, g) -> None:
        dt = self.dt
        self.vel[g, 2] -= GRAVITY * dt
        self.vel[g, :2] *= 1.0 - 0.3 * dt
        self.pos[g] += self.vel[g] * dt

    def _ground(self, G) -> None:
        below = self.pos[:, 2] <= self.ground_z
        if not below.any():
            return
        touch = below & ~self.landed
        self.pos[below, 2] = self.ground_z[below]
        if touch.any():
            descending = touch & ((self.mode == Mode.LAND) | ~self.armed | (self.vel[:, 2] <= 0.0))
            # a vehicle climbing away in takeoff is not landed
            descending &= ~((self.mode == Mode.GUIDED) & (self.sub == SUB_TAKEOFF))
            if descending.any():
                i = np.flatnonzero(descending)
                self.landed[i] = True
                self.vel[i] = 0.0
                self.yaw_rate[i] = 0.0
                self._acc_thr[i] = 0.0
                self._vi[i] = 0.0
                land_mode = i[(self.mode[i] == Mode.LAND) | (self.mode[i] == Mode.RTL)]
                self.armed[land_mode] = False
                self._dirty = True
        self.vel[below, 2] = np.maximum(self.vel[below, 2], 0.0)


__all__ = ["SwarmModel", "GRAVITY"]
