#!/usr/bin/env python3
"""Campaign throughput on one core: runs `damper-host tune --campaign FILE` with one worker thread
(RAYON_NUM_THREADS=1) REPEAT times, process start, road generation and outputs included, and prints
JSON with the best wall time and the best CPU time (user + system, from the child's rusage) of the
repeats and the runs per second per core of each. On a shared machine the CPU time is the fairer
figure: the wall time also holds the time the process waited for a core.

usage: campaign_throughput.py DAMPER_HOST CAMPAIGN.toml OUT_DIR [--repeat N]
"""
import argparse
import json
import os
import resource
import subprocess
import time
import tomllib


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("damper_host")
    parser.add_argument("campaign")
    parser.add_argument("out_dir")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with open(args.campaign, "rb") as f:
        spec = tomllib.load(f)
    runs = (len(spec["tuning_factors"]) * len(spec["road_classes"]) * len(spec["seeds"])
            * len(spec["durations_s"]))
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    command = [args.damper_host, "tune", "--campaign", args.campaign, "--out", args.out_dir, "--force"]
    walls, cpus = [], []
    for _ in range(args.repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    wall, cpu = min(walls), min(cpus)
    print(json.dumps({
        "campaign": args.campaign, "runs": runs, "run_duration_s": spec["durations_s"][0],
        "threads": 1, "repeats": args.repeat, "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
        "runs_per_s_per_core_wall": round(runs / wall, 1), "runs_per_s_per_core_cpu": round(runs / cpu, 1),
    }))


if __name__ == "__main__":
    main()
