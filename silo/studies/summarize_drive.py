#!/usr/bin/env python3
"""Tabulates a perturbation-drive study (silo/studies/drive_*.toml) from its sweep folder.

usage: summarize_drive.py SWEEP_DIR [--record OUT.json --card NAME --commit HASH --command CMD]

Per cell (one sweep point): the drive and kappa, g, D/d, the counted avalanches pooled over
its replicas with <s> and its standard error, the replicas that blew up, and over every
perturbation of the cell the deepest overlap (radii), the largest contact force (grain
weights) and the mean rise (in d) of the grains in the region at its start. Prints a
Markdown table; --record also writes the rows with the run's provenance as JSON.
"""
import argparse
import csv
import datetime
import json
import math
import os
import sys

ap = argparse.ArgumentParser()
ap.add_argument("sweep")
ap.add_argument("--record")
ap.add_argument("--card", default="")
ap.add_argument("--commit", default="")
ap.add_argument("--command", default="")
a = ap.parse_args()

points = list(csv.DictReader(open(os.path.join(a.sweep, "points.csv"))))
rows = []
for p in points:
    k = int(p["point"])
    pdir = os.path.join(a.sweep, "points", f"p{k:04d}")
    sizes, overlap, force, rise, blown, replicas = [], [], [], [], 0, 0
    d = None
    for r in sorted(os.listdir(pdir)) if os.path.isdir(pdir) else []:
        rdir = os.path.join(pdir, r)
        replicas += 1
        blown += os.path.exists(os.path.join(rdir, "blowup.json"))
        if d is None and os.path.exists(os.path.join(rdir, "scene.toml")):
            for line in open(os.path.join(rdir, "scene.toml")):
                if line.strip().startswith("grain_diameter"):
                    d = float(line.split("=")[1].split("#")[0])
                    break
        av = os.path.join(rdir, "avalanches.csv")
        if not os.path.exists(av):
            continue
        for x in csv.DictReader(open(av)):
            if x["counted"] == "true":
                sizes.append(int(x["size"]))
            if x.get("perturb_max_overlap_r"):
                overlap.append(float(x["perturb_max_overlap_r"]))
                force.append(float(x["perturb_max_force_weights"]))
                rise.append(float(x["perturb_mean_rise_m"]))
    # Keys the sweep set for every point are not columns of points.csv: a replica's summary
    # has them (runs that did not finish have none).
    summ = {}
    for r in sorted(os.listdir(pdir)) if os.path.isdir(pdir) else []:
        f = os.path.join(pdir, r, "summary.json")
        if os.path.exists(f):
            summ = json.load(open(f))
            break

    def key(column, summary_key):
        v = p.get(column)
        return v if v not in (None, "") else summ.get(summary_key)

    n = len(sizes)
    mean = sum(sizes) / n if n else None
    se = math.sqrt(sum((s - mean) ** 2 for s in sizes) / (n - 1) / n) if n > 1 else None
    diameter = d or 0.01
    rows.append({
        "drive": str(key("protocol.perturb_drive", "perturb_drive") or "").strip("'\""),
        "kappa": float(key("protocol.perturb_max_force", "perturb_max_force") or "nan"),
        "pull_weights": summ.get("perturb_pull_weights"),
        "gravity": float(key("scene.gravity", "gravity")),
        "D_over_d": float(p["pi2"]),
        "replicas": replicas,
        "replicas_blown_up": blown,
        "n_avalanches": n,
        "mean_avalanche": mean,
        "stderr_avalanche": se,
        "perturbations": len(overlap),
        "max_overlap_r": max(overlap) if overlap else None,
        "max_force_weights": max(force) if force else None,
        "mean_rise_d": sum(rise) / len(rise) / diameter if rise else None,
    })


def fmt(v, spec):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


print("| drive | κ | g (m/s²) | D/d | avalanches | ⟨s⟩ ± SE | blown up | perturbations "
      "| deepest overlap (r) | largest force (weights) | mean rise (d) |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    kappa = "-" if r["drive"] == "kinematic" else fmt(r["kappa"], "g")
    if r["pull_weights"] is not None and r["drive"] != "kinematic" and r["pull_weights"] < r["kappa"]:
        kappa += f" (pull {r['pull_weights']:.3g})"
    print(f"| {r['drive']} | {kappa} | {r['gravity']:g} | {r['D_over_d']:g} | {r['n_avalanches']} "
          f"| {fmt(r['mean_avalanche'], '.1f')} ± {fmt(r['stderr_avalanche'], '.1f')} "
          f"| {r['replicas_blown_up']}/{r['replicas']} | {r['perturbations']} "
          f"| {fmt(r['max_overlap_r'], '.3f')} | {fmt(r['max_force_weights'], '.0f')} "
          f"| {fmt(r['mean_rise_d'], '.2f')} |")

if a.record:
    rec = {"date": datetime.date.today().isoformat(), "commit": a.commit, "card": a.card,
           "backend": points[0].get("backend", "") if points else "", "precision": "double",
           "command": a.command, "cells": rows}
    with open(a.record, "w") as f:
        json.dump(rec, f, indent=1, allow_nan=False, default=str)
        f.write("\n")
    print(f"wrote {a.record}", file=sys.stderr)
