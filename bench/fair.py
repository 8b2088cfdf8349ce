#!/usr/bin/env python3
"""The fair benchmark on the paper's continuous half-car: each tool and method at its cheapest
tolerance whose peaks are all within a threshold (default 0.05 %) of a tight reference.

Inputs are the JSON files of bench/scipy_continuous.py, bench/peers/halfcar_gsl and our own solver
(all the same format: "tool", "method", "rtol", "atol" and "runs", one per scenario and damper, with
"success", "wall_time_s", "rhs_evaluations" and every peak metrics.json reports, PEAKS: heave, pitch,
C.G. acceleration and each strut's |F_D| and |dZ|), one file per tool, method and tolerance:
together a work-precision sweep. The error of a setting is its worst relative peak error over the 7
peaks of the reference's cases (42 with 3 road inputs and 2 dampers); a setting matches when every
case succeeded and that error is within the threshold. Of a tool and method's settings the loosest tolerance at which it and every
tighter one match is chosen (the cheapest in evaluations; the choice does not depend on the timing's
noise), and reported per case and overall with its time relative to a baseline tool and method and
its time per right-hand-side evaluation (with, where a tool measures it, the right-hand side's own
cost: the SciPy peer's rhs_alone_s_per_evaluation). A tool and method with no matching setting is listed with its best error. Then the
whole work-precision table.

usage: fair.py --reference REF.json [--crosscheck FILE]... [--baseline TOOL:METHOD]
               [--threshold PERCENT] FILE...
Prints Markdown.
"""
import argparse
import json
import math
import sys

PEAKS = [("peak_heave_m", "heave"), ("peak_pitch_rad", "pitch"), ("peak_heave_accel_m_s2", "C.G. acceleration")] + [
    (f"struts.{strut}.{key}", f"{strut} {name}") for strut in ("front", "rear")
    for key, name in (("peak_damper_force_n", "|F_D|"), ("peak_relative_velocity_m_s", "|dZ|"))]
RUN_FIELDS = ["wall_time_s", "rhs_evaluations"] + [key for key, _ in PEAKS]


def fail(message):
    sys.exit(f"fair: {message}")


def load(path):
    """A result file: its header and its runs by (scenario, damper)."""
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: cannot read JSON: {e}")
    for key in ("tool", "method", "rtol", "runs"):
        if key not in data:
            fail(f"{path}: no \"{key}\"")
    runs = {}
    for run in data["runs"]:
        case = (run.get("scenario"), run.get("damper"))
        if None in case or "success" not in run:
            fail(f"{path}: a run without scenario, damper or success")
        if case in runs:
            fail(f"{path}: two runs of {case[0]}/{case[1]}")
        if run["success"]:
            missing = [key for key in RUN_FIELDS if key not in run]
            if missing:
                fail(f"{path}: run {case[0]}/{case[1]} has no {', '.join(missing)}")
        runs[case] = run
    return {"path": path, "tool": data["tool"], "method": data["method"], "rtol": data["rtol"],
            "atol": data.get("atol"), "max_step": data.get("max_step_s"), "runs": runs}


def case_errors(result, reference):
    """Per case of the reference: the largest relative peak error and which peak, or None if the
    run failed or is missing."""
    errors = {}
    for case, ref in reference["runs"].items():
        run = result["runs"].get(case)
        if run is None or not run["success"]:
            errors[case] = None
            continue
        errors[case] = max((abs(run[key] / ref[key] - 1), name) for key, name in PEAKS)
    return errors


class Setting:
    """One tool, method and tolerance against the reference."""

    def __init__(self, result, reference):
        self.result = result
        self.errors = case_errors(result, reference)
        self.cases = list(reference["runs"])
        self.ok = all(e is not None for e in self.errors.values())
        self.worst = max(e[0] for e in self.errors.values()) if self.ok else math.inf

    def time(self, case=None):
        cases = [case] if case else self.cases
        return sum(self.result["runs"][c]["wall_time_s"] for c in cases)

    def evaluations(self, case=None):
        cases = [case] if case else self.cases
        return sum(self.result["runs"][c]["rhs_evaluations"] for c in cases)

    def per_evaluation(self, case=None):
        """Wall time per right-hand-side evaluation, and the right-hand side's own share of it
        where the tool measures it (rhs_alone_s_per_evaluation: the SciPy peer), else None."""
        cases = [case] if case else self.cases
        runs = [self.result["runs"][c] for c in cases]
        alone = None
        if all("rhs_alone_s_per_evaluation" in r for r in runs):
            alone = sum(r["rhs_alone_s_per_evaluation"] * r["rhs_evaluations"] for r in runs) / self.evaluations(case)
        return self.time(case) / self.evaluations(case), alone

    def error(self, case=None):
        return self.errors[case][0] if case else self.worst


def percent(x):
    return "failed" if math.isinf(x) else f"{100 * x:.2g}"


def milliseconds(seconds):
    ms = 1e3 * seconds
    return f"{ms:,.0f}" if ms >= 100 else f"{ms:.3g}"


def per_evaluation(setting, case):
    """The cost per evaluation in us, "total (right-hand side alone)" where the tool measures both."""
    total, alone = setting.per_evaluation(case)
    return f"{1e6 * total:.3g}" + ("" if alone is None else f" ({1e6 * alone:.3g})")


def tolerance(result):
    """The setting's tolerances; a fixed-step setting (no rtol, e.g. ours:sampled-rk4) is "fixed"."""
    if result["rtol"] is None:
        return "fixed step"
    atol = "" if result["atol"] is None else f" ({result['atol']:g})"
    return f"{result['rtol']:g}{atol}"


def case_name(case):
    return f"{case[0]}, {case[1]}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", required=True, help="the reference's JSON (SciPy DOP853 at 1e-12)")
    parser.add_argument("--crosscheck", action="append", default=[],
                        help="another tight run to compare with the reference (repeatable)")
    parser.add_argument("--baseline", default="ours:tsit5", help="TOOL:METHOD the times are divided by")
    parser.add_argument("--threshold", type=float, default=0.05, help="largest peak error, percent")
    parser.add_argument("--chosen", help="also write each method's chosen setting (tool, method, rtol, atol) "
                        "as JSON to this file, for bench/side_by_side.py")
    parser.add_argument("files", nargs="+", help="result JSON files, one per tool, method and tolerance")
    args = parser.parse_args()
    if ":" not in args.baseline:
        fail(f"--baseline wants TOOL:METHOD, not {args.baseline!r}")
    baseline = tuple(args.baseline.split(":", 1))
    threshold = args.threshold / 100

    reference = load(args.reference)
    if not reference["runs"] or not all(run["success"] for run in reference["runs"].values()):
        fail(f"{args.reference}: the reference has no runs or a failed run")

    groups = {}  # (tool, method) -> settings in input order
    seen = {}
    for path in args.files:
        result = load(path)
        key = (result["tool"], result["method"], result["rtol"], result["atol"], result["max_step"])
        if key in seen:
            fail(f"{path} and {seen[key]} are the same setting")
        seen[key] = path
        groups.setdefault((result["tool"], result["method"]), []).append(Setting(result, reference))
    chosen = {}
    for key, settings in groups.items():
        # Loosest first; a fixed-step setting has no tolerance and is its method's only one.
        settings.sort(key=lambda s: (-(s.result["rtol"] or 0), -(s.result["atol"] or 0)))
        # The loosest tolerance at which it and every tighter one are within the threshold: the
        # choice depends on the errors alone (deterministic), not on the timing's noise, and a
        # tolerance that is within by luck next to looser and tighter ones that are not is not
        # chosen.
        chosen[key] = None
        for index, setting in enumerate(settings):
            if all(s.worst <= threshold for s in settings[index:]):
                chosen[key] = setting
                break
    if args.chosen:
        with open(args.chosen, "w") as f:
            json.dump([{key: s.result[key] for key in ("tool", "method", "rtol", "atol")}
                       for s in chosen.values() if s is not None], f, indent=1)
    base = chosen.get(baseline)
    ratio_title = f"time / {baseline[0]}:{baseline[1]}"

    ref = reference
    print(f"## The continuous half-car: each tool at its cheapest tolerance within {args.threshold:g} % "
          f"of the reference\n")
    print(f"Reference: {ref['tool']} {ref['method']} at rtol {tolerance(ref)}. Error: the largest relative "
          f"difference of the {len(PEAKS) * len(ref['runs'])} peaks (heave, pitch, C.G. acceleration, "
          f"each strut's |F_D| and |dZ| in {len(ref['runs'])} cases) to the reference. Chosen: the loosest tolerance at which it "
          f"and every tighter one are within {args.threshold:g} % (the choice depends on the "
          f"errors, not on the timing).")
    for path in args.crosscheck:
        other = load(path)
        errors = case_errors(other, reference)
        if any(e is None for e in errors.values()):
            fail(f"{path}: the cross-check has a failed or missing run")
        case, (worst, peak) = max(errors.items(), key=lambda item: item[1][0])
        cap = "" if other["max_step"] is None else f", max step {other['max_step']:g} s"
        print(f"Cross-check: {other['tool']} {other['method']} at rtol {tolerance(other)}{cap} differs from "
              f"the reference by at most {worst:.2g} (relative; {case_name(case)}, {peak}).")
    if base is None:
        print(f"\nThe baseline {baseline[0]}:{baseline[1]} is not in the inputs or never within "
              f"{args.threshold:g} %: no time ratios.")

    def table(case):
        print("| tool | method | rtol (atol) | RHS evaluations | time (ms) | us / evaluation (RHS alone) | "
              f"worst peak error (%) | {ratio_title} |")
        print("|---|---|---|---:|---:|---:|---:|---:|")
        for (tool, method), setting in sorted(chosen.items(), key=lambda kv: kv[1].time(case) if kv[1] else math.inf):
            if setting is None:
                best = min(groups[(tool, method)], key=lambda s: s.worst)
                note = (f"best {percent(best.worst)} at rtol {tolerance(best.result)}" if best.ok
                        else "a case failed at every tolerance")
                print(f"| {tool} | {method} | never within {args.threshold:g} % | | | | {note} | |")
                continue
            ratio = f"{setting.time(case) / base.time(case):.2f}" if base else "–"
            print(f"| {tool} | {method} | {tolerance(setting.result)} | {setting.evaluations(case):,} | "
                  f"{milliseconds(setting.time(case))} | {per_evaluation(setting, case)} | "
                  f"{percent(setting.error(case))} | {ratio} |")

    print(f"\n### All {len(ref['runs'])} cases\n")
    table(None)
    for case in ref["runs"]:
        print(f"\n### {case_name(case)}\n")
        table(case)

    print("\n### Work-precision (sums over the cases)\n")
    print(f"| tool | method | rtol (atol) | RHS evaluations | time (ms) | worst peak error (%) | "
          f"within {args.threshold:g} % |")
    print("|---|---|---|---:|---:|---:|---|")
    for (tool, method), settings in sorted(groups.items()):
        for s in settings:
            if not s.ok:
                failed = ", ".join(case_name(c) for c, e in s.errors.items() if e is None)
                print(f"| {tool} | {method} | {tolerance(s.result)} | | | failed: {failed} | no |")
                continue
            mark = "yes" if s.worst <= threshold else "no"
            if s is chosen[(tool, method)]:
                mark += " (chosen)"
            print(f"| {tool} | {method} | {tolerance(s.result)} | {s.evaluations():,} | {milliseconds(s.time())} | "
                  f"{percent(s.worst)} | {mark} |")


if __name__ == "__main__":
    main()
