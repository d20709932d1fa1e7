#!/usr/bin/env python3
"""Wall time of whole runs, fixed against QP allocation, one run at a time (not in parallel as
`afc compare` runs them, so the two do not share the machine).

Usage: python3 tools/wall_times.py [--afc PATH] [--reps N] [--solver auto|clarabel] NAME...
       python3 tools/wall_times.py --ch4-ch6          # every ch. 4 and ch. 6 scenario

For each scenario runs `afc run NAME --allocation fixed|qp --json --quiet` N times (default 3),
alternating the two, and prints a markdown table of the median `wall_time_s` (the simulation
loop with its recorders, as the summary reports it), the QP/fixed ratio and the median
`step_latency_ns` of each."""
import argparse, json, statistics, subprocess, tempfile

CH4_CH6 = [
    "ch4_lock_in_place", "ch4_lock_in_place_limited", "ch4_lock_in_place_limited_uniform",
    "ch4_sinusoidal", "ch4_sinusoidal_tuned", "ch6_lock_in_place", "ch6_lock_in_place_limited",
    "ch6_lock_in_place_limited_uniform", "ch6_lock_in_place_rate_limited", "ch6_payload_change",
    "ch6_square_constant_basis", "ch6_square_constant_basis_tuned", "ch6_square_wave_basis",
    "ch6_square_wave_basis_tuned",
]


def run(afc, name, allocation, solver, out):
    cmd = [afc, "run", name, "--allocation", allocation, "--solver", solver, "--json", "--quiet", "--out", out]
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--afc", default="target/release/afc")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--solver", default="auto", choices=["auto", "clarabel"])
    ap.add_argument("--ch4-ch6", action="store_true", help="every ch. 4 and ch. 6 built-in scenario")
    ap.add_argument("names", nargs="*")
    args = ap.parse_args()
    names = (CH4_CH6 if args.ch4_ch6 else []) + args.names
    if not names:
        ap.error("no scenario given")
    print("| scenario | fixed wall | QP wall | QP / fixed | step median fixed / QP |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as out:
        for name in names:
            wall = {"fixed": [], "qp": []}
            step = {"fixed": [], "qp": []}
            for _ in range(args.reps):
                for allocation in ("fixed", "qp"):
                    s = run(args.afc, name, allocation, args.solver, out)
                    wall[allocation].append(s["wall_time_s"])
                    step[allocation].append(s["step_latency_ns"]["median"])
            wf, wq = statistics.median(wall["fixed"]), statistics.median(wall["qp"])
            sf, sq = statistics.median(step["fixed"]), statistics.median(step["qp"])
            print(f"| {name} | {wf:.2f} s | {wq:.2f} s | {wq / wf:.2f} | {sf / 1e3:.2f} / {sq / 1e3:.2f} µs |", flush=True)


if __name__ == "__main__":
    main()
