"""The right-hand side of the paper's continuous half-car as fast as plain Python allows: the fast
SciPy peer of the fair benchmark (bench/scipy_continuous.py, issue 27).

The equations are halfcar_scipy.py's (struts, derivative, continuous_strut_force, road) with every
operation in the same order, so each evaluation is bit-identical to theirs (check_agreement.py
--coupling continuous asserts it on random states before it compares peaks). What makes it fast:
the state is read as Python floats in one call (ndarray.tolist: arithmetic on NumPy scalars costs
several times more), constants are precomputed into locals, the road is chosen once per scenario,
the relief clamp and the volume floor are comparisons instead of min/max calls, and the only
allocation is the list solve_ivp turns into its one array.
"""
import math

import halfcar_scipy as hs

# The gas column: P0 AR (1 - (V0 / V)^NU), the volume floored as the firmware floors it.
GAS_FORCE_SCALE_N = hs.P0 * hs.AR
VOLUME_FLOOR_M3 = 1e-3 * hs.V0
WHEELBASE_M = hs.LF + hs.LR


def road_profile(scenario):
    """halfcar_scipy.road for one scenario: the road height [m] at distance s [m]."""
    if scenario == "half-round":
        radius = 0.1524
        radius_sq, diameter = radius * radius, 2 * radius
        sqrt = math.sqrt
        return lambda s: sqrt(max(radius_sq - (s - radius) ** 2, 0.0)) if 0 <= s <= diameter else 0.0
    if scenario == "sine-bump":
        height, length = 0.1524, 0.9144
        sin, pi = math.sin, math.pi
        return lambda s: height * sin(pi * s / length) if 0 <= s <= length else 0.0
    if scenario == "ramp":
        height = 0.1524
        return lambda s: 0.0 if s < 0 else height * min(1.0, s / height)
    raise ValueError(f"unknown scenario {scenario!r}")


def make_rhs(scenario, front_relief_pa, rear_relief_pa):
    """The right-hand side f(t, y) -> list of 8 derivatives, and its evaluation counter (a
    one-element list). A relief pressure of None is the constant orifice (no clamp)."""
    road = road_profile(scenario)
    calls = [0]
    ko, alpha, v0, ar, nu = hs.KO, hs.ALPHA, hs.V0, hs.AR, hs.NU
    gas_scale, volume_floor = GAS_FORCE_SCALE_N, VOLUME_FLOOR_M3
    cap_f = math.inf if front_relief_pa is None else front_relief_pa
    cap_r = math.inf if rear_relief_pa is None else rear_relief_pa
    lf, lr, wheelbase, li, speed = hs.LF, hs.LR, WHEELBASE_M, hs.LI, hs.V
    ksf, ksr, ktf, ktr = hs.KSF, hs.KSR, hs.KTF, hs.KTR
    ms, ip, muf, mur = hs.MS, hs.IP, hs.MUF, hs.MUR

    def rhs(t, y):
        calls[0] += 1
        h, th, uf, ur, vh, vth, vuf, vur = y.tolist()
        zf = h + lf * th - uf
        zr = h - lr * th - ur
        vf = vh + lf * vth - vuf
        vr = vh - lr * vth - vur
        # Each strut: orifice KO |dZ| dZ clamped to the relief pressure, times ALPHA, plus gas.
        pf = ko * abs(vf) * vf
        if pf > cap_f:
            pf = cap_f
        elif pf < -cap_f:
            pf = -cap_f
        pr = ko * abs(vr) * vr
        if pr > cap_r:
            pr = cap_r
        elif pr < -cap_r:
            pr = -cap_r
        volume_f = v0 + ar * zf
        if volume_floor > volume_f:
            volume_f = volume_floor
        volume_r = v0 + ar * zr
        if volume_floor > volume_r:
            volume_r = volume_floor
        ff = ksf * zf + (alpha * pf + gas_scale * (1 - (v0 / volume_f) ** nu))
        fr = ksr * zr + (alpha * pr + gas_scale * (1 - (v0 / volume_r) ** nu))
        s = speed * float(t) - li  # (t may be a NumPy scalar)
        yf = road(s)
        yr = road(s - wheelbase)
        return [vh, vth, vuf, vur, (-ff - fr) / ms, (-lf * ff + lr * fr) / ip,
                (ff - ktf * (uf - yf)) / muf, (fr - ktr * (ur - yr)) / mur]

    return rhs, calls
