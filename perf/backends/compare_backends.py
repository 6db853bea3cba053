#!/usr/bin/env python3
"""Compares two runs of run_backend_ensemble.sh (e.g. OpenMP and CUDA): per orifice, the mean
avalanche size <s> pooled over the replicas' counted avalanches with its standard error, and
the discharge rate (grains per second of flow, pooled: all grains over all flow time of the
avalanches of at least MIN_SIZE grains) with its standard error from the scatter between
replicas. Prints the differences in units of their combined error and in percent.
Several sets of the same study (run_backend_ensemble.sh with another SEED0) pool: give each
side its directories in the same order, comma-separated.

usage: compare_backends.py DIR_A[,DIR_A2...] DIR_B[,DIR_B2...] [--min-size 50] [--json]
"""
import argparse
import csv
import glob
import json
import math
import os


def load(d):
    """Each finished replica (its directory name) -> its orifice, counted avalanches and backend."""
    reps, unfinished = {}, []
    found = sorted(glob.glob(os.path.join(d, "replica_*")))
    if not found:
        raise SystemExit(f"compare_backends: {d} holds no replica_* directories")
    for rep in found:
        name = os.path.basename(rep)
        if not os.path.exists(os.path.join(rep, "summary.json")):
            unfinished.append(name)  # a run cut off before this one finished
            continue
        s = json.load(open(os.path.join(rep, "summary.json")))
        rows = [r for r in csv.DictReader(open(os.path.join(rep, "avalanches.csv")))
                if r["counted"] == "true"]
        reps[name] = {"pi2": round(s["pi2"], 6), "backend": s["backend"], "seed": s.get("seed"),
                      "sizes": [int(r["size"]) for r in rows],
                      "flows": [(int(r["size"]), float(r["duration"])) for r in rows]}
    if unfinished:
        print(f"{d}: {len(unfinished)} unfinished replicas: {' '.join(unfinished)}")
    return reps


def group(reps, names):
    groups = {}
    for n in names:
        r = reps[n]
        g = groups.setdefault(r["pi2"], {"sizes": [], "flows": [], "backend": r["backend"]})
        g["sizes"] += r["sizes"]
        g["flows"].append(r["flows"])
    return groups


def mean_err(x):
    n = len(x)
    m = sum(x) / n
    sd = math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1)) if n > 1 else float("nan")
    return m, sd / math.sqrt(n), n


def rate(flows, min_size):
    # One rate per replica (its grains over its flow time), then their mean and scatter.
    per = []
    for f in flows:
        g = sum(s for s, t in f if s >= min_size)
        t = sum(t for s, t in f if s >= min_size)
        if t > 0:
            per.append(g / t)
    return mean_err(per) if len(per) > 1 else (float("nan"), float("nan"), len(per))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--min-size", type=int, default=50)
    ap.add_argument("--json", action="store_true")
    o = ap.parse_args()
    da, db = o.a.split(","), o.b.split(",")
    if len(da) != len(db):
        raise SystemExit(f"compare_backends: {len(da)} directories against {len(db)}: "
                         "give each side the same sets, in the same order")
    ra_, rb_ = {}, {}
    for k, (x, y) in enumerate(zip(da, db)):
        ra_.update({f"{k}/{n}": r for n, r in load(x).items()})
        rb_.update({f"{k}/{n}": r for n, r in load(y).items()})
    # The same replicas on both sides: the ones a cut-off run finishes first are those with the
    # shortest runs, so pooling all of one side against some of the other would bias both.
    both = sorted(set(ra_) & set(rb_))
    # The same study on both sides: replica for replica, the same seed and orifice.
    differ = [n for n in both if (ra_[n]["seed"], ra_[n]["pi2"]) != (rb_[n]["seed"], rb_[n]["pi2"])]
    if differ:
        raise SystemExit(f"compare_backends: {len(differ)} replicas differ in seed or orifice "
                         f"between the sides (first: {differ[0]}): not the same sets")
    left = sorted(set(ra_) ^ set(rb_))
    if left:
        print(f"compared on the {len(both)} replicas finished in both; left out: {' '.join(left)}")
    A, B = group(ra_, both), group(rb_, both)
    out = []
    for pi2 in sorted(set(A) & set(B)):
        a, b = A[pi2], B[pi2]
        sa, sb = mean_err(a["sizes"]), mean_err(b["sizes"])
        ra, rb = rate(a["flows"], o.min_size), rate(b["flows"], o.min_size)
        row = {"pi2": pi2, "backends": [a["backend"], b["backend"]],
               "mean_avalanche": [sa[0], sb[0]], "stderr_avalanche": [sa[1], sb[1]],
               "n_avalanches": [sa[2], sb[2]],
               "mean_avalanche_diff_sigma": (sb[0] - sa[0]) / math.hypot(sa[1], sb[1])
               if math.hypot(sa[1], sb[1]) > 0 else float("nan"),
               "discharge_rate": [ra[0], rb[0]], "discharge_rate_stderr": [ra[1], rb[1]],
               "discharge_rate_replicas": [ra[2], rb[2]]}
        if ra[2] > 1 and rb[2] > 1 and math.hypot(ra[1], rb[1]) > 0:
            row["discharge_rate_diff_percent"] = 100 * (rb[0] - ra[0]) / ra[0]
            row["discharge_rate_diff_sigma"] = (rb[0] - ra[0]) / math.hypot(ra[1], rb[1])
        out.append(row)
    if o.json:
        print(json.dumps(out, indent=1))
        return
    for r in out:
        print(f"D/d = {r['pi2']:g} ({r['backends'][0]} / {r['backends'][1]})")
        print(f"  <s> = {r['mean_avalanche'][0]:.3g} ± {r['stderr_avalanche'][0]:.2g} "
              f"({r['n_avalanches'][0]}) / {r['mean_avalanche'][1]:.3g} ± {r['stderr_avalanche'][1]:.2g} "
              f"({r['n_avalanches'][1]}): {r['mean_avalanche_diff_sigma']:+.2f} sigma")
        if "discharge_rate_diff_percent" in r:
            print(f"  discharge rate (avalanches >= {o.min_size} grains) = "
                  f"{r['discharge_rate'][0]:.4g} ± {r['discharge_rate_stderr'][0]:.2g} / "
                  f"{r['discharge_rate'][1]:.4g} ± {r['discharge_rate_stderr'][1]:.2g} grains/s "
                  f"({r['discharge_rate_replicas'][0]} / {r['discharge_rate_replicas'][1]} replicas): "
                  f"{r['discharge_rate_diff_percent']:+.2f} % = {r['discharge_rate_diff_sigma']:+.2f} sigma")


if __name__ == "__main__":
    main()
