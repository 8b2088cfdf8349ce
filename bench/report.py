#!/usr/bin/env python3
"""Merges the figures bench/run collected into bench.json and a Markdown table (bench.md)."""
import json
import os
import platform
import re
import sys

out = sys.argv[1]


def load(name):
    with open(os.path.join(out, name)) as f:
        return json.load(f)


host = load("host.json")
campaign = load("campaign.json")
throughput = load("campaign_throughput.json")
sampled_reference = load("scipy_sampled_reference.json")
sampled_rk45 = [load(f"scipy_sampled_rk45_1e-{e}.json") for e in (3, 4, 5, 6)]
qemu = open(os.path.join(out, "qemu.txt")).read()
timing = open(os.path.join(out, "budget.txt")).read().strip().splitlines()
budget = timing[0].removeprefix("budget: ")
response_times = timing[1:]
vm = []
if os.path.exists(os.path.join(out, "vm.txt")):
    for line in open(os.path.join(out, "vm.txt")):
        if line.startswith("BENCH "):
            vm.append(json.loads(line[6:]))

instructions = int(re.search(r"cycles: exchange (\d+) instructions", qemu).group(1))
step_instructions = int(re.search(r"cycles: damper step (\d+) instructions", qemu).group(1))

# Matched accuracy: the worst relative difference of peak heave, pitch and C.G. acceleration
# from the reference (the same equations, DOP853 at rtol 1e-10) must stay within this.
TOLERANCE = 5e-4
PEAKS = ("peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2")
CASES = [(r["scenario"], r["damper"]) for r in sampled_reference["runs"]]
DEFAULT_SUBSTEPS = host["default_substeps_per_exchange"]


def run_of(runs, case):
    return next(r for r in runs if (r["scenario"], r["damper"]) == case)


def worst_difference(run, reference):
    if not run.get("success", True):
        return float("inf")
    return max(abs(run[k] - reference[k]) / abs(reference[k]) for k in PEAKS)


# Every setting of either tool, per case: its error against the reference and its wall time.
settings = []
for substeps in sorted({r["substeps_per_exchange"] for r in host["half_car_5s"]}):
    ours = [r for r in host["half_car_5s"] if r["substeps_per_exchange"] == substeps]
    settings.append({"tool": "ours", "setting": f"RK4, {substeps} sub-step{'s' if substeps > 1 else ''} per exchange",
                     "substeps": substeps, "runs": ours})
for scipy in sampled_rk45:
    settings.append({"tool": "scipy", "setting": f"RK45, rtol {scipy['rtol']:.0e}, atol {scipy['atol']:.0e}",
                     "rtol": scipy["rtol"], "runs": scipy["runs"]})
for setting in settings:
    setting["cases"] = []
    for case in CASES:
        run = run_of(setting["runs"], case)
        setting["cases"].append({"scenario": case[0], "damper": case[1],
                                 "worst_difference": worst_difference(run, run_of(sampled_reference["runs"], case)),
                                 "wall_time_s": run.get("wall_time_s", float("inf"))})
    del setting["runs"]


def cheapest(tool, case_index):
    """The cheapest setting of `tool` within the tolerance on a case (fewest sub-steps, loosest rtol)."""
    within = [s for s in settings if s["tool"] == tool and s["cases"][case_index]["worst_difference"] <= TOLERANCE]
    return min(within, key=lambda s: s["cases"][case_index]["wall_time_s"], default=None)


matched = []
for i, case in enumerate(CASES):
    ours, scipy = cheapest("ours", i), cheapest("scipy", i)
    row = {"scenario": case[0], "damper": case[1], "ours": None, "scipy": None, "ratio": None}
    for name, chosen in (("ours", ours), ("scipy", scipy)):
        if chosen is not None:
            row[name] = {"setting": chosen["setting"], **chosen["cases"][i]}
    if ours is not None and scipy is not None:
        row["ratio"] = row["scipy"]["wall_time_s"] / row["ours"]["wall_time_s"]
    matched.append(row)

def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def memory_gib():
    try:
        with open("/proc/meminfo") as f:
            kib = next(int(line.split()[1]) for line in f if line.startswith("MemTotal"))
        return round(kib / 2**20, 1)
    except (OSError, StopIteration, ValueError):
        return None


merged = {
    "machine": {"processor": cpu_model(), "architecture": platform.machine(), "cpus": os.cpu_count(),
                "memory_gib": memory_gib(), "kernel": platform.release(), "python": platform.python_version()},
    "tolerance": TOLERANCE, "sampled_data_settings": settings, "sampled_data_matched_accuracy": matched,
    "host": host, "campaign_1000_runs": campaign, "campaign_throughput_one_core": throughput, "cortex_m4_instructions_per_exchange": instructions,
    "cortex_m4_instructions_per_damper_step": step_instructions,
    "bus_budget": budget, "response_time_analysis": response_times, "vm_closed_loop_virtual_time": vm,
}
with open(os.path.join(out, "bench.json"), "w") as f:
    json.dump(merged, f, indent=2)


def percent(x):
    return "failed" if x == float("inf") else f"{x * 100:.4f} %"


md = []
m = merged["machine"]
md.append(f"Machine: {m['processor']} ({m['architecture']}), {m['cpus']} CPUs, {m['memory_gib']} GiB, "
          f"Linux {m['kernel']}, Python {m['python']}; shared with other jobs. One run of `bench/run`.\n")
fair_report = os.path.join(out, "fair", "fair.md")
if not os.path.exists(fair_report):
    sys.exit(f"{fair_report} is missing: bench/peers/run-all writes it")
md.append("### The continuous equations: ours against SciPy and a compiled peer (GSL), matched accuracy\n")
md.append(open(fair_report).read().strip() + "\n")
md.append("### Ours and GSL side by side at their chosen settings (bench/side_by_side.py)\n")
md.append(open(os.path.join(out, "side_by_side.md")).read().strip() + "\n")
md.append("### The sampled-data equations against SciPy: what this measures is Python's per-call overhead\n")
md.append("SciPy has to be called once per 1 ms exchange here (the right-hand side changes at every "
          "exchange): 5,000 `solve_ivp` calls of about 8 evaluations each, so its time is Python's call "
          "overhead, not its solver's. Kept as the cost of that model in SciPy, not as a solver comparison.\n")
md.append(f"Sampled-data equations (our simulator's), matched accuracy: worst peak difference from the reference "
          f"within {TOLERANCE * 100:.2f} %, each tool at its cheapest setting that meets it.\n")
md.append("| half-car 5 s | ours: setting | difference | [ms] | SciPy: setting | difference | [ms] | ratio |")
md.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
for r in matched:
    cells = []
    for name in ("ours", "scipy"):
        c = r[name]
        cells += ["none within tolerance", "", ""] if c is None else [c["setting"], percent(c["worst_difference"]), f"{c['wall_time_s'] * 1e3:.1f}"]
    ratio = "n/a" if r["ratio"] is None else f"{r['ratio']:.0f}x"
    md.append(f"| {r['scenario']}, {r['damper']} | " + " | ".join(cells) + f" | {ratio} |")
md.append("")
md.append("Every setting (worst over the six cases; time per 5 s run, slowest case):\n")
md.append("| tool, setting | worst peak difference | [ms] |")
md.append("| --- | --- | --- |")
for s_ in settings:
    worst = max(c["worst_difference"] for c in s_["cases"])
    slowest = max(c["wall_time_s"] for c in s_["cases"])
    md.append(f"| {'ours' if s_['tool'] == 'ours' else 'SciPy'}, {s_['setting']} | {percent(worst)} | {slowest * 1e3:.1f} |")
md.append("")
md.append("| figure | value |")
md.append("| --- | --- |")
md.append(f"| strut force evaluation (host) | {host['strut_evaluation_ns']:.1f} ns |")
md.append(f"| loopback exchange, 2 nodes (host) | {host['loopback_exchange_ns']:.0f} ns |")
md.append(f"| node exchange on the Cortex-M4 | {instructions} instructions per exchange ({instructions * 1000 / 168e6 * 100:.2f} % of 168 MHz at 1 kHz, "
          f"{instructions * 5000 / 168e6 * 100:.2f} % at 5 kHz, {instructions * 10000 / 168e6 * 100:.2f} % at 10 kHz) |")
md.append(f"| damper step on the Cortex-M4 | {step_instructions} instructions |")
md.append(f"| transmissibility sweep, half-car, 60 points, sequential damper (continuous coupling) | "
          f"{host['sweep_60_points_serial_s']:.2f} s serial, {host['sweep_60_points_parallel_s']:.2f} s on "
          f"{host['parallel_threads']} threads (sampled coupling: {host['sweep_60_points_sampled_parallel_s']:.2f} s) |")
md.append(f"| campaign throughput, one core ({throughput['runs']} random-road runs of "
          f"{throughput['run_duration_s']:g} s, bench/campaign-throughput.toml, best of {throughput['repeats']}) | "
          f"{throughput['runs_per_s_per_core_cpu']} runs per second per core in CPU time "
          f"({throughput['cpu_s']} s), {throughput['runs_per_s_per_core_wall']} in wall time "
          f"({throughput['wall_s']} s) |")
md.append(f"| random-road tune, {campaign['runs']} runs of {campaign['run_duration_s']} s (bench/campaign-1000.toml) | "
          f"{campaign['continuous_wall_s']:.1f} s on {campaign['threads']} threads, continuous coupling "
          f"(sampled: {campaign['sampled_wall_s']:.1f} s) |")
md.append("| cost against simulated duration | " + ", ".join(f"{p['parameter']:.0f} s: {p['wall_time_s'] * 1e3:.1f} ms" for p in host["cost_vs_duration_s"]) + " |")
md.append("| cost against RK4 sub-steps per 1 ms exchange | " + ", ".join(f"{p['parameter']:.0f}: {p['wall_time_s'] * 1e3:.2f} ms" for p in host["cost_vs_substeps_per_exchange"]) + " |")
md.append("| sweep cost against points (all threads) | " + ", ".join(f"{p['parameter']:.0f}: {p['wall_time_s']:.2f} s" for p in host["cost_vs_sweep_points"]) + " |")
md.append(f"| CAN budget at 1 kHz, 1 Mbit/s, 2 nodes | {budget} |")
md.append("")
md.append("Response-time analysis (`damper-host timing --rate 1000`, 1 Mbit/s classic CAN, 2 nodes, "
          "Davis et al. 2007 per frame, and the precedence-aware exchange bound):\n")
md.append("```")
md.extend(response_times)
md.append("```")
md.append("")
md.append("Closed loop over vcan0 (the FD rows: vcan1 at MTU 72) in the VM, in **virtual time** (QEMU `-icount shift=0,sleep=off`: "
          "1 guest instruction = 1 ns, idle time skipped; a 1 GHz in-order CPU's time, not a real PC's, "
          "and not moved by this machine's load). Late: Force frames not in by 0.8 T (held).\n")
md.append("| case | exchanges | late Force frames | deadline misses | latency p50 / p99 / p99.9 / max [us] | wake-up lateness p99 / max [us] |")
md.append("| --- | --- | --- | --- | --- | --- |")
for case in vm:
    b = case["bus"]
    frames = 2 * b["exchanges"]
    wake = b["wakeup_lateness_histogram"]
    wake_cell = "-" if wake["count"] == 0 else f"{wake['p99_us']} / {wake['max_us']}"
    md.append(f"| {case['case']} | {b['exchanges']} ({b['exchanges_per_s']:.0f}/s of virtual time) | "
              f"{b['late_held']} of {frames} ({b['late_held'] / frames * 100:.2f} %) | {b['deadline_misses']} | "
              f"{b['latency_p50_us']} / {b['latency_p99_us']} / {b['latency_p99_9_us']} / {b['latency_max_us']} | {wake_cell} |")
on_time = [c["rate_hz"] for c in vm if c["rate_hz"] and c["bus"]["late_held"] == 0 and c["bus"]["deadline_misses"] == 0]
if on_time:
    md.append("")
    md.append(f"Highest rate tried with 0 late frames and 0 deadline misses in virtual time, classic frames and ordinary scheduling: {max(on_time)} Hz.")
with open(os.path.join(out, "bench.md"), "w") as f:
    f.write("\n".join(md) + "\n")
print("\n".join(md))
print(f"\nwrote {out}/bench.json and {out}/bench.md")
