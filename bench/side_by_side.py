#!/usr/bin/env python3
"""Times ours and the compiled peer (GSL) again at the settings bench/fair.py chose, alternately and
minutes after nothing else, so that their ratio is taken side by side: on a shared machine the
sweeps (ours first, GSL minutes later) see different loads. Each round runs ours (solver-bench at
its chosen rtol, best of --repeat per case) and then every chosen GSL method (best of --repeat per
case); prints a Markdown table of each round's six-case sums and the ratios, and the median ratios.
Both are timed the same way, the integration and the peaks off each tool's own interpolant
(wall_time_s); GSL's integration alone (integration_wall_time_s) is printed too, with its ratio.

usage: side_by_side.py DAMPER_HOST GSL_BINARY CHOSEN.json OUT_DIR [--rounds N] [--repeat N]
"""
import argparse
import glob
import json
import os
import statistics
import subprocess


def six_cases(result, key="wall_time_s"):
    """Summed best times [ms] (of `key`) of a result's six cases."""
    runs = result["runs"]
    runs = runs.values() if isinstance(runs, dict) else runs
    return sum(r[key] for r in runs) * 1e3


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("damper_host")
    parser.add_argument("gsl")
    parser.add_argument("chosen")
    parser.add_argument("out_dir")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    chosen = json.load(open(args.chosen))
    ours = next((c for c in chosen if (c["tool"], c["method"]) == ("ours", "tsit5")), None)
    peers = [c for c in chosen if c["tool"] == "gsl"]
    if ours is None or not peers:
        raise SystemExit(f"side_by_side: {args.chosen} has no chosen ours:tsit5 or no GSL method")
    os.makedirs(args.out_dir, exist_ok=True)
    names = ["ours tsit5"] + [f"gsl {p['method']}" for p in peers]
    alone = [f"gsl {p['method']} integration alone" for p in peers]
    print(f"| round | {' | '.join(f'{n} (ms)' for n in names + alone)} | "
          f"{' | '.join(f'{n} / ours' for n in names[1:] + alone)} |")
    print("|" + "---|" * (1 + 2 * (len(names) + len(alone)) - 1))
    ratios = {n: [] for n in names[1:] + alone}
    for round_ in range(1, args.rounds + 1):
        for stale in glob.glob(os.path.join(args.out_dir, "ours_*.json")):
            os.remove(stale)
        subprocess.run([args.damper_host, "solver-bench", "--repeat", str(args.repeat), "--out-dir",
                        args.out_dir, "--rtol", f"{ours['rtol']:g}"], check=True, stdout=subprocess.DEVNULL)
        [path] = glob.glob(os.path.join(args.out_dir, "ours_tsit5_*.json"))
        times = [six_cases(json.load(open(path)))]
        alone_times = []
        for peer in peers:
            out = subprocess.run([args.gsl, peer["method"], f"{peer['rtol']:g}", f"{peer['atol']:g}",
                                  "--repeat", str(args.repeat)], check=True, capture_output=True, text=True)
            result = json.loads(out.stdout)
            times.append(six_cases(result))
            alone_times.append(six_cases(result, "integration_wall_time_s"))
        for name, t in zip(names[1:] + alone, times[1:] + alone_times):
            ratios[name].append(t / times[0])
        print(f"| {round_} | {' | '.join(f'{t:.2f}' for t in times + alone_times)} | "
              f"{' | '.join(f'{t / times[0]:.2f}' for t in times[1:] + alone_times)} |")
    print()
    print("Median time / ours over the rounds: "
          + ", ".join(f"{n} {statistics.median(r):.2f}" for n, r in ratios.items())
          + f" (ours at rtol {ours['rtol']:g}; each GSL method at its own chosen rtol; above 1: ours faster;"
          " each tool's time holds its integration and its peaks, but for the integration-alone columns).")

if __name__ == "__main__":
    main()
