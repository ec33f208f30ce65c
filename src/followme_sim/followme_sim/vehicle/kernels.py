"""Compiled (numba) per-step kernel of :class:`~followme_sim.vehicle.model.SwarmModel`.

The kernel is a line-by-line scalar port of the numpy reference in ``model.py``:
one loop over vehicles inside the kernel, scalar math inside, the same
operations in the same order (so results agree with the numpy backend to a few
ULP: only ``tan``/``sin``/``cos``/``atan2`` may round differently, numpy's SIMD
versions against libm).

State lives in three packed per-vehicle arrays owned by the model, whose
columns are exposed as the model's public arrays (``pos = F[:, POS:POS+3]``
etc.), so writes by callers between steps are seen by the next step:

* ``F`` float64 ``(n, NF)``: the columns below;
* ``B`` bool ``(n, NB)``: armed, landed, has_yaw;
* ``I`` int64 ``(n, NI)``: mode, GUIDED sub-mode.

``P`` is a float64 vector of constants (``P_*`` indices, filled by the model),
``S`` a small float64 vector of scalar state (``S_*``), ``R`` the standard
normal draws of the steps (``(k, n, 5)``: GPS x/y/z, gust x/y), drawn by the
model from its numpy Generator in the reference's order.

Without numba this module still imports (``AVAILABLE = False``); the layout
constants are used by the numpy backend too.
"""
from __future__ import annotations

import math

import numpy as np

try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba as _numba
    AVAILABLE = True
    NUMBA_VERSION = _numba.__version__
    _jit = _numba.njit(cache=True, error_model="numpy", nogil=True)
except ImportError:  # pragma: no cover
    _numba = None
    AVAILABLE = False
    NUMBA_VERSION = None

    def _jit(f):
        return f

GRAVITY = 9.80665
TWO_PI = 2.0 * math.pi
CORNER_ACCEL_RATIO = 1.0 / math.sqrt(2.0)  # AP_Math control.cpp: the cross-track share kept in a turn

# ---------------------------------------------------------------- F columns
POS, VEL, YAW, YAW_RATE, GROUND_Z, HOME = 0, 3, 6, 7, 8, 9
ACC_THR, ACC_F, VI, LIM = 12, 14, 16, 18
PD, VD, AD, ZD, VZD = 20, 22, 24, 26, 27
TGT, TGT_V, TGT_T, TGT_YAW = 28, 31, 34, 35
ORG, U, LEN, TDES, LSPD, WP_UPD = 36, 38, 40, 41, 42, 43
RC, PRED_ACC, BRK_ACC, BRK_T = 44, 48, 50, 51
NOISE, GPS_X, WIND_MEAN, GUST_X, WIND = 52, 55, 58, 61, 63
PERR, VERR = 66, 68
NF = 70
# B columns
ARMED, LANDED, HAS_YAW = 0, 1, 2
NB = 3
# I columns
MODE, SUB = 0, 1
NI = 2
# GUIDED sub-modes (I[:, SUB]): position, takeoff, 3.5 position + velocity
SUB_POS, SUB_TAKEOFF, SUB_POSVEL = 0, 1, 2
# S entries
S_ANY_LIM, S_LIM_WAS, S_CHANGED = 0, 1, 2
NS = 3

# ---------------------------------------------------------------- P entries
(P_DT, P_V_MAX, P_A_MAX, P_JERK, P_V_UP, P_V_DN, P_A_Z, P_KP_POS, P_KP_VEL, P_KI_VEL,
 P_I_MAX, P_KP_Z, P_A_LEAN, P_LOIT_SPEED, P_LOIT_ACC, P_BRK_ACC, P_BRK_JERK, P_BRK_DELAY,
 P_LOIT_ANG, P_PILOT_YRATE, P_LAND_SPEED, P_LAND_SPEED_HIGH, P_LAND_ALT_LOW, P_YAW_SLEW,
 P_YAW_ACC, P_YAW_P, P_GUID_TIMEOUT, P_WP_YAW, P_RTL_ALT, P_C1, P_C2, P_ATT_ALPHA,
 P_Z_ALPHA, P_TC_ALPHA, P_ACCF_ALPHA, P_WPNAV35, P_LEASH, P_LEASH2, P_SLOW_DIST,
 P_LOIT_DRAG, P_VT_LO, P_VT_HI,
 P_RC1_A, P_RC1_DUP, P_RC1_B, P_RC1_DDN, P_RC2_A, P_RC2_DUP, P_RC2_B, P_RC2_DDN,
 P_RC4_A, P_RC4_DUP, P_RC4_B, P_RC4_DDN, P_RC3_A, P_RC3_D,
 P_CL_UP, P_CL_DN, P_CL_HI_A, P_CL_HI_D, P_CL_LO_A,
 P_GPS_ON, P_GPS_PHI, P_GPS_C, P_WIND_ON, P_GUST_ON, P_GUST_PHI, P_GUST_C, P_TILT_HEADING,
 P_LOIT_LEASH,
 NP) = range(71)

# mode numbers (ArduCopter custom_mode, see modes.py)
M_STABILIZE, M_ALT_HOLD, M_GUIDED, M_LOITER, M_RTL, M_LAND, M_BRAKE = 0, 2, 4, 5, 6, 9, 17
# planner groups (as model.py)
K_NONE, K_GUIDED, K_TAKEOFF, K_LOITER, K_BRAKE, K_LAND, K_RTL = range(7)


# ---------------------------------------------------------------- scalar helpers
@_jit
def sqrt_ctrl(err, p, a_max, dt):
    """shaping.sqrt_controller for one non-negative error."""
    lin = a_max / (p * p)
    if err > lin:
        out = math.sqrt(2.0 * a_max * max(err - 0.5 * lin, 0.0))
    else:
        out = err * p
    cap = err / dt
    return out if out <= cap else cap


@_jit
def clip(x, lo, hi):
    """np.clip (minimum(maximum(x, lo), hi))."""
    return min(max(x, lo), hi)


@_jit
def sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@_jit
def pitch_roll(ax, ay, psi):
    """model._pitch_roll for one vehicle: the NED Euler pitch and roll (rad) whose thrust gives
    the horizontal acceleration (ax east, ay north) m/s^2 at compass heading psi."""
    fwd = ay * math.cos(psi) + ax * math.sin(psi)
    rgt = ax * math.cos(psi) - ay * math.sin(psi)
    th = -math.atan(fwd / GRAVITY)
    return th, math.atan(rgt * math.cos(th) / GRAVITY)


@_jit
def py_mod(a, b):
    """Python / numpy float modulo for b > 0 (numba's ``%`` is CPython's).  Fast paths with the
    identical result: ``a`` in [0, b) is returned as is, ``a`` in (-b, 0) gives ``a + b``
    (fmod(a, b) is then ``a`` itself, and CPython/numpy add ``b`` to it)."""
    if 0.0 <= a < b:
        return a
    if -b < a < 0.0:
        return a + b
    return a % b


@_jit
def stick_dz(pwm, a, dup, b, ddn):
    """rc.stick_norm_dz with a = trim + dz, dup = max(hi - a, 1), b = trim - dz, ddn = max(b - lo, 1)."""
    if pwm > a:
        out = (pwm - a) / dup
    elif pwm < b:
        out = (pwm - b) / ddn
    else:
        out = 0.0
    return clip(out, -1.0, 1.0)


@_jit
def reset_planner(F, i, t):
    """model._reset_planner for one vehicle."""
    F[i, PD] = F[i, POS] + F[i, NOISE]
    F[i, PD + 1] = F[i, POS + 1] + F[i, NOISE + 1]
    F[i, VD] = F[i, VEL]
    F[i, VD + 1] = F[i, VEL + 1]
    F[i, AD] = 0.0
    F[i, AD + 1] = 0.0
    F[i, ZD] = F[i, POS + 2] + F[i, NOISE + 2]
    F[i, VZD] = F[i, VEL + 2]
    F[i, BRK_ACC] = 0.0
    F[i, BRK_T] = t
    F[i, PRED_ACC] = 0.0
    F[i, PRED_ACC + 1] = 0.0


@_jit
def shape_accel(F, i, vcx, vcy, a_lim, dt, j, unlimit, split):
    """model._shape_accel: the jerk-limited acceleration ad toward velocity vc (the
    correction limited as model._limit_correction if split, else in magnitude; the limit
    vector taken off it if unlimit, the 3.5 profile while saturated)."""
    vdx = F[i, VD]
    vdy = F[i, VD + 1]
    adx = F[i, AD]
    ady = F[i, AD + 1]
    vex = vcx - vdx
    vey = vcy - vdy
    dv = math.hypot(vex, vey)
    s = sqrt_ctrl(dv, j / a_lim, j, dt) / max(dv, 1e-9)
    acx = vex * s
    acy = vey * s
    spd = math.hypot(vcx, vcy)
    ux = vcx / max(spd, 1e-9)
    uy = vcy / max(spd, 1e-9)
    along = acx * ux + acy * uy
    crx = acx - ux * along
    cry = acy - uy * along
    if split and spd > 0.0 and along * along > crx * crx + cry * cry:
        cn = math.hypot(crx, cry)
        sc = min(1.0, (CORNER_ACCEL_RATIO * a_lim) / max(cn, 1e-12))
        crx = crx * sc
        cry = cry * sc
        amax = math.sqrt(max(a_lim * a_lim - (crx * crx + cry * cry), 0.0))
        along = clip(along, -amax, amax)
        acx = crx + ux * along
        acy = cry + uy * along
    else:
        an = math.hypot(acx, acy)
        sc = min(1.0, a_lim / max(an, 1e-12))
        acx = acx * sc
        acy = acy * sc
    dx = acx - adx
    dy = acy - ady
    nn = math.hypot(dx, dy)
    sc = min(1.0, (j * dt) / max(nn, 1e-12))
    adx = adx + dx * sc
    ady = ady + dy * sc
    if unlimit:
        ux = F[i, LIM]
        uy = F[i, LIM + 1]
        c = max(adx * ux + ady * uy, 0.0)
        adx = adx - ux * c
        ady = ady - uy * c
    F[i, AD] = adx
    F[i, AD + 1] = ady


@_jit
def advance_desired(F, i, dt, hold):
    """model._advance_desired: (pd, vd) one step on along ad; if hold (4.x while saturated),
    a step along the limit vector that the position (velocity) error also points along is
    not taken."""
    h = 0.5 * dt * dt
    vdx = F[i, VD]
    vdy = F[i, VD + 1]
    adx = F[i, AD]
    ady = F[i, AD + 1]
    dpx = vdx * dt + h * adx
    dpy = vdy * dt + h * ady
    dvx = adx * dt
    dvy = ady * dt
    if hold:
        lx = F[i, LIM]
        ly = F[i, LIM + 1]
        if dpx * lx + dpy * ly > 0.0 and F[i, PERR] * lx + F[i, PERR + 1] * ly > 0.0:
            dpx = 0.0
            dpy = 0.0
        if (dvx * lx + dvy * ly > 0.0 and F[i, VERR] * lx + F[i, VERR + 1] * ly > 0.0
                and vdx * lx + vdy * ly >= 0.0):
            dvx = 0.0
            dvy = 0.0
    F[i, PD] += dpx
    F[i, PD + 1] += dpy
    F[i, VD] = vdx + dvx
    F[i, VD + 1] = vdy + dvy


@_jit
def shape(F, i, vcx, vcy, a_lim, dt, j, any_lim, split, wpnav35):
    """model._shape: shape_accel, then the desired state stepped on by the new acceleration."""
    shape_accel(F, i, vcx, vcy, a_lim, dt, j, any_lim and wpnav35, split)
    advance_desired(F, i, dt, any_lim and not wpnav35)


@_jit
def plan_pva(F, i, t, P, any_lim, propagate):
    """model._plan_pva (propagate=True: step the desired state, shape toward the target of now,
    then propagate the target) / _plan_pva_hold (False)."""
    dt = P[P_DT]
    wpnav35 = P[P_WPNAV35] != 0.0
    tvx = 0.0
    tvy = 0.0
    if propagate:
        advance_desired(F, i, dt, any_lim and not wpnav35)
        tvx = F[i, TGT_V]
        tvy = F[i, TGT_V + 1]
        if not ((t - F[i, TGT_T]) < P[P_GUID_TIMEOUT]):
            tvx = tvx * 0.0
            tvy = tvy * 0.0
    ex = F[i, TGT] - F[i, PD]
    ey = F[i, TGT + 1] - F[i, PD + 1]
    d = math.hypot(ex, ey)
    vm = min(sqrt_ctrl(d, P[P_KP_POS], 0.5 * P[P_A_MAX], dt), P[P_V_MAX])
    s = vm / max(d, 1e-9)
    if propagate:
        shape_accel(F, i, ex * s + tvx, ey * s + tvy, P[P_A_MAX], dt, P[P_JERK], any_lim and wpnav35, not wpnav35)
        F[i, TGT] += tvx * dt
        F[i, TGT + 1] += tvy * dt
    else:
        shape(F, i, ex * s, ey * s, P[P_A_MAX], dt, P[P_JERK], any_lim, not wpnav35, wpnav35)


@_jit
def plan_wpnav35(F, i, t, P, estx, esty):
    """model._plan_wpnav35 for one vehicle (3.5 AC_WPNav leg)."""
    dt = P[P_DT]
    a_max = P[P_A_MAX]
    v_max = P[P_V_MAX]
    ox = F[i, ORG]
    oy = F[i, ORG + 1]
    ux = F[i, U]
    uy = F[i, U + 1]
    rx = estx - ox
    ry = esty - oy
    cov = rx * ux + ry * uy
    terr = math.hypot(rx - ux * cov, ry - uy * cov)
    slack = math.sqrt(max(P[P_LEASH2] - terr * terr, 0.0))
    tdes = F[i, TDES]
    reached = tdes > cov + slack
    sa = F[i, VEL] * ux + F[i, VEL + 1] * uy
    lin_v = a_max / P[P_KP_POS]
    if reached:
        ls = F[i, LSPD]
    else:
        ls = F[i, LSPD] + 2.0 * a_max * dt
    ls = clip(ls, 0.0, v_max)
    L = F[i, LEN]
    dist = L - tdes
    if dist <= P[P_SLOW_DIST]:
        ls = min(ls, max(math.sqrt(4.0 * a_max * max(dist, 0.0)), 0.5))
    if abs(sa) < lin_v:
        ls = clip(ls, sa - lin_v, sa + lin_v)
    if sa < -lin_v:
        ls = 0.0
    if not reached:
        tdes = min(tdes + ls * dt, L)
    F[i, LSPD] = ls
    F[i, TDES] = tdes
    F[i, WP_UPD] = t
    F[i, PD] = ox + ux * tdes
    F[i, PD + 1] = oy + uy * tdes
    F[i, VD] = 0.0
    F[i, VD + 1] = 0.0
    F[i, AD] = 0.0
    F[i, AD + 1] = 0.0


@_jit
def plan_posvel35(F, i, t, P):
    """model._plan_posvel35 for one vehicle (3.5 position + velocity controller)."""
    dt = P[P_DT]
    tvx = F[i, TGT_V]
    tvy = F[i, TGT_V + 1]
    if not ((t - F[i, TGT_T]) < P[P_GUID_TIMEOUT]):
        tvx = tvx * 0.0
        tvy = tvy * 0.0
    F[i, TGT] += tvx * dt
    F[i, TGT + 1] += tvy * dt
    F[i, PD] = F[i, TGT] + tvx * dt
    F[i, PD + 1] = F[i, TGT + 1] + tvy * dt
    F[i, VD] = tvx
    F[i, VD + 1] = tvy
    F[i, AD] = 0.0
    F[i, AD + 1] = 0.0


@_jit
def plan_loiter(F, i, t, P, any_lim):
    """model._plan_loiter for one vehicle; returns (climb-rate demand, yaw-rate demand)."""
    dt = P[P_DT]
    r = stick_dz(F[i, RC], P[P_RC1_A], P[P_RC1_DUP], P[P_RC1_B], P[P_RC1_DDN])
    p = stick_dz(F[i, RC + 1], P[P_RC2_A], P[P_RC2_DUP], P[P_RC2_B], P[P_RC2_DDN])
    thr = clip((F[i, RC + 2] - P[P_RC3_A]) / P[P_RC3_D], 0.0, 1.0)
    y = stick_dz(F[i, RC + 3], P[P_RC4_A], P[P_RC4_DUP], P[P_RC4_B], P[P_RC4_DDN])
    ang = P[P_LOIT_ANG]
    ra = r * ang
    pa = p * ang
    tot = math.hypot(ra, pa)
    sc = ang / max(tot, 1e-9) if tot > ang else 1.0
    ra = ra * sc
    pa = pa * sc
    fwd = -GRAVITY * math.tan(pa)
    right = GRAVITY * math.tan(ra)
    yw = F[i, YAW]
    sy = math.sin(yw)
    cy = math.cos(yw)
    ax = fwd * sy + right * cy
    ay = fwd * cy - right * sy
    nn = math.hypot(ax, ay)
    s = min(1.0, P[P_LOIT_ACC] / max(nn, 1e-12))
    ax = ax * s
    ay = ay * s
    ta = P[P_TC_ALPHA]
    prx = F[i, PRED_ACC] + (ax - F[i, PRED_ACC]) * ta
    pry = F[i, PRED_ACC + 1] + (ay - F[i, PRED_ACC + 1]) * ta
    F[i, PRED_ACC] = prx
    F[i, PRED_ACC + 1] = pry
    lx = F[i, LIM]
    ly = F[i, LIM + 1]
    if any_lim:
        c = max(prx * lx + pry * ly, 0.0)
        prx = prx - lx * c
        pry = pry - ly * c
    vx = F[i, VD] + prx * dt
    vy = F[i, VD + 1] + pry * dt
    sp = math.hypot(vx, vy)
    q = max(sp, 1e-9)
    unx = vx / q
    uny = vy / q
    drag = P[P_LOIT_DRAG] * sp / P[P_LOIT_SPEED]
    centred = (r == 0.0) and (p == 0.0)
    bt = F[i, BRK_T] if centred else t
    F[i, BRK_T] = bt
    brk_acc = P[P_BRK_ACC]
    if centred and (t - bt > P[P_BRK_DELAY]):
        btgt = clip(sqrt_ctrl(sp, P[P_KP_VEL] * 0.5, brk_acc, dt), 0.0, brk_acc)
    else:
        btgt = 0.0
    ba = F[i, BRK_ACC]
    jd = P[P_BRK_JERK] * dt
    ba = ba + clip(btgt - ba, -P[P_BRK_JERK] * dt, jd)
    F[i, BRK_ACC] = ba
    sp2 = min(max(sp - (drag + ba) * dt, 0.0), P[P_LOIT_SPEED])
    vx = unx * sp2
    vy = uny * sp2
    stx = vx * dt
    sty = vy * dt
    if any_lim:
        if (F[i, PD] - F[i, POS]) * lx + (F[i, PD + 1] - F[i, POS + 1]) * ly > 0.0:
            c = max(stx * lx + sty * ly, 0.0)
            stx = stx - lx * c
            sty = sty - ly * c
    F[i, PD] += stx
    F[i, PD + 1] += sty
    F[i, VD] = vx
    F[i, VD + 1] = vy
    F[i, AD] = ax - unx * ba
    F[i, AD + 1] = ay - uny * ba
    # climb rate (rc.climb_rate_demand) and yaw rate
    if thr > P[P_CL_HI_A]:
        vz = (thr - P[P_CL_HI_A]) / P[P_CL_HI_D] * P[P_CL_UP]
    elif thr < P[P_CL_LO_A]:
        vz = (thr - P[P_CL_LO_A]) / P[P_CL_LO_A] * P[P_CL_DN]
    else:
        vz = 0.0
    return vz, y * P[P_PILOT_YRATE]


@_jit
def rtl_update(F, B, I, i, t, P):
    """model._rtl_update for one vehicle; returns True if it switched to LAND."""
    F[i, TGT] = F[i, HOME]
    F[i, TGT + 1] = F[i, HOME + 1]
    F[i, TGT + 2] = max(F[i, TGT + 2], P[P_RTL_ALT])
    if F[i, POS + 2] < P[P_RTL_ALT] - 0.5:
        F[i, TGT] = F[i, PD]
        F[i, TGT + 1] = F[i, PD + 1]
    if (math.hypot(F[i, POS] - F[i, HOME], F[i, POS + 1] - F[i, HOME + 1]) < 1.0
            and math.hypot(F[i, VEL], F[i, VEL + 1]) < 0.3):
        # set_mode(i, LAND)
        I[i, MODE] = M_LAND
        I[i, SUB] = SUB_POS
        reset_planner(F, i, t)
        for c in range(3):
            F[i, TGT + c] = F[i, POS + c] + F[i, NOISE + c]
            F[i, TGT_V + c] = 0.0
        B[i, HAS_YAW] = False
        F[i, WP_UPD] = -1e9
        return True
    return False


@_jit
def step_kernel(nsteps, t, F, B, I, P, S, R):
    """Advance all vehicles ``nsteps`` steps of ``P[P_DT]`` from time ``t``; returns the new time.

    Mirrors ``SwarmModel._step_once`` (numpy backend) exactly; ``S`` carries the
    lean-saturation flags in and out and ``S[S_CHANGED]`` is set to 1 when a
    mode/arm/land flag changed (touchdown, RTL -> LAND).
    """
    n = F.shape[0]
    dt = P[P_DT]
    wpnav35 = P[P_WPNAV35] != 0.0
    gps_on = P[P_GPS_ON] != 0.0
    wind_on = P[P_WIND_ON] != 0.0
    gust_on = P[P_GUST_ON] != 0.0
    gphi = P[P_GPS_PHI]
    gc = P[P_GPS_C]
    wphi = P[P_GUST_PHI]
    wc = P[P_GUST_C]
    kp_pos = P[P_KP_POS]
    kp_vel = P[P_KP_VEL]
    kivdt = P[P_KI_VEL] * dt
    i_max = P[P_I_MAX]
    a_lean = P[P_A_LEAN]
    kp_z = P[P_KP_Z]
    a_z = P[P_A_Z]
    yaw_acc = P[P_YAW_ACC]
    yaw_slew = P[P_YAW_SLEW]
    accf = P[P_ACCF_ALPHA]
    att = P[P_ATT_ALPHA]
    tilt_heading = P[P_TILT_HEADING] != 0.0
    z_alpha = P[P_Z_ALPHA]
    c1 = P[P_C1]
    c2 = P[P_C2]
    face_on = P[P_WP_YAW] != 0.0
    any_lim = S[S_ANY_LIM] != 0.0
    lim_was = S[S_LIM_WAS] != 0.0
    changed = False
    for s in range(nsteps):
        # ---- noise and wind (noise.GpsNoise / noise.Wind)
        if gps_on:
            for i in range(n):
                for c in range(3):
                    x = F[i, GPS_X + c] * gphi
                    x = x + R[s, i, c] * gc
                    F[i, GPS_X + c] = x
                    F[i, NOISE + c] = x * (1.5 if c == 2 else 1.0)
        if wind_on:
            for i in range(n):
                for c in range(2):
                    if gust_on:
                        g = F[i, GUST_X + c] * wphi
                        g = g + R[s, i, 3 + c] * wc
                        F[i, GUST_X + c] = g
                        F[i, WIND + c] = F[i, WIND_MEAN + c] + g
                    else:
                        F[i, WIND + c] = F[i, WIND_MEAN + c]
                F[i, WIND + 2] = F[i, WIND_MEAN + 2]
        any_fly = False
        for i in range(n):
            if B[i, ARMED] and not B[i, LANDED]:
                any_fly = True
                break
        nlim = 0   # vehicles whose lean angle saturated this step
        nchg = 0
        for i in range(n):
            armed = B[i, ARMED]
            landed = B[i, LANDED]
            flying = armed and not landed
            mode = I[i, MODE]
            kind = K_NONE
            if flying:
                if mode == M_GUIDED:
                    if I[i, SUB] == SUB_TAKEOFF:
                        kind = K_TAKEOFF
                    else:
                        kind = K_GUIDED
                elif mode == M_LOITER:
                    kind = K_LOITER
                elif mode == M_BRAKE or mode == M_STABILIZE or mode == M_ALT_HOLD:
                    kind = K_BRAKE
                elif mode == M_LAND:
                    kind = K_LAND
                elif mode == M_RTL:
                    kind = K_RTL
            estx = F[i, POS] + F[i, NOISE]
            esty = F[i, POS + 1] + F[i, NOISE + 1]
            # ---- horizontal planner
            loit_vz = 0.0
            loit_yr = 0.0
            if kind == K_GUIDED:
                if wpnav35:
                    if I[i, SUB] == SUB_POSVEL:
                        plan_posvel35(F, i, t, P)
                    else:
                        plan_wpnav35(F, i, t, P, estx, esty)
                else:
                    plan_pva(F, i, t, P, any_lim, True)
            elif kind == K_TAKEOFF:
                plan_pva(F, i, t, P, any_lim, False)
            elif kind == K_RTL:
                if rtl_update(F, B, I, i, t, P):
                    nchg += 1
                plan_pva(F, i, t, P, any_lim, False)
            elif kind == K_BRAKE:
                shape(F, i, 0.0, 0.0, 7.5, dt, P[P_JERK], any_lim, False, wpnav35)
            elif kind == K_LAND:
                shape(F, i, 0.0, 0.0, P[P_BRK_ACC], dt, P[P_JERK], any_lim, False, wpnav35)
            elif kind == K_LOITER:
                loit_vz, loit_yr = plan_loiter(F, i, t, P, any_lim)
            if any_fly:
                # ---- vertical (zd/vzd of every vehicle move while any is flying, as in numpy)
                err = F[i, TGT + 2] - F[i, ZD]
                vzc = clip(sign(err) * sqrt_ctrl(abs(err), kp_z, a_z, dt), -P[P_V_DN], P[P_V_UP])
                if kind == K_BRAKE:
                    vzc = 0.0
                elif kind == K_LOITER:
                    vzc = loit_vz
                elif kind == K_LAND:
                    if F[i, POS + 2] - F[i, GROUND_Z] > P[P_LAND_ALT_LOW]:
                        vzc = -P[P_LAND_SPEED_HIGH]
                    else:
                        vzc = -P[P_LAND_SPEED]
                vzd = F[i, VZD]
                vzd += clip(vzc - vzd, -a_z * dt, a_z * dt)
                F[i, VZD] = vzd
                F[i, ZD] += vzd * dt
            if flying:
                z = F[i, POS + 2] + F[i, NOISE + 2]
                vt = clip(kp_z * (F[i, ZD] - z) + F[i, VZD], P[P_VT_LO], P[P_VT_HI])
                vz = F[i, VEL + 2]
                vz = vz + (vt - vz) * z_alpha
                F[i, VEL + 2] = vz
                F[i, POS + 2] += vz * dt
                # ---- position controller and airframe (model._psc)
                epx = F[i, PD] - estx
                epy = F[i, PD + 1] - esty
                if wpnav35:
                    dn = math.hypot(epx, epy)
                    d = min(dn, P[P_LEASH])
                    vm = sqrt_ctrl(d, kp_pos, P[P_A_MAX], dt)
                    q = vm / max(dn, 1e-9)
                    vtx = epx * q + F[i, VD]
                    vty = epy * q + F[i, VD + 1]
                    vn = math.hypot(vtx, vty)
                    q = min(1.0, P[P_V_MAX] / max(vn, 1e-12))
                    vtx = vtx * q
                    vty = vty * q
                else:  # model._position_correction
                    if kind == K_LOITER:
                        leash = P[P_LOIT_LEASH]
                        acc = P[P_LOIT_ACC]
                    else:
                        leash = P[P_LEASH]
                        acc = P[P_A_MAX]
                    dn = math.hypot(epx, epy)
                    if dn > leash:
                        q = min(1.0, leash / max(dn, 1e-9))
                        epx = epx * q
                        epy = epy * q
                        F[i, PD] = estx + epx
                        F[i, PD + 1] = esty + epy
                        dn = min(dn, leash)
                    q = sqrt_ctrl(dn, kp_pos, acc, dt) / max(dn, 1e-9)
                    vtx = epx * q + F[i, VD]
                    vty = epy * q + F[i, VD + 1]
                vx = F[i, VEL]
                vy = F[i, VEL + 1]
                evx = vtx - vx
                evy = vty - vy
                F[i, PERR] = epx   # model._psc: the errors' directions, for the next step's limit
                F[i, PERR + 1] = epy
                F[i, VERR] = evx
                F[i, VERR + 1] = evy
                vix = F[i, VI] + kivdt * evx
                viy = F[i, VI + 1] + kivdt * evy
                nn = math.hypot(vix, viy)
                q = min(1.0, i_max / max(nn, 1e-12))
                vix = vix * q
                viy = viy * q
                F[i, VI] = vix
                F[i, VI + 1] = viy
                acx = kp_vel * evx + vix + F[i, AD]
                acy = kp_vel * evy + viy + F[i, AD + 1]
                an = math.hypot(acx, acy)
                if an > a_lean:
                    nlim += 1
                    q = 1.0 / max(an, 1e-9)
                    F[i, LIM] = acx * q
                    F[i, LIM + 1] = acy * q
                    q = min(1.0, a_lean / max(an, 1e-9))
                    acx = acx * q
                    acy = acy * q
                else:
                    F[i, LIM] = 0.0
                    F[i, LIM + 1] = 0.0
                if accf < 1.0:
                    afx = F[i, ACC_F]
                    afy = F[i, ACC_F + 1]
                    acx = afx + (acx - afx) * accf
                    acy = afy + (acy - afy) * accf
                    F[i, ACC_F] = acx
                    F[i, ACC_F + 1] = acy
                atx0 = F[i, ACC_THR]
                aty0 = F[i, ACC_THR + 1]
                atx = atx0 + (acx - atx0) * att
                aty = aty0 + (acy - aty0) * att
                F[i, ACC_THR] = atx
                F[i, ACC_THR + 1] = aty
                if tilt_heading:  # model._heading_from_tilt
                    psi = F[i, YAW]
                    th0, ph0 = pitch_roll(atx0, aty0, psi)
                    th1, ph1 = pitch_roll(atx, aty, psi)
                    psi = psi + (th1 - th0) * math.tan(0.5 * (ph0 + ph1)) / math.cos(0.5 * (th0 + th1))
                    F[i, YAW] = py_mod(psi, TWO_PI)
                if wind_on:
                    wx = vx - F[i, WIND]
                    wy = vy - F[i, WIND + 1]
                else:
                    wx = vx
                    wy = vy
                # model.airframe_drag: c1 in every direction, c2 per body axis
                psi = F[i, YAW]
                cs = math.cos(psi)
                sn = math.sin(psi)
                br = wx * cs - wy * sn
                bf = wx * sn + wy * cs
                qr = c2 * br * abs(br)
                qf = c2 * bf * abs(bf)
                vx = vx + (atx - c1 * wx - (qr * cs + qf * sn)) * dt
                vy = vy + (aty - c1 * wy - (qf * cs - qr * sn)) * dt
                F[i, VEL] = vx
                F[i, VEL + 1] = vy
                F[i, POS] += vx * dt
                F[i, POS + 1] += vy * dt
                # ---- yaw (model._yaw)
                ytgt = F[i, TGT_YAW]
                if kind == K_GUIDED and face_on:
                    if wpnav35:
                        gx = vx
                        gy = vy
                    else:
                        gx = F[i, VD]
                        gy = F[i, VD + 1]
                    if math.hypot(gx, gy) > 1.0 and not B[i, HAS_YAW]:
                        ytgt = py_mod(math.atan2(gx, gy), TWO_PI)
                        F[i, TGT_YAW] = ytgt
                yw = F[i, YAW]
                if kind == K_LOITER:
                    rc = loit_yr
                else:
                    err = py_mod(ytgt - yw + math.pi, TWO_PI) - math.pi
                    rc = clip(sign(err) * sqrt_ctrl(abs(err), P[P_YAW_P], yaw_acc, dt), -yaw_slew, yaw_slew)
                yr = F[i, YAW_RATE]
                yr = yr + clip(rc - yr, -yaw_acc * dt, yaw_acc * dt)
                F[i, YAW_RATE] = yr
                yw = py_mod(yw + yr * dt, TWO_PI)
                F[i, YAW] = yw
                if kind == K_LOITER:
                    F[i, TGT_YAW] = yw
            elif not armed and not landed:
                # ---- falling (motors off)
                F[i, VEL + 2] -= GRAVITY * dt
                F[i, VEL] *= 1.0 - 0.3 * dt
                F[i, VEL + 1] *= 1.0 - 0.3 * dt
                for c in range(3):
                    F[i, POS + c] += F[i, VEL + c] * dt
            # ---- ground contact (model._ground)
            gz = F[i, GROUND_Z]
            if F[i, POS + 2] <= gz:
                F[i, POS + 2] = gz
                if not B[i, LANDED]:
                    m = I[i, MODE]
                    desc = m == M_LAND or not B[i, ARMED] or F[i, VEL + 2] <= 0.0
                    if m == M_GUIDED and I[i, SUB] == SUB_TAKEOFF:
                        desc = False
                    if desc:
                        B[i, LANDED] = True
                        for c in range(3):
                            F[i, VEL + c] = 0.0
                        F[i, YAW_RATE] = 0.0
                        F[i, ACC_THR] = 0.0
                        F[i, ACC_THR + 1] = 0.0
                        F[i, VI] = 0.0
                        F[i, VI + 1] = 0.0
                        if m == M_LAND or m == M_RTL:
                            B[i, ARMED] = False
                        nchg += 1
                F[i, VEL + 2] = max(F[i, VEL + 2], 0.0)
        new_lim = nlim > 0
        if nchg > 0:
            changed = True
        if any_fly:
            if not new_lim and lim_was:
                for i in range(n):
                    F[i, LIM] = 0.0
                    F[i, LIM + 1] = 0.0
            any_lim = new_lim
            lim_was = new_lim
        t += dt
    S[S_ANY_LIM] = 1.0 if any_lim else 0.0
    S[S_LIM_WAS] = 1.0 if lim_was else 0.0
    if changed:
        S[S_CHANGED] = 1.0
    return t


@_jit
def set_target_kernel(idx, pos, vel, yaw, has_vel, with_yaw, t, F, B, I, P):
    """SwarmModel.set_position_target for vehicles ``idx`` (rows of ``pos``/``vel``/``yaw``);
    vehicles not in GUIDED are skipped.  On the 3.5 profile a position-only target starts a
    new AC_WPNav leg (model._new_leg), computed from the state before this call for all
    vehicles first, then written (as the vectorised reference does, so repeated indices
    agree too), and a target with a velocity selects the position + velocity controller.
    Returns 1 if a GUIDED sub-mode changed, else 0."""
    k = idx.shape[0]
    wpnav35 = P[P_WPNAV35] != 0.0
    sub = SUB_POSVEL if (wpnav35 and has_vel) else SUB_POS
    sub_any = False
    for j in range(k):
        i = idx[j]
        if I[i, MODE] != M_GUIDED:
            continue
        if I[i, SUB] != sub:
            sub_any = True
    legs = wpnav35 and not has_vel
    if legs:
        a_max = P[P_A_MAX]
        v_max = P[P_V_MAX]
        leg = np.empty((k, 6))
        for j in range(k):
            i = idx[j]
            if I[i, MODE] != M_GUIDED:
                continue
            vx = F[i, VEL]
            vy = F[i, VEL + 1]
            sp = math.hypot(vx, vy)
            if (t - F[i, WP_UPD]) < 1.0:
                ox = F[i, PD]
                oy = F[i, PD + 1]
            else:
                q = sp / (2.0 * a_max)
                ox = (F[i, POS] + F[i, NOISE]) + vx * q
                oy = (F[i, POS + 1] + F[i, NOISE + 1]) + vy * q
            dx = pos[j, 0] - ox
            dy = pos[j, 1] - oy
            L = math.hypot(dx, dy)
            q = max(L, 1e-9)
            ux = dx / q
            uy = dy / q
            leg[j, 0] = ox
            leg[j, 1] = oy
            leg[j, 2] = ux
            leg[j, 3] = uy
            leg[j, 4] = L
            leg[j, 5] = clip(vx * ux + vy * uy, 0.0, v_max)
    for j in range(k):
        i = idx[j]
        if I[i, MODE] != M_GUIDED:
            continue
        for c in range(3):
            F[i, TGT + c] = pos[j, c]
            F[i, TGT_V + c] = vel[j, c] if has_vel else 0.0
        F[i, TGT_T] = t
        if with_yaw:
            F[i, TGT_YAW] = py_mod(yaw[j], TWO_PI)
            B[i, HAS_YAW] = True
        else:
            B[i, HAS_YAW] = False
        if sub_any:
            I[i, SUB] = sub
        if legs:
            F[i, ORG] = leg[j, 0]
            F[i, ORG + 1] = leg[j, 1]
            F[i, U] = leg[j, 2]
            F[i, U + 1] = leg[j, 3]
            F[i, LEN] = leg[j, 4]
            F[i, TDES] = 0.0
            F[i, LSPD] = leg[j, 5]
            F[i, WP_UPD] = t
            F[i, PD] = leg[j, 0]
            F[i, PD + 1] = leg[j, 1]
            F[i, VD] = 0.0
            F[i, VD + 1] = 0.0
            F[i, AD] = 0.0
            F[i, AD + 1] = 0.0
    return 1 if sub_any else 0


# ---------------------------------------------------------------- many steps (drive.py's loop)
@_jit
def take_snapshot(F, B, t, kind, m, s_t, s_kind, s_pos, s_vel, s_yaw, s_rate, s_landed):  # pragma: no cover
    n = F.shape[0]
    s_t[m] = t
    s_kind[m] = kind
    for i in range(n):
        for c in range(3):
            s_pos[m, i, c] = F[i, POS + c]
            s_vel[m, i, c] = F[i, VEL + c]
        s_yaw[m, i] = F[i, YAW]
        s_rate[m, i] = F[i, YAW_RATE]
        s_landed[m, i] = B[i, LANDED]


@_jit
def drive_kernel(nsteps, t, F, B, I, P, S, R, random, rc_row, rc_t, rc_pwm, rc_start, rc_cur, liftoff_us,
                 snap_next, snap_period, count, s_t, s_kind, s_pos, s_vel, s_yaw, s_rate, s_landed):  # pragma: no cover
    """``nsteps`` steps from ``t`` with the stick and snapshot schedules; returns the new time.
    ``count[0]`` is the number of snapshot rows used (rows beyond the buffers are counted, not
    written, so the caller can tell it ran out of room)."""
    cap = s_t.shape[0]
    for s in range(nsteps):
        if rc_row >= 0:
            c = rc_cur[0]
            c0 = c
            while c < rc_t.shape[0] and rc_t[c] <= t - rc_start:
                c += 1
            if c != c0:
                for j in range(4):
                    F[rc_row, RC + j] = rc_pwm[c - 1, j]
                rc_cur[0] = c
            # LOITER lift-off (model.SwarmModel._loiter_liftoff) for the stick-driven vehicle
            if (B[rc_row, ARMED] and B[rc_row, LANDED] and I[rc_row, MODE] == M_LOITER
                    and F[rc_row, RC + 2] > 1500.0 + liftoff_us):
                B[rc_row, LANDED] = False
        if random:
            t = step_kernel(1, t, F, B, I, P, S, R[s:s + 1])
        else:
            t = step_kernel(1, t, F, B, I, P, S, R)
        kind = 0
        for q in range(snap_next.shape[0]):
            if t + 1e-9 >= snap_next[q]:
                kind |= 1 << q
                snap_next[q] = t + snap_period[q]
        if kind != 0:
            m = count[0]
            if m < cap:
                take_snapshot(F, B, t, kind, m, s_t, s_kind, s_pos, s_vel, s_yaw, s_rate, s_landed)
            count[0] = m + 1
    return t
