#!/usr/bin/env python3
"""Checks our simulator against an independent implementation of the same equations: runs
`damper-host simulate` over the three paper inputs (both dampers, default settings) and fails if
a peak differs from SciPy's by more than the tolerance.

- `--coupling sampled` (default): the heave, pitch and C.G. acceleration peaks against the
  sampled-data model of halfcar_scipy.py under DOP853 at rtol 1e-10 (the same equations our
  sampled coupling solves).
- `--coupling continuous`: every peak of metrics.json (those three and each strut's |F_D| and
  |dZ|: 7 per case, 42 in all) of our continuous coupling at its default tolerance against the
  paper's continuous equations under DOP853 at rtol 1e-12, integrated piecewise between the road
  corners with the peaks refined on the dense output (scipy_continuous.py: the reference of the
  fair benchmark). First, continuous_rhs.py (the fast right-hand side of that reference and of the
  benchmark's SciPy peer) must be bit-identical to halfcar_scipy.py's readable one on random states.

usage: check_agreement.py DAMPER_HOST [--coupling sampled|continuous] [--duration S]
                          [--tolerance FRACTION]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import continuous_rhs  # noqa: E402
import halfcar_scipy  # noqa: E402
import scipy_continuous  # noqa: E402

SAMPLED_PEAKS = ("peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2")


def flat_peaks(metrics):
    """A run's metrics with each strut's peaks as "struts.NAME.KEY" (scipy_continuous.PEAK_KEYS)."""
    flat = {key: value for key, value in metrics.items() if key.startswith("peak_")}
    for strut in metrics["struts"]:
        for key, value in strut.items():
            if key.startswith("peak_"):
                flat[f"struts.{strut['name']}.{key}"] = value
    return flat


def ours(binary, scenario, coupling, duration_s, directory):
    out = os.path.join(directory, scenario)
    subprocess.run([binary, "simulate", "--scenario", scenario, "--coupling", coupling,
                    "--duration", str(duration_s), "--out", out],
                   check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "metrics.json")) as f:
        return {run["damper"]: flat_peaks(run["metrics"]) for run in json.load(f)["runs"]}


def sampled_reference(scenario, damper, duration_s):
    """The sampled-data equations under DOP853 at rtol 1e-10: the three peaks, or None."""
    settings = argparse.Namespace(method="DOP853", rtol=1e-10, atol=1e-12, max_step=math.inf,
                                  grid=10, duration=duration_s)
    outcome = halfcar_scipy.run_sampled(scenario, damper, settings)
    if outcome is None:
        return None
    peaks = outcome[2]
    return {"peak_heave_m": peaks.heave, "peak_pitch_rad": peaks.pitch, "peak_heave_accel_m_s2": peaks.accel}


def continuous_reference(scenario, damper, duration_s):
    """The continuous equations under DOP853 at rtol 1e-12 between the road corners: every peak of
    scipy_continuous.PEAK_KEYS, or None."""
    settings = argparse.Namespace(method="DOP853", rtol=1e-12, atol=1e-14, duration=duration_s)
    rhs, _ = scipy_continuous.make_rhs(scenario, damper)
    segments = scipy_continuous.integrate(rhs, scenario, settings)
    if segments is None:
        return None
    return scipy_continuous.peaks(segments, rhs, damper)


def check_fast_rhs(states_per_case=2000):
    """continuous_rhs.py (the SciPy peer's right-hand side, written for speed) against
    halfcar_scipy.continuous_derivative (written for reading), bit for bit, on random states and
    times before, over and after the obstacles: exits with the first difference."""
    rng = np.random.default_rng(27)
    for scenario in halfcar_scipy.SCENARIOS:
        for damper in halfcar_scipy.DAMPERS:
            relief = scipy_continuous.relief_pressures(damper)
            fast, _ = continuous_rhs.make_rhs(scenario, *relief)
            for _ in range(states_per_case):
                state = rng.normal(size=8) * rng.choice([1e-3, 1e-1, 1.0, 30.0], size=8)
                t = rng.uniform(-0.05, 0.5)
                expected = np.asarray(halfcar_scipy.continuous_derivative(scenario, t, state, relief))
                got = np.asarray(fast(t, state))
                if not np.array_equal(expected.view(np.int64), got.view(np.int64)):
                    sys.exit(f"{scenario}, {damper}: continuous_rhs.py differs from halfcar_scipy.py at "
                             f"t = {t!r}, state {state.tolist()}: {got.tolist()} against {expected.tolist()}")
    print(f"continuous_rhs.py: bit-identical to halfcar_scipy.py's right-hand side on "
          f"{states_per_case} random states in each of the 6 cases")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("damper_host")
    parser.add_argument("--coupling", choices=["sampled", "continuous"], default="sampled")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--tolerance", type=float, default=5e-4)
    args = parser.parse_args()
    continuous = args.coupling == "continuous"
    if continuous:
        check_fast_rhs()
    reference_of = continuous_reference if continuous else sampled_reference
    keys = scipy_continuous.PEAK_KEYS if continuous else SAMPLED_PEAKS
    worst, compared = (0.0, ""), 0
    with tempfile.TemporaryDirectory() as directory:
        for scenario in halfcar_scipy.SCENARIOS:
            simulated = ours(args.damper_host, scenario, args.coupling, args.duration, directory)
            for damper in halfcar_scipy.DAMPERS:
                reference = reference_of(scenario, damper, args.duration)
                if reference is None:
                    sys.exit(f"{scenario}, {damper}: the SciPy reference failed to integrate")
                missing = [k for k in keys if k not in simulated[damper]]
                if missing:
                    sys.exit(f"{scenario}, {damper}: metrics.json has no {', '.join(missing)}")
                print(f"{scenario}, {damper}:")
                for k in keys:
                    difference = abs(simulated[damper][k] - reference[k]) / abs(reference[k])
                    worst = max(worst, (difference, f"{scenario}, {damper}, {k}"))
                    compared += 1
                    print(f"  {k:40} {simulated[damper][k]:.8g} vs {reference[k]:.8g} ({difference * 100:.4f} %)")
    verdict = "within" if worst[0] <= args.tolerance else "OUTSIDE"
    print(f"worst of {compared} peak differences {worst[0] * 100:.4f} % ({worst[1]}): {verdict} the "
          f"tolerance of {args.tolerance * 100:.3f} %")
    sys.exit(0 if worst[0] <= args.tolerance else 1)


if __name__ == "__main__":
    main()
