#!/usr/bin/env python3
"""Error against wall time from `silodem accuracy`: one panel per case, one marker per setting
(colour: dt / Rayleigh time, marker: skin, hollow: float build, black edge: mixed build,
X: neighbour list rebuilt every N steps instead of on displacement), the Pareto front (no
setting both cheaper and more accurate) drawn as a line, the tolerance as a dashed line.

usage: plot_accuracy.py DIR   (reads DIR/accuracy.csv, writes DIR/accuracy.png)
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

d = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(d, "accuracy.csv"))))
cases = list(dict.fromkeys(r["case"] for r in rows))
dts = sorted({float(r["dt_over_rayleigh"]) for r in rows})
skins = sorted({float(r["skin"]) for r in rows})
markers = "osD^v"
cmap = plt.get_cmap("viridis")
cols = 3
nrow = math.ceil(len(cases) / cols)
fig, axes = plt.subplots(nrow, cols, figsize=(4.2 * cols, 3.4 * nrow), squeeze=False)
for ax, case in zip(axes.flat, cases):
    pts = []
    mine = [r for r in rows if r["case"] == case]
    kind = mine[0]["error_kind"]
    positive = [float(r["error"]) for r in mine if 0 < float(r["error"]) < float("inf")]
    floor = min(positive) / 10 if positive else 1e-6
    title = case
    blown = 0  # failed settings, listed in the corner
    for r in mine:
        t, e = float(r["wall_seconds"]), float(r["error"])
        dt, sk = float(r["dt_over_rayleigh"]), float(r["skin"])
        if e == 0 and "finest" in kind:
            title = f"{case} (reference: dt = {dt:g} t_R)"
            continue
        if not math.isfinite(e):
            every = int(r.get("rebuild_every") or 0)
            what = f"{r.get('precision', '')}, dt = {dt:g} t_R" + (f", rebuilt every {every}" if every else "")
            ax.annotate(f"blew up: {what}", (0.03, 0.92 - 0.07 * blown), xycoords="axes fraction",
                        fontsize=7)
            blown += 1
            continue
        shown = max(e, floor)  # an exact result sits on the bottom edge
        pts.append((t, shown, dt, sk))
        colour = cmap(dts.index(dt) / max(1, len(dts) - 1))
        prec = r.get("precision")  # precision.sh merges the builds' rows
        every = int(r.get("rebuild_every") or 0)
        if every:  # the rebuild-policy axis: a fixed interval instead of the displacement trigger
            ax.scatter(t, shown, marker="X", s=50, zorder=3, color=colour,
                       edgecolors="k" if prec == "mixed" else colour)
            ax.annotate(f"every {every}", (t, shown), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
            continue
        ax.scatter(t, shown, marker=markers[skins.index(sk) % len(markers)], s=40, zorder=3,
                   facecolors="none" if prec == "float" else colour,
                   edgecolors="k" if prec == "mixed" else colour,
                   linewidths=1.2 if prec == "mixed" else 1.0)
        se = float(r.get("error_stderr") or 0)
        if se > 0:  # a statistical estimate (the silo cases): one standard error, clipped at 0
            ax.errorbar(t, shown, yerr=[[min(se, shown - floor)], [se]], color=colour, lw=1,
                        capsize=2, zorder=2)
    pts.sort()
    front, best = [], float("inf")
    for t, e, _, _ in pts:
        if e < best:
            front.append((t, e))
            best = e
    if front:
        ax.plot(*zip(*front), color="crimson", lw=1.5, zorder=2, label="Pareto front")
    tol = float(next(r["tolerance"] for r in rows if r["case"] == case))
    if tol > 0:
        ax.axhline(tol, color="grey", ls="--", lw=1, label="tolerance")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("error (" + next(r["error_kind"] for r in rows if r["case"] == case) + ")",
                  fontsize=8)
for ax in list(axes.flat)[len(cases):]:
    ax.axis("off")
handles = [plt.Line2D([], [], ls="", marker="o", color=cmap(i / max(1, len(dts) - 1)),
                      label=f"dt = {dt:g} t_R") for i, dt in enumerate(dts)]
handles += [plt.Line2D([], [], ls="", marker=markers[i % len(markers)], color="k",
                       label=f"skin {sk:g} d") for i, sk in enumerate(skins)]
if any(r.get("precision") == "float" for r in rows):
    handles.append(plt.Line2D([], [], ls="", marker="o", color="k", markerfacecolor="none",
                              label="float (hollow)"))
if any(r.get("precision") == "mixed" for r in rows):
    handles.append(plt.Line2D([], [], ls="", marker="o", color="lightgrey", markeredgecolor="k",
                              label="mixed (black edge)"))
if any(int(r.get("rebuild_every") or 0) for r in rows):
    handles.append(plt.Line2D([], [], ls="", marker="X", color="k",
                              label="rebuilt every N steps (unchecked)"))
handles += [plt.Line2D([], [], color="crimson", label="Pareto front"),
            plt.Line2D([], [], color="grey", ls="--", label="tolerance")]
fig.tight_layout(rect=(0, 0.08, 1, 1))
fig.legend(handles=handles, loc="lower center", fontsize=8, ncol=min(6, len(handles)))
fig.savefig(os.path.join(d, "accuracy.png"), dpi=120)
