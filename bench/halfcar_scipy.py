#!/usr/bin/env python3
"""The half-car of docs/design.md §3.3 with the strut law of §3.1, integrated by SciPy's solve_ivp,
for the benchmark (bench/run). Same parameters (paper Tables 1 and 2), ideal relief valve.

Two models:

- ``sampled``: the equations our simulator solves (docs/design.md §4). At every exchange t_k = k T the
  damper is evaluated once from the state (force F_k, slope dF/d(dZ), gas force, relief cap);
  over [t_k, t_k + T] the plant sees ``gas + clamp(F_k - gas + slope (dZ - dZ_k), -cap, cap)``.
  The right-hand side changes at every exchange, so solve_ivp is called once per period, as
  any SciPy model of a sampled-data loop must.
- ``continuous``: the paper's equations, the damper law evaluated inside the right-hand side,
  one solve_ivp call for the whole run.

Peaks (heave, pitch, C.G. acceleration) are taken on the same grid as our simulator's RK4
sub-steps: ``grid`` points per exchange period, from the dense output. Only the integration
(and, for ``sampled``, the damper evaluations) is timed; the peak evaluation is not.

usage: halfcar_scipy.py MODEL METHOD RTOL ATOL [--duration S] [--max-step S] [--grid N] [--repeat N]
Prints JSON: per scenario and damper the peaks, wall time and right-hand-side evaluations.
"""
import argparse
import json
import math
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
EXCHANGE_PERIOD_S = 1e-3
SCENARIOS = ["half-round", "sine-bump", "ramp"]
DAMPERS = ["constant", "sequential"]


def relief_pressure(ks):
    return ks * XS / ALPHA


def gas_force(z):
    volume = max(V0 + AR * z, 1e-3 * V0)  # as the firmware: trial steps may overshoot
    return P0 * AR * (1 - (V0 / volume) ** NU)


def continuous_strut_force(z, dz, relief_pa):
    p = KO * abs(dz) * dz
    if relief_pa is not None:
        p = min(max(p, -relief_pa), relief_pa)
    return ALPHA * p + gas_force(z)


class SampledStrut:
    """The node's answer at one exchange and the linearised law the plant applies until the next."""

    def __init__(self, z, dz, relief_pa):
        p = KO * abs(dz) * dz
        slope_pa = 2 * KO * abs(dz)
        if relief_pa is not None and abs(p) >= relief_pa:
            p, slope_pa = math.copysign(relief_pa, p), 0.0
        self.gas = gas_force(z)
        self.orifice = ALPHA * p
        self.slope = ALPHA * slope_pa
        self.cap = math.inf if relief_pa is None else ALPHA * relief_pa
        self.dz = dz

    def at(self, dz):
        orifice = self.orifice + self.slope * (dz - self.dz)
        return self.gas + min(max(orifice, -self.cap), self.cap)


def road(scenario, s):
    if scenario == "half-round":
        r = 0.1524
        return math.sqrt(max(r * r - (s - r) ** 2, 0.0)) if 0 <= s <= 2 * r else 0.0
    if scenario == "sine-bump":
        return 0.1524 * math.sin(math.pi * s / 0.9144) if 0 <= s <= 0.9144 else 0.0
    return 0.0 if s < 0 else 0.1524 * min(1.0, s / 0.1524)


def struts(x):
    h, th, uf, ur, vh, vth, vuf, vur = x
    return (h + LF * th - uf, vh + LF * vth - vuf), (h - LR * th - ur, vh - LR * vth - vur)


def derivative(scenario, t, x, front_damper_n, rear_damper_n):
    h, th, uf, ur, vh, vth, vuf, vur = x
    (zf, _), (zr, _) = struts(x)
    ff = KSF * zf + front_damper_n
    fr = KSR * zr + rear_damper_n
    yf = road(scenario, V * t - LI)
    yr = road(scenario, V * t - LI - (LF + LR))
    return [vh, vth, vuf, vur, (-ff - fr) / MS, (-LF * ff + LR * fr) / IP,
            (ff - KTF * (uf - yf)) / MUF, (fr - KTR * (ur - yr)) / MUR]


def continuous_derivative(scenario, t, x, relief):
    """The continuous model's right-hand side, written for reading: bench/continuous_rhs.py is the
    same, operation for operation, written for speed. relief: the front and rear relief pressures
    [Pa] (None: the constant orifice)."""
    (zf, vf), (zr, vr) = struts(x)
    return derivative(scenario, t, x, continuous_strut_force(zf, vf, relief[0]),
                      continuous_strut_force(zr, vr, relief[1]))


class Peaks:
    def __init__(self):
        self.heave = self.pitch = self.accel = 0.0

    def add(self, states, accels):
        self.heave = max(self.heave, float(np.max(np.abs(states[0]))))
        self.pitch = max(self.pitch, float(np.max(np.abs(states[1]))))
        self.accel = max(self.accel, float(np.max(np.abs(accels))))


def run_sampled(scenario, damper, args):
    relief = (relief_pressure(KSF), relief_pressure(KSR)) if damper == "sequential" else (None, None)
    steps = round(args.duration / EXCHANGE_PERIOD_S)
    grid = np.arange(args.grid) * (EXCHANGE_PERIOD_S / args.grid)
    x = np.zeros(8)
    segments = []
    wall, nfev = 0.0, 0
    for k in range(steps):
        t0 = k * EXCHANGE_PERIOD_S
        start = time.perf_counter()
        (zf, dzf), (zr, dzr) = struts(x)
        front, rear = SampledStrut(zf, dzf, relief[0]), SampledStrut(zr, dzr, relief[1])

        def rhs(t, y, front=front, rear=rear):
            (_, vf), (_, vr) = struts(y)
            return derivative(scenario, t, y, front.at(vf), rear.at(vr))

        sol = solve_ivp(rhs, (t0, t0 + EXCHANGE_PERIOD_S), x, method=args.method, rtol=args.rtol,
                        atol=args.atol, max_step=args.max_step, dense_output=True)
        wall += time.perf_counter() - start
        nfev += sol.nfev
        if not sol.success:
            return None
        segments.append((t0, sol.sol, rhs))
        x = sol.y[:, -1]
    peaks = Peaks()
    for t0, dense, rhs in segments:
        times = t0 + grid
        states = dense(times)
        accels = [rhs(t, s)[4] for t, s in zip(times, states.T)]
        peaks.add(states, accels)
    return wall, nfev, peaks


def run_continuous(scenario, damper, args):
    relief = (relief_pressure(KSF), relief_pressure(KSR)) if damper == "sequential" else (None, None)

    def rhs(t, y):
        return continuous_derivative(scenario, t, y, relief)

    start = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, args.duration), np.zeros(8), method=args.method, rtol=args.rtol,
                    atol=args.atol, max_step=args.max_step, dense_output=True)
    wall = time.perf_counter() - start
    if not sol.success:
        return None
    times = np.arange(round(args.duration / EXCHANGE_PERIOD_S * args.grid)) * (EXCHANGE_PERIOD_S / args.grid)
    states = sol.sol(times)
    peaks = Peaks()
    peaks.add(states, [rhs(t, s)[4] for t, s in zip(times, states.T)])
    return wall, sol.nfev, peaks


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", choices=["sampled", "continuous"])
    parser.add_argument("method", choices=["RK45", "RK23", "DOP853"])
    parser.add_argument("rtol", type=float)
    parser.add_argument("atol", type=float)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--max-step", type=float, default=math.inf)
    parser.add_argument("--grid", type=int, default=10, help="peak samples per exchange period")
    parser.add_argument("--repeat", type=int, default=1, help="runs per case; the fastest is reported")
    args = parser.parse_args()
    run = run_sampled if args.model == "sampled" else run_continuous
    # Trial steps of the high-order solvers can overflow the quadratic orifice law; the solver
    # rejects them (a failed run is reported as such).
    np.seterr(over="ignore", invalid="ignore")
    results = []
    for scenario in SCENARIOS:
        for damper in DAMPERS:
            outcomes = [run(scenario, damper, args) for _ in range(args.repeat)]
            if None in outcomes:
                results.append({"scenario": scenario, "damper": damper, "success": False})
                continue
            wall = min(o[0] for o in outcomes)
            _, nfev, peaks = outcomes[0]
            results.append({
                "scenario": scenario, "damper": damper, "success": True, "wall_time_s": wall,
                "rhs_evaluations": int(nfev), "peak_heave_m": peaks.heave,
                "peak_pitch_rad": peaks.pitch, "peak_heave_accel_m_s2": peaks.accel,
            })
    print(json.dumps({"model": args.model, "method": args.method, "rtol": args.rtol, "atol": args.atol,
                      "max_step_s": None if math.isinf(args.max_step) else args.max_step,
                      "duration_s": args.duration, "grid_per_exchange": args.grid, "runs": results}))


if __name__ == "__main__":
    main()
