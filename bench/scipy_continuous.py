#!/usr/bin/env python3
"""The paper's continuous half-car (the equations of bench/halfcar_scipy.py, whose constants are
imported; the right-hand side is continuous_rhs.py's, plain Python as fast as it allows and
bit-identical to halfcar_scipy.py's) integrated by SciPy's solve_ivp for the fair benchmark against
compiled peers (bench/peers/run-all, bench/fair.py); at rtol 1e-12 with DOP853 it is the reference.

Integration: one solve_ivp call per segment between the road corners (the 4 times where a wheel
enters or leaves the obstacle), so that no method steps across one, with dense output. Only the
integration is timed (dense output included: it is what the peaks are read from; DOP853's costs 3
right-hand-side evaluations per step), best of --repeat. Every right-hand-side evaluation is
counted by the right-hand side itself, the finite-difference Jacobians of Radau and LSODA included
(solve_ivp's nfev leaves those out for Radau). After the timing, the right-hand side's own cost
per evaluation is measured on the accepted steps' states (rhs_alone_s_per_evaluation): the rest of
wall_time_s / rhs_evaluations is the solver's.

Peaks (every peak `damper-host simulate` writes to metrics.json, PEAK_KEYS: heave, pitch, C.G.
acceleration = the right-hand side's derivative of state 4 at the dense output's state, and per
strut |F_D| and |dZ| at the dense output's state), read after the timing: each accepted step is
sampled at 8 sub-intervals; every sampled local maximum within 10 % of the largest sample is then
refined by bounded Brent maximisation over its two neighbouring sub-intervals to 1e-13 s, which
locates the peak of the dense output far below 1e-9 relative.

usage: scipy_continuous.py METHOD RTOL ATOL [--duration S] [--repeat N]
Prints JSON: per scenario and damper the peaks, wall time and right-hand-side evaluations (the run
fields of bench/halfcar_scipy.py).
"""
import argparse
import json
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

import continuous_rhs
import halfcar_scipy as hs

# Obstacle lengths along the road (half-round: its diameter), where road() in halfcar_scipy.py
# changes slope.
OBSTACLE_LENGTH_M = {"half-round": 2 * 0.1524, "sine-bump": 0.9144, "ramp": 0.1524}
SAMPLES_PER_STEP = 8
REFINE_WITHIN = 0.1
STRUTS = ("front", "rear")
# The peaks compared, by their key: metrics.json's names, a strut's as "struts.NAME.KEY".
PEAK_KEYS = ["peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2"] + [
    f"struts.{strut}.{key}" for strut in STRUTS
    for key in ("peak_damper_force_n", "peak_relative_velocity_m_s")]


def relief_pressures(damper):
    """The front and rear relief pressures [Pa], None for the constant orifice."""
    return (hs.relief_pressure(hs.KSF), hs.relief_pressure(hs.KSR)) if damper == "sequential" else (None, None)


def make_rhs(scenario, damper):
    """The right-hand side of the continuous equations (continuous_rhs.py: plain Python, as fast as
    it allows, bit-identical to halfcar_scipy.py's) and its evaluation counter (a one-element list)."""
    return continuous_rhs.make_rhs(scenario, *relief_pressures(damper))


def rhs_alone_s(rhs, segments, repeat=3):
    """The right-hand side's own cost per evaluation [s], without the solver: best of `repeat`
    passes over the accepted steps' states (each a fresh contiguous array, as solve_ivp passes it)."""
    points = [(float(t), np.array(y)) for sol in segments for t, y in zip(sol.t, sol.y.T)]
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for t, y in points:
            rhs(t, y)
        best = min(best, time.perf_counter() - start)
    return best / len(points)


def segment_ends(scenario, duration):
    """The road corners (front wheel at s = V t - LI, rear at s = V t - LI - (LF + LR), each entering
    and leaving the obstacle) before the duration, then the duration."""
    corners = sorted((hs.LI + offset + s) / hs.V for offset in (0.0, hs.LF + hs.LR)
                     for s in (0.0, OBSTACLE_LENGTH_M[scenario]))
    return [t for t in corners if t < duration] + [duration]


def integrate(rhs, scenario, args):
    """Integrates from the zero state segment by segment; returns the segments' solutions or None."""
    t, y, segments = 0.0, np.zeros(8), []
    for end in segment_ends(scenario, args.duration):
        sol = solve_ivp(rhs, (t, end), y, method=args.method, rtol=args.rtol, atol=args.atol,
                        dense_output=True)
        if not sol.success:
            return None
        segments.append(sol)
        t, y = end, sol.y[:, -1]
    return segments


def peak_quantities(rhs, damper):
    """Each peak of PEAK_KEYS as a function of (t, state) on the dense output."""
    relief = relief_pressures(damper)

    def strut(i, which):
        def quantity(t, y):
            z, dz = hs.struts(y)[i]
            return abs(hs.continuous_strut_force(z, dz, relief[i])) if which == 0 else abs(dz)
        return quantity

    return [lambda t, y: abs(y[0]), lambda t, y: abs(y[1]), lambda t, y: abs(rhs(t, y)[4])] + [
        strut(i, which) for i in range(len(STRUTS)) for which in (0, 1)]


def peaks(segments, rhs, damper):
    """Every peak of PEAK_KEYS off the dense outputs (see the module doc), by key."""
    quantities = peak_quantities(rhs, damper)
    samples = []  # per segment: sample times, the dense output, each quantity's samples
    for sol in segments:
        steps = sol.t
        fractions = np.arange(SAMPLES_PER_STEP) / SAMPLES_PER_STEP
        times = np.append((steps[:-1, None] + np.diff(steps)[:, None] * fractions).ravel(), steps[-1])
        states = sol.sol(times).T
        values = [np.array([q(t, s) for t, s in zip(times, states)]) for q in quantities]
        samples.append((times, sol.sol, values))
    result = {}
    for q, (key, quantity) in enumerate(zip(PEAK_KEYS, quantities)):
        largest = max(float(np.max(s[2][q])) for s in samples)
        best = largest
        for times, dense, values in samples:
            v = values[q]
            for j in np.flatnonzero(v >= (1 - REFINE_WITHIN) * largest):
                if (j > 0 and v[j - 1] > v[j]) or (j + 1 < len(v) and v[j + 1] > v[j]):
                    continue  # not a local maximum of the samples
                lo, hi = times[max(j - 1, 0)], times[min(j + 1, len(v) - 1)]
                found = minimize_scalar(lambda t: -quantity(t, dense(t)), bounds=(lo, hi), method="bounded",
                                        options={"xatol": 1e-13, "maxiter": 500})
                best = max(best, -float(found.fun))
        result[key] = best
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("method", choices=["RK45", "DOP853", "LSODA", "Radau"])
    parser.add_argument("rtol", type=float)
    parser.add_argument("atol", type=float)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--repeat", type=int, default=1, help="runs per case; the fastest is reported")
    args = parser.parse_args()
    # Trial steps of the high-order solvers can overflow the quadratic orifice law; the solver
    # rejects them (a failed run is reported as such).
    np.seterr(over="ignore", invalid="ignore")
    results = []
    for scenario in hs.SCENARIOS:
        for damper in hs.DAMPERS:
            rhs, calls = make_rhs(scenario, damper)
            wall, segments = float("inf"), None
            for _ in range(args.repeat):
                calls[0] = 0
                start = time.perf_counter()
                segments = integrate(rhs, scenario, args)
                wall = min(wall, time.perf_counter() - start)
                if segments is None:
                    break
            if segments is None:
                results.append({"scenario": scenario, "damper": damper, "success": False})
                continue
            evaluations = calls[0]
            results.append({
                "scenario": scenario, "damper": damper, "success": True, "wall_time_s": wall,
                "rhs_evaluations": evaluations, "accepted_steps": sum(len(s.t) - 1 for s in segments),
                "rhs_alone_s_per_evaluation": rhs_alone_s(rhs, segments),
                **peaks(segments, rhs, damper),
            })
    print(json.dumps({"tool": "scipy", "method": args.method, "rtol": args.rtol, "atol": args.atol,
                      "duration_s": args.duration, "runs": results}))


if __name__ == "__main__":
    main()
