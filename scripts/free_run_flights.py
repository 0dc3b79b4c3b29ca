#!/usr/bin/env python3
"""Free-run flights of the five-node graph, timed and judged by the plant.

Runs `haltere launch` on the free-run graph of launch_configs/fly.yaml
(params launch_configs/params/fly.params.yaml), one flight at a time, and
reads the plant's log line `flight ended at t = T s (step N): OUTCOME`.
Optionally kills flight_control with SIGKILL KILL_AT s (wall) after the
plant's clock started, and lets launch respawn it RESPAWN_DELAY s later.
Prints one JSON line per flight and a summary per seed, with the embedded
run's time to target (`haltere fly --seed S`) next to it.

  scripts/free_run_flights.py --bin-dir target/release --seeds 8086,3,5 --flights 10
  scripts/free_run_flights.py --bin-dir target/release --seeds 8086,3,5 --flights 10 --kill-at 2 --respawn-delay 1

Outcomes: reached_target, collided, left_arena (ground: the floor),
timed_out, diverged, or `no end` (none within the scenario's duration plus
a margin). Uses only the standard library; stdlib subprocess and signals.
"""

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NODES = ["fly_plant", "haltere_sensing", "rate_decoding", "behaviour", "flight_control"]
END = re.compile(r"\[fly_plant\].*flight ended at t = ([0-9.]+) s \(step \d+\): (\w+)(?: \((.*)\))?")


def graph(dir_, params, plant_args, respawn_delay):
    y = f"params_file: {params}\nnodes:\n"
    for n in NODES:
        y += f"  - name: {n}\n    executable: {n}\n"
        if n in ("fly_plant", "behaviour"):
            y += "    scenario: true\n"
        if n == "fly_plant" and plant_args:
            y += "    args: [" + ", ".join(json.dumps(a) for a in plant_args) + "]\n"
        if n == "flight_control" and respawn_delay is not None:
            y += (
                f"    respawn: true\n    respawn_delay: {respawn_delay}\n"
                f"    respawn_max_delay: {respawn_delay}\n"
            )
    path = os.path.join(dir_, "graph.yaml")
    with open(path, "w") as f:
        f.write(y)
    return path


def embedded(bin_dir, seed):
    with tempfile.TemporaryDirectory() as d:
        subprocess.run(
            [os.path.join(bin_dir, "haltere"), "fly", "--seed", str(seed), "--out", d],
            check=True,
            capture_output=True,
        )
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
    return s.get("time_to_target_s") if s.get("reached_target") else None


def flight(args, seed, domain, path):
    cmd = [
        os.path.join(args.bin_dir, "haltere"),
        "launch",
        path,
        "--domain-id",
        str(domain),
        "--seed",
        str(seed),
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    state = {"clock": None, "end": None, "pid": None}

    def read():
        for line in p.stdout:
            lines.append(line)
            now = time.monotonic()
            if line.startswith("[launch] started flight_control"):
                state["pid"] = int(line.rsplit("pid ", 1)[1].split()[0])
            # The clock runs: the start barrier opened, or (no barrier) the
            # plant's first free-run line.
            if state["clock"] is None and (
                "the clock runs" in line or "the clock starts anyway" in line
                or ("[fly_plant]" in line and "free-run mode" in line and not args.barrier)
            ):
                state["clock"] = now
            m = END.search(line)
            if m and state["end"] is None:
                state["end"] = (float(m.group(1)), m.group(2), m.group(3) or "")

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    t_start = time.monotonic()
    killed = None
    while time.monotonic() - t_start < args.wall_limit and state["end"] is None:
        time.sleep(0.02)
        c = state["clock"]
        if args.kill_at is not None and killed is None and c is not None:
            if time.monotonic() >= c + args.kill_at and state["pid"]:
                os.kill(state["pid"], signal.SIGKILL)
                killed = time.monotonic() - c
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=15)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    reader.join(timeout=2)
    end = state["end"]
    text = "".join(lines)
    return {
        "seed": seed,
        "outcome": end[1] if end else "no end",
        "detail": end[2] if end else "",
        "t_end_s": end[0] if end else None,
        "ground_contact": bool(end and end[1] == "left_arena" and end[2] == "ground"),
        "killed_at_s": killed,
        "respawned": text.count("[launch] respawned flight_control"),
        "start_wait_s": (state["clock"] - t_start) if state["clock"] else None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin-dir", default=os.path.join(ROOT, "target/release"))
    ap.add_argument("--seeds", default="8086,3,5")
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--domain-id", type=int, default=206)
    ap.add_argument("--kill-at", type=float, default=None, help="s of wall time after the clock starts")
    ap.add_argument("--respawn-delay", type=float, default=1.0)
    ap.add_argument("--no-barrier", dest="barrier", action="store_false",
                    help="plant started with -p start.barrier:=false")
    ap.add_argument("--old-binaries", action="store_true",
                    help="binaries without the start.* parameters: pass no plant arguments")
    ap.add_argument("--params-file", default=os.path.join(ROOT, "launch_configs/params/fly.params.yaml"))
    ap.add_argument("--wall-limit", type=float, default=40.0, help="s of wall time per flight")
    ap.add_argument("--out", default=None, help="append the JSON lines to this file")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    plant_args = [] if args.old_binaries else ["-p", f"start.barrier:={'true' if args.barrier else 'false'}"]
    if args.old_binaries:
        args.barrier = False
    out = open(args.out, "a") if args.out else None
    summary = {}
    with tempfile.TemporaryDirectory() as d:
        path = graph(d, args.params_file, plant_args, args.respawn_delay if args.kill_at is not None else None)
        for seed in seeds:
            emb = embedded(args.bin_dir, seed)
            runs = []
            for i in range(args.flights):
                r = flight(args, seed, args.domain_id, path)
                r["flight"] = i
                r["embedded_time_to_target_s"] = emb
                line = json.dumps(r)
                print(line, flush=True)
                if out:
                    out.write(line + "\n")
                    out.flush()
                runs.append(r)
            reached = [r["t_end_s"] for r in runs if r["outcome"] == "reached_target"]
            summary[seed] = {
                "embedded_s": emb,
                "flights": len(runs),
                "reached": len(reached),
                "ground_contact": sum(r["ground_contact"] for r in runs),
                "outcomes": {o: sum(r["outcome"] == o for r in runs) for o in sorted({r["outcome"] for r in runs})},
                "median_time_to_target_s": statistics.median(reached) if reached else None,
                "min_max_s": [min(reached), max(reached)] if reached else None,
            }
    for seed, s in summary.items():
        ratio = (
            s["median_time_to_target_s"] / s["embedded_s"]
            if s["median_time_to_target_s"] and s["embedded_s"]
            else None
        )
        s["median_over_embedded"] = ratio
        print(json.dumps({"summary_seed": seed, **s}), flush=True)


if __name__ == "__main__":
    sys.exit(main())
