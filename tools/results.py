#!/usr/bin/env python3
"""Runs every built-in scenario with `afc compare --json` and prints the README's results tables
(markdown). Usage: python3 tools/results.py [path/to/afc]  (default target/release/afc)."""
import json, subprocess, sys

afc = sys.argv[1] if len(sys.argv) > 1 else "target/release/afc"
names = [l.split()[0] for l in subprocess.run([afc, "list"], check=True, capture_output=True, text=True).stdout.splitlines() if l.strip()]

def seg_line(s):
    return " · ".join(f"{g['start_s']:.0f}–{g['end_s']:.0f}: {g['peak']:.2g}/{g['tail_peak']:.1g}" for g in s["segments"])

print("| scenario | allocation | RMS | peak | per segment: peak / peak over last 10 % | clipped steps | force lost (RMS) | in boxes | fallbacks |")
print("|---|---|---|---|---|---|---|---|---|")
for n in names:
    out = subprocess.run([afc, "compare", n, "--json", "--out", f"runs/{n}"], check=True, capture_output=True, text=True).stdout
    d = json.loads(out)
    for k in ("fixed", "qp"):
        s = d[k]
        print(f"| {n} | {k} | {s['tracking']['rms']:.3g} | {s['tracking']['peak']:.3g} | {seg_line(s)} | {100*s['saturation_fraction']:.2f} % | {s['force_error_rms']:.3g} | {'yes' if s['estimates_inside_boxes'] else 'NO'} | {s['solver_fallbacks']} |")
