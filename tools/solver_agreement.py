#!/usr/bin/env python3
"""Full-length check that the fast allocation path and Clarabel give the same runs.

Runs every thesis and limit-aware scenario of ch. 4-8 (the 299-pattern banks excepted: their
Clarabel-only runs take hours) with `afc run --allocation qp --solver auto` and with
`--solver clarabel`, and compares the summaries' numbers (tracking, per segment, effort, force
lost, clipped share, final mean chi) to a relative 1e-6 (absolute floor 1e-12).
Prints one line per scenario with the largest relative difference and both wall times.

Usage: python3 tools/solver_agreement.py [path/to/afc] [scenario ...]
(default target/release/afc, every scenario below). Exit status 1 if any scenario disagrees.
"""
import json, subprocess, sys, tempfile

RELATIVE, ABSOLUTE = 1e-6, 1e-12
SCENARIOS = [
    "ch4_lock_in_place", "ch4_sinusoidal_tuned", "ch4_lock_in_place_limited", "ch4_lock_in_place_limited_uniform",
    "ch5_one_failure", "ch5_two_failures_tuned", "ch5_three_failures", "ch5_one_failure_limited", "ch5_two_failures_tuned_limited",
    "ch6_lock_in_place", "ch6_square_wave_basis_tuned", "ch6_lock_in_place_limited", "ch6_lock_in_place_limited_uniform",
    "ch6_lock_in_place_rate_limited",
    "ch7_constant_failure", "ch7_all_unknown", "ch7_constant_failure_limited",
    "ch8_concurrent_failure", "ch8_concurrent_failure_limited",
]

args = sys.argv[1:]
afc = args.pop(0) if args and not args[0].startswith("ch") else "target/release/afc"
names = args or SCENARIOS


def run(name, solver, out):
    cmd = [afc, "run", name, "--allocation", "qp", "--solver", solver, "--json", "--out", out]
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def numbers(s):
    yield "tracking rms", s["tracking"]["rms"]
    yield "tracking peak", s["tracking"]["peak"]
    yield "tracking final", s["tracking"]["final"]
    yield "force lost", s["force_error_rms"]
    yield "clipped share", s["saturation_fraction"]
    for k, g in enumerate(s["segments"]):
        for key in ("rms", "peak", "tail_peak"):
            yield f"segment {k} {key}", g[key]
    for e in s["effort"]:
        yield f"actuator {e['actuator']} rms", e["rms"]
        yield f"actuator {e['actuator']} peak", e["peak"]
    for p in s["estimates"]:
        yield f"{p['name']} final mean chi", p["chi_final_mean"]


bad = 0
with tempfile.TemporaryDirectory() as tmp:
    for name in names:
        auto = run(name, "auto", f"{tmp}/{name}-auto")
        ref = run(name, "clarabel", f"{tmp}/{name}-clarabel")
        worst, where = 0.0, ""
        ok = True
        for (what, a), (_, b) in zip(numbers(auto), numbers(ref)):
            diff = abs(a - b)
            rel = diff / max(abs(a), abs(b)) if max(abs(a), abs(b)) > 0 else 0.0
            if diff > RELATIVE * max(abs(a), abs(b)) + ABSOLUTE:
                ok = False
            if rel > worst and diff > ABSOLUTE:
                worst, where = rel, what
        bad += not ok
        print(f"{name:36s} {'same' if ok else 'DIFFERENT'}  max rel diff {worst:.1e} ({where or '-'})  "
              f"Clarabel solves {auto['clarabel_solves']} vs {ref['clarabel_solves']}  "
              f"wall {auto['wall_time_s']:.1f} s vs {ref['wall_time_s']:.1f} s", flush=True)
sys.exit(1 if bad else 0)
