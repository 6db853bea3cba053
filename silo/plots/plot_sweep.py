#!/usr/bin/env python3
"""Figures of a sweep or of one silo run (`silodem plot DIR` runs this; PNG and PDF of each in
DIR/plots/):

  scaling_law   ln(<s>+1) against (Pi2-1)^alpha, coloured by sqrt(Pi3), with the fitted plane's
                lines at the sqrt(Pi3) of the points (fit from DIR/fit.json, if there); below
                it, the sweep's Pi3 beside those of the grain materials of published studies
                (silo/data/literature_materials.csv, one row per study), whose marks are
                listed in DIR/plots/scaling_law_materials.json
  ccdf          the complementary cumulative distribution of avalanche sizes per point on a
                log-linear axis, with the geometric law of the same mean (a straight line)
  histogram     the avalanche sizes per point in bins, on a log axis, with the counts the
                geometric law of the same mean expects in each bin
  discharge     the mean flow rate during avalanches against D/d, coloured by gravity
  arch          a clog snapshot near the orifice: grains as circles, contact forces as lines
                whose width follows the normal force (needs output.snapshot_at_clog = true)

A sweep directory (DIR/points.csv) gives all five; a run directory (DIR/avalanches.csv, no
points.csv) gives ccdf, histogram and arch for its one point. As in points.csv, each point
pools the counted avalanches of every replica with an avalanches.csv (also one that blew up or
failed, with what it counted before it stopped); a point short of its target (complete = 0) is
drawn hollow on the scaling law, as `silodem fit` uses it with a warning.

usage: plot_sweep.py DIR [--dim 2|3] [--materials CSV]

--materials: the literature table to mark (default: data/literature_materials.csv beside this
script's folder, silo/data in the source tree and share/silodem/data installed). Without that
table the scaling law is drawn without the marks, and a line says so.
"""
import csv
import glob
import json
import math
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

d = sys.argv[1]
dim = int(sys.argv[sys.argv.index("--dim") + 1]) if "--dim" in sys.argv else 2
# Found from this file, not from the working directory: silo/plots -> silo/data in the source
# tree, share/silodem/plots -> share/silodem/data installed.
materials_csv = (Path(sys.argv[sys.argv.index("--materials") + 1]) if "--materials" in sys.argv
                 else Path(__file__).resolve().parent.parent / "data" / "literature_materials.csv")
out = os.path.join(d, "plots")
os.makedirs(out, exist_ok=True)
single_run = not os.path.exists(os.path.join(d, "points.csv"))
if single_run:
    summary = json.load(open(os.path.join(d, "summary.json")))
    # The run as a one-point table: its own directory is its only replica.
    rows = [{"point": "0", "pi2": str(summary["pi2"]), "complete": "0"}]
else:
    rows = [r for r in csv.DictReader(open(os.path.join(d, "points.csv")))]
    # A table written by hand (the columns fit reads) has neither point numbers nor a complete
    # column: each row is a finished point of its own.
    for i, r in enumerate(rows):
        r.setdefault("point", str(i))
        r.setdefault("complete", "1")
        r.setdefault("mean_flow_rate", "nan")
# Every point with a counted avalanche (complete or not, as the fit takes them).
done = [r for r in rows if r.get("mean_avalanche", "nan") != "nan"]


def replica_dirs(k):
    """The replicas of point k that points.csv pools: every one with an avalanches.csv."""
    dirs = [d] if single_run else sorted(glob.glob(os.path.join(d, "points", f"p{k:04d}", "r*")))
    return [r for r in dirs if os.path.exists(os.path.join(r, "avalanches.csv"))]
fit = json.load(open(os.path.join(d, "fit.json"))) if os.path.exists(os.path.join(d, "fit.json")) else None
alpha = fit["alpha"] if fit else float(dim)
made = []


def save(fig, name):
    for ext in ("png", "pdf"):
        fig.savefig(os.path.join(out, f"{name}.{ext}"), dpi=130)
    plt.close(fig)
    made.append(name)


def f(r, k):
    return float(r[k])


def literature_materials(path):
    """The rows of the literature table with a known pi3, oldest study first, or None when
    there is no table."""
    if not path.exists():
        return None
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["pi3"] != ""]
    for r in rows:
        r["study"] = f"{r['reference']} {r['year']}"
        # Open marks: the paper estimated rho or E instead of taking the authors' value.
        r["estimated"] = r["density_estimated"] != "no" or r["youngs_modulus_estimated"] != "no"
    return sorted(rows, key=lambda r: (r["year"], r["reference"]))


def draw_materials(ax, materials, sweep_pi3, cmap, cnorm):
    """The strip under the scaling law: a log Pi3 axis, the sweep's Pi3 in its colours on the
    top row, then one row per study with its materials (colour: geometry; open: estimated).
    Pi3 = 0 (rigid grains) has no place on a log axis: it sits at the left edge, labelled.
    Returns the marks drawn, for the sidecar."""
    positive = [v for v in sweep_pi3 + [float(r["pi3"]) for r in materials] if v > 0] or [1e-6]
    lo, hi = min(positive) / 4, max(positive) * 4
    system_of = {r["study"]: r["system"] for r in materials}
    simulated = {r["study"] for r in materials if r["material"].startswith("Simulation")}
    studies = list(system_of)
    colours = {k: plt.get_cmap("tab10")(i) for i, k in enumerate(dict.fromkeys(system_of.values()))}
    # The geometry in the study's label, in its marks' colour: no legend to crowd the figure.
    labels = ["this sweep"] + [f"{k}, {system_of[k].replace(' bottom', '').replace(' deg', '°')}"
                               + (", sim." if k in simulated else "") for k in studies]
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(len(labels) - 0.4, -0.6)
    ax.set_yticks(range(len(labels)), labels, fontsize=6.5)
    for tick, k in zip(ax.get_yticklabels()[1:], studies):
        tick.set_color(colours[system_of[k]])
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(axis="x", which="major", lw=0.3, color="#ddd")
    for v in sorted(set(sweep_pi3)):
        ax.scatter([max(v, lo)], [0], marker="s", s=22, color=cmap(cnorm(math.sqrt(v))),
                   clip_on=False, zorder=3)
    ax.axvspan(max(min(sweep_pi3), lo), max(sweep_pi3), color="#e4e4e4", lw=0, zorder=0)
    marks = []
    for r in materials:
        v, y = float(r["pi3"]), 1 + studies.index(r["study"])
        colour = colours[r["system"]]
        ax.scatter([max(v, lo)], [y], marker="<" if v == 0 else "o", s=20, zorder=3,
                   clip_on=False, linewidths=1, edgecolors=colour,
                   facecolors="none" if r["estimated"] else colour)
        if v == 0:
            ax.annotate(r"$\Pi_3 = 0$", (lo, y), xytext=(6, 0), textcoords="offset points",
                        va="center", fontsize=6)
        marks.append({"material": r["material"], "study": r["study"], "system": r["system"],
                      "pi3": v, "estimated": r["estimated"]})
    ax.set_xlabel(r"$\Pi_3 = \rho g d / E$ at g = 9.81 m/s² (open: the paper estimated ρ or E;"
                  " shaded: this sweep)", fontsize=7)
    top = ax.secondary_xaxis("top", functions=(lambda v: v ** 0.5, lambda v: v ** 2))
    top.set_xlabel(r"$\sqrt{\Pi_3}$", fontsize=8, labelpad=2)
    top.tick_params(labelsize=7)
    return marks


# The scaling law.
if done:
    materials = literature_materials(materials_csv)
    if materials is None:
        print(f"plot_sweep: no literature table at {materials_csv}: scaling law drawn without "
              "its materials", file=sys.stderr)
    if materials:
        fig, (ax, strip) = plt.subplots(
            2, 1, figsize=(6.4, 8), layout="constrained",
            gridspec_kw={"height_ratios": [4.5, 0.2 * (len(set(r["study"] for r in materials)) + 1)]})
    else:
        fig, ax = plt.subplots(figsize=(6, 4.5))
    x = [(f(r, "pi2") - 1) ** alpha for r in done]
    y = [math.log1p(f(r, "mean_avalanche")) for r in done]
    e = [f(r, "stderr_avalanche") / (f(r, "mean_avalanche") + 1) for r in done]
    c = [math.sqrt(f(r, "pi3")) for r in done]
    ax.errorbar(x, y, yerr=e, fmt="none", ecolor="grey", lw=0.8, zorder=1)
    norm = matplotlib.colors.Normalize(min(c), max(c))
    full = [r["complete"] == "1" for r in done]
    ax.scatter([v for v, ok in zip(x, full) if ok], [v for v, ok in zip(y, full) if ok],
               c=[v for v, ok in zip(c, full) if ok], cmap="viridis", norm=norm, zorder=2, s=30)
    if not all(full):
        # Short of their target: hollow, in the colour of their sqrt(Pi3).
        ax.scatter([v for v, ok in zip(x, full) if not ok], [v for v, ok in zip(y, full) if not ok],
                   facecolors="none", edgecolors=[plt.get_cmap("viridis")(norm(v))
                                                  for v, ok in zip(c, full) if not ok],
                   zorder=2, s=30, label="complete = 0 (short of its target)")
        ax.legend(fontsize=7)
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax,
                 label=r"$\sqrt{\Pi_3}$")
    sidecar = {"table": str(materials_csv), "table_found": materials is not None, "marks": []}
    if materials:
        sidecar["marks"] = draw_materials(strip, materials, [f(r, "pi3") for r in done],
                                          plt.get_cmap("viridis"), norm)
    with open(os.path.join(out, "scaling_law_materials.json"), "w") as fh:
        json.dump(sidecar, fh, indent=1)
    if fit:
        xs = [0, max(x) * 1.05]
        for s3 in sorted(set(c)):
            ax.plot(xs, [fit["A"] * v + fit["B"] * s3 for v in xs], lw=0.8,
                    color=plt.get_cmap("viridis")((s3 - min(c)) / max(1e-300, max(c) - min(c))))
        ax.set_title(f"A = {fit['A']:.4g} ± {fit['A_err']:.2g}, B = {fit['B']:.4g} ± {fit['B_err']:.2g}, "
                     f"χ²/dof = {fit['chi2_per_dof']:.3g}", fontsize=9)
    ax.set_xlabel(rf"$(\Pi_2 - 1)^{{{alpha:g}}}$")
    ax.set_ylabel(r"$\ln(\langle s\rangle + 1)$")
    if not materials:
        fig.tight_layout()  # the two-panel figure lays itself out (constrained)
    save(fig, "scaling_law")

# Avalanche-size distributions.
sizes = {}
for r in rows:
    k = int(r["point"])
    for rep in replica_dirs(k):
        a = os.path.join(rep, "avalanches.csv")
        if os.path.exists(a):
            sizes.setdefault(k, []).extend(
                int(x["size"]) for x in csv.DictReader(open(a)) if x["counted"] == "true")


def finish_distribution(fig, ax, ylabel, title, name):
    """The log axis, labels and legend (a legend for 12 points at most) of a size figure."""
    ax.set_yscale("log")
    ax.set_xlabel("avalanche size s (grains)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    if len(sizes) <= 12:
        ax.legend(fontsize=7)
    fig.tight_layout()
    save(fig, name)


if sizes:
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cmap = plt.get_cmap("plasma")
    for i, (k, s) in enumerate(sorted(sizes.items())):
        if not s:
            continue
        s = sorted(s)
        n = len(s)
        colour = cmap(i / max(1, len(sizes) - 1))
        # P(S >= s) = (n - j)/n from just above the size before the j-th up to the j-th.
        ax.step([0] + s, [1] + [(n - j) / n for j in range(n)], where="pre", color=colour, lw=1,
                label=f"point {k}: <s> = {sum(s) / n:.3g}" if len(sizes) <= 12 else None)
        m = sum(s) / n
        p = m / (m + 1)  # geometric law n(s) = p^s (1-p): P(S >= s) = p^s
        ax.plot([0, s[-1]], [1, p ** s[-1]], color=colour, lw=0.6, ls="--")
    finish_distribution(fig, ax, "P(S ≥ s)", "dashed: geometric law of the same mean (SPEC §5)",
                        "ccdf")

    # The same sizes in bins: counts against what the geometric law of the same mean expects.
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for i, (k, s) in enumerate(sorted(sizes.items())):
        if not s:
            continue
        n, top = len(s), max(s)
        width = max(1, math.ceil((top + 1) / 20))  # about 20 bins of whole sizes
        edges = list(range(0, top + width + 1, width))
        counts = [sum(1 for v in s if a <= v < b) for a, b in zip(edges[:-1], edges[1:])]
        colour = cmap(i / max(1, len(sizes) - 1))
        label = f"point {k}: {n} avalanches" if len(sizes) <= 12 else None
        ax.stairs(counts, edges, color=colour, lw=1, label=label)
        m = sum(s) / n
        p = m / (m + 1)  # expected in [a, b): n (P(S >= a) - P(S >= b)) = n (p^a - p^b)
        expected = [n * (p ** a - p ** b) for a, b in zip(edges[:-1], edges[1:])]
        ax.stairs(expected, edges, color=colour, lw=0.6, ls="--")
    finish_distribution(fig, ax, "avalanches per bin",
                        "dashed: what the geometric law of the same mean expects per bin",
                        "histogram")

# Discharge rate against the orifice.
flowing = [] if single_run else [r for r in rows if r["mean_flow_rate"] not in ("nan", "0")]
if flowing:
    fig, ax = plt.subplots(figsize=(6, 4.5))
    gkey = next((k for k in rows[0] if k.endswith("gravity")), None)
    cval = [f(r, gkey) for r in flowing] if gkey else None
    sc = ax.scatter([f(r, "pi2") for r in flowing], [f(r, "mean_flow_rate") for r in flowing],
                    c=cval, cmap="cividis", norm=matplotlib.colors.LogNorm() if cval else None)
    if cval:
        fig.colorbar(sc, ax=ax, label="g (m/s²)")
    ax.set_xlabel("D / d")
    ax.set_ylabel("flow rate during avalanches (grains/s)")
    fig.tight_layout()
    save(fig, "discharge")

# A clogging arch with its force network.
try:
    import h5py
except ImportError:
    h5py = None
arch = None
if h5py:
    for r in sorted(rows, key=lambda r: f(r, "pi2")):
        k = int(r["point"])
        for h5 in [os.path.join(rep, "particles.h5") for rep in replica_dirs(k)]:
            if not os.path.exists(h5):
                continue
            with h5py.File(h5, "r") as fh:
                for key in sorted(fh["snapshots"].keys(), key=int):
                    if "contacts" in fh["snapshots"][key]:
                        arch = (h5, key, f(r, "pi2"))
                        break
            if arch:
                break
        if arch:
            break
if arch:
    h5, key, pi2 = arch
    with h5py.File(h5, "r") as fh:
        g = fh["snapshots"][key]
        ids, x, rad = g["id"][:], g["position"][:], g["radius"][:]
        c = g["contacts"]
        ia, ib, fn = c["id_a"][:], c["id_b"][:], c["normal_force"][:]
    where = {int(i): j for j, i in enumerate(ids)}
    dgr = 2 * float(rad.mean())
    # Quasi-2D: the x-z plane; 3D: a slab |y| < d through the orifice's axis.
    near = [j for j in range(len(ids)) if abs(x[j][0]) < 6 * dgr and -dgr < x[j][2] < 8 * dgr
            and (dim == 2 or abs(x[j][1]) < dgr)]
    keep = set(near)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.add_collection(PatchCollection([Circle((x[j][0], x[j][2]), rad[j]) for j in near],
                                      facecolor="#e8e8e8", edgecolor="#888", lw=0.5))
    seg, force = [], []
    for a, b, v in zip(ia, ib, fn):
        ja = where.get(int(a))
        if ja is None or ja not in keep:
            continue
        mag = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        if b >= 0:
            jb = where.get(int(b))
            if jb is None or jb not in keep:
                continue
            seg.append([(x[ja][0], x[ja][2]), (x[jb][0], x[jb][2])])
        else:  # a wall: from the centre to the contact point, against the force on the grain
            u = [q / max(mag, 1e-300) for q in v]
            seg.append([(x[ja][0], x[ja][2]), (x[ja][0] - rad[ja] * u[0], x[ja][2] - rad[ja] * u[2])])
        force.append(mag)
    if force:
        top = max(force)
        ax.add_collection(LineCollection(seg, linewidths=[0.3 + 4 * q / top for q in force],
                                         colors="crimson"))
    half = 0.5 * pi2 * dgr  # the orifice: a slot of width D (2D) or a circle's diameter (3D)
    ax.plot([-6 * dgr, -half], [0, 0], color="k", lw=2)
    ax.plot([half, 6 * dgr], [0, 0], color="k", lw=2)
    ax.set_xlim(-6 * dgr, 6 * dgr)
    ax.set_ylim(-dgr, 8 * dgr)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"clog at D/d = {pi2:g} ({os.path.relpath(h5, d)}, snapshot {key}); "
                 "line width: normal force", fontsize=8)
    fig.tight_layout()
    save(fig, "arch")
else:
    print("plot_sweep: no clog snapshot with contacts (run the points with "
          "--set output.snapshot_at_clog=true): no arch figure", file=sys.stderr)
print("plot_sweep: " + ", ".join(f"{out}/{n}.png" for n in made))
