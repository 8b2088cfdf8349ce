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
scipy_free = load("scipy.json")
scipy_1ms = load("scipy_1ms.json")
qemu = open(os.path.join(out, "qemu.txt")).read()
budget = open(os.path.join(out, "budget.txt")).read().strip()
vm = []
if os.path.exists(os.path.join(out, "vm.txt")):
    for line in open(os.path.join(out, "vm.txt")):
        if line.startswith("BENCH "):
            vm.append(json.loads(line[6:]))

instructions = int(re.search(r"cycles: exchange (\d+) instructions", qemu).group(1))
step_instructions = int(re.search(r"cycles: damper step (\d+) instructions", qemu).group(1))

rows = []
worst_agreement = 0.0
for ours in host["half_car_5s"]:
    def match(sc):
        return next(r for r in sc["runs"] if r["scenario"] == ours["scenario"] and r["damper"] == ours["damper"])
    free, capped = match(scipy_free), match(scipy_1ms)
    diffs = [abs(ours[k] - free[k]) / abs(free[k]) for k in ("peak_heave_m", "peak_pitch_rad", "peak_heave_accel_m_s2")]
    worst_agreement = max(worst_agreement, max(diffs))
    rows.append({
        "scenario": ours["scenario"], "damper": ours["damper"],
        "ours_ms": ours["wall_time_s"] * 1e3,
        "scipy_free_ms": free["wall_time_s"] * 1e3, "scipy_1ms_ms": capped["wall_time_s"] * 1e3,
        "ratio_free": free["wall_time_s"] / ours["wall_time_s"],
        "ratio_1ms": capped["wall_time_s"] / ours["wall_time_s"],
        "worst_peak_difference": max(diffs),
    })

merged = {
    "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                "python": platform.python_version()},
    "scipy_vs_ours": rows, "worst_peak_difference": worst_agreement,
    "scipy_tolerance": {"rtol": scipy_free["rtol"], "atol": scipy_free["atol"]},
    "host": host, "cortex_m4_instructions_per_exchange": instructions,
    "cortex_m4_instructions_per_damper_step": step_instructions,
    "bus_budget": budget, "vm_closed_loop": vm,
}
with open(os.path.join(out, "bench.json"), "w") as f:
    json.dump(merged, f, indent=2)

md = []
md.append(f"Machine: {merged['machine']['cpus']} CPUs ({merged['machine']['processor']}), one run of `bench/run`.\n")
md.append("| half-car 5 s | ours [ms] | SciPy RK45 free step [ms] | ratio | SciPy max_step 1 ms [ms] | ratio | worst peak difference |")
md.append("| --- | --- | --- | --- | --- | --- | --- |")
for r in rows:
    md.append(f"| {r['scenario']}, {r['damper']} | {r['ours_ms']:.2f} | {r['scipy_free_ms']:.1f} | {r['ratio_free']:.0f}x | "
              f"{r['scipy_1ms_ms']:.1f} | {r['ratio_1ms']:.0f}x | {r['worst_peak_difference'] * 100:.2f} % |")
md.append("")
md.append("| figure | value |")
md.append("| --- | --- |")
md.append(f"| strut force evaluation (host) | {host['strut_evaluation_ns']:.1f} ns |")
md.append(f"| loopback exchange, 2 nodes (host) | {host['loopback_exchange_ns']:.0f} ns |")
md.append(f"| node exchange on the Cortex-M4 | {instructions} instructions ({instructions * 1000 / 168e6 * 100:.2f} % of 168 MHz at 1 kHz, "
          f"{instructions * 5000 / 168e6 * 100:.2f} % at 5 kHz, {instructions * 10000 / 168e6 * 100:.2f} % at 10 kHz) |")
md.append(f"| damper step on the Cortex-M4 | {step_instructions} instructions |")
md.append(f"| transmissibility sweep, half-car, 60 points | {host['sweep_60_points_serial_s']:.2f} s serial, "
          f"{host['sweep_60_points_parallel_s']:.2f} s on {host['parallel_threads']} threads |")
md.append("| cost against simulated duration | " + ", ".join(f"{p['parameter']:.0f} s: {p['wall_time_s'] * 1e3:.1f} ms" for p in host["cost_vs_duration_s"]) + " |")
md.append("| cost against RK4 sub-steps per 1 ms exchange | " + ", ".join(f"{p['parameter']:.0f}: {p['wall_time_s'] * 1e3:.2f} ms" for p in host["cost_vs_substeps_per_exchange"]) + " |")
md.append("| sweep cost against points (all threads) | " + ", ".join(f"{p['parameter']:.0f}: {p['wall_time_s']:.2f} s" for p in host["cost_vs_sweep_points"]) + " |")
md.append(f"| CAN budget at 1 kHz, 1 Mbit/s, 2 nodes | {budget} |")
for case in vm:
    b = case["bus"]
    md.append(f"| VM, vcan0, {case['case']} | {b['exchanges']} exchanges, {b['exchanges_per_s']:.0f}/s; latency p50 {b['latency_p50_us']} us, "
              f"p99 {b['latency_p99_us']} us, max {b['latency_max_us']} us; {b['late_held']} late of {2 * b['exchanges']} Force frames |")
with open(os.path.join(out, "bench.md"), "w") as f:
    f.write("\n".join(md) + "\n")
print("\n".join(md))
print(f"\nwrote {out}/bench.json and {out}/bench.md")
