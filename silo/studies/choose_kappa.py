#!/usr/bin/env python3
"""Chooses the force-limited drive's kappa from a drive_table record (summarize_drive.py --record).

usage: choose_kappa.py TABLE.json [--overlap-bound 0.3] [--margin 0.67]

The rule (docs/perturbation-drive.md): the largest kappa of the table, the closest to SPEC's
kinematic drive, whose cells pass
  - at the highest gravity: no replica blown up, and the deepest overlap below
    margin * overlap_bound (the margin leaves room for the orifices the table does not hold);
  - at 9.81 m/s^2: <s> within two combined standard errors of the kinematic cell.
Prints kappa on stdout and the verdict of every kappa on stderr; exits 1 if none passes.
"""
import argparse
import json
import math
import sys

ap = argparse.ArgumentParser()
ap.add_argument("table")
ap.add_argument("--overlap-bound", type=float, default=0.3)
ap.add_argument("--margin", type=float, default=0.67)
a = ap.parse_args()
cells = json.load(open(a.table))["cells"]
g_high = max(c["gravity"] for c in cells)
kin = [c for c in cells if c["drive"] == "kinematic" and abs(c["gravity"] - 9.81) < 1e-6]


def agrees(c, k):
    if c["mean_avalanche"] is None or k["mean_avalanche"] is None:
        return False, "no avalanches"
    se = math.hypot(c["stderr_avalanche"] or 0.0, k["stderr_avalanche"] or 0.0)
    diff = c["mean_avalanche"] - k["mean_avalanche"]
    return abs(diff) <= 2 * se, f"<s> {c['mean_avalanche']:.1f} vs kinematic {k['mean_avalanche']:.1f} (2 SE = {2 * se:.1f})"


passing = []
for kappa in sorted({c["kappa"] for c in cells if c["drive"] == "force_limited"}):
    mine = [c for c in cells if c["drive"] == "force_limited" and c["kappa"] == kappa]
    why, ok = [], True
    for c in mine:
        if c["gravity"] == g_high:
            bound = a.margin * a.overlap_bound
            ov = c["max_overlap_r"]
            if c["replicas_blown_up"] or c["n_avalanches"] == 0 or ov is None or ov >= bound:
                ok = False
            why.append(f"g={g_high:g}: {c['replicas_blown_up']}/{c['replicas']} blown up, "
                       f"deepest overlap {ov if ov is None else round(ov, 3)} r (< {bound:.2f})")
        elif abs(c["gravity"] - 9.81) < 1e-6 and kin:
            good, text = agrees(c, kin[0])
            ok &= good
            why.append("g=9.81: " + text)
    print(f"kappa {kappa:g}: {'pass' if ok else 'fail'}; " + "; ".join(why), file=sys.stderr)
    if ok:
        passing.append(kappa)
if not passing:
    print("no kappa passes", file=sys.stderr)
    sys.exit(1)
print(f"{max(passing):g}")
