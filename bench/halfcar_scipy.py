#!/usr/bin/env python3
"""The half-car of DESIGN 3.3 with the strut law of DESIGN 3.1, integrated by SciPy's solve_ivp,
for the benchmark (bench/run): same equations, same parameters (paper Tables 1 and 2), the
damper evaluated continuously (ideal relief valve). Prints JSON: per scenario and damper the
peak metrics and the wall time of the integration.

usage: halfcar_scipy.py RTOL ATOL DURATION_S MAX_STEP_S   (MAX_STEP_S 0: unlimited)
"""
import json
import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

# Table 1 damper.
RHO, AP, AR, AN1, AN2, CD1, CD2, N = 797.0, 2.0268e-3, 1.2667e-4, 1.35e-5, 1.35e-5, 0.7, 0.7, 2.0
P0, V0, NU = 13.7e5, 1.9e-4, 1.4
KO = RHO / (2 * N**2 * CD1**2) * (AP / AN1) ** 2
LAMBDA = ((AR / AN2) ** 2 / CD2**2) / ((AP / AN1) ** 2 / (N**2 * CD1**2))
ALPHA = AP + LAMBDA * AR
# Table 2 half-car.
MS, IP, MUF, MUR = 240.0, 1230.0, 36.0, 35.5
KSF, KSR, KTF, KTR = 19960.0, 17550.0, 175500.0, 175500.0
LF, LR, LI, V = 1.011, 1.803, 0.2524, 11.11
XS = 0.05 * math.sqrt(1 + 1.4**2) / 1.4


def relief(ks):
    return ks * XS / ALPHA


def strut_force(z, dz, p0):
    p = KO * abs(dz) * dz
    if p0 is not None:
        p = min(max(p, -p0), p0)
    volume = max(V0 + AR * z, 1e-3 * V0)  # as the firmware: trial steps may overshoot
    gas = P0 * AR * (1 - (V0 / volume) ** NU)
    return ALPHA * p + gas


def road(scenario, s):
    if scenario == "half-round":
        r = 0.1524
        return math.sqrt(max(r * r - (s - r) ** 2, 0.0)) if 0 <= s <= 2 * r else 0.0
    if scenario == "sine-bump":
        return 0.1524 * math.sin(math.pi * s / 0.9144) if 0 <= s <= 0.9144 else 0.0
    return 0.0 if s < 0 else 0.1524 * min(1.0, s / 0.1524)


def rhs_factory(scenario, damper):
    pf = relief(KSF) if damper == "sequential" else None
    pr = relief(KSR) if damper == "sequential" else None

    def rhs(t, x):
        h, th, uf, ur, vh, vth, vuf, vur = x
        zf, zr = h + LF * th - uf, h - LR * th - ur
        dzf, dzr = vh + LF * vth - vuf, vh - LR * vth - vur
        ff = KSF * zf + strut_force(zf, dzf, pf)
        fr = KSR * zr + strut_force(zr, dzr, pr)
        yf = road(scenario, V * t - LI)
        yr = road(scenario, V * t - LI - (LF + LR))
        return [vh, vth, vuf, vur, (-ff - fr) / MS, (-LF * ff + LR * fr) / IP,
                (ff - KTF * (uf - yf)) / MUF, (fr - KTR * (ur - yr)) / MUR]

    return rhs


def main():
    rtol, atol, duration = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    max_step = float(sys.argv[4]) if len(sys.argv) > 4 and float(sys.argv[4]) > 0 else np.inf
    results = []
    for scenario in ["half-round", "sine-bump", "ramp"]:
        for damper in ["constant", "sequential"]:
            rhs = rhs_factory(scenario, damper)
            start = time.perf_counter()
            sol = solve_ivp(rhs, (0.0, duration), np.zeros(8), method="RK45", rtol=rtol, atol=atol,
                            max_step=max_step, dense_output=True)
            wall = time.perf_counter() - start
            t = np.arange(0.0, duration, 1e-4)
            x = sol.sol(t)
            accel = np.array([rhs(ti, xi)[4] for ti, xi in zip(t, x.T)])
            results.append({
                "scenario": scenario, "damper": damper, "wall_time_s": wall,
                "rhs_evaluations": int(sol.nfev), "success": bool(sol.success),
                "peak_heave_m": float(np.max(np.abs(x[0]))),
                "peak_pitch_rad": float(np.max(np.abs(x[1]))),
                "peak_heave_accel_m_s2": float(np.max(np.abs(accel))),
            })
    print(json.dumps({"rtol": rtol, "atol": atol, "max_step_s": None if np.isinf(max_step) else max_step,
                      "duration_s": duration, "runs": results}))


if __name__ == "__main__":
    main()
