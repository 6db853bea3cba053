#!/usr/bin/env python3
"""Early clog confirmation (protocol.early_clog_kinetic_energy) against the reference wait
(t_wait with no crossing): <s>, its standard error, wall time and the share of simulated time
per protocol state, at two orifice sizes, on a scene (default: the tiny test silo).

usage: perf/protocol/early_clog.py SILODEM OUT [--scene S.toml] [--orifices D1,D2]
                                   [--avalanches N] [--threshold J]
The threshold defaults to the scene's settle threshold (the issue's "at rest").
"""
import argparse
import json
import os
import subprocess
import tomllib

here = os.path.dirname(os.path.abspath(__file__))
ap = argparse.ArgumentParser()
ap.add_argument("silodem")
ap.add_argument("out")
ap.add_argument("--scene", default=os.path.join(here, "..", "..", "tests", "cli", "tiny_silo.toml"))
ap.add_argument("--orifices", default="0.025,0.03")
ap.add_argument("--avalanches", type=int, default=60)
ap.add_argument("--threshold", type=float, default=0)
a = ap.parse_args()
with open(a.scene, "rb") as f:
    scene = tomllib.load(f)
# The scene's settle threshold (silodem's defaults: 1e-9 J quasi-2D, 1e-3 J 3D).
default = 1e-9 if scene["scene"]["kind"] == "silo_quasi2d" else 1e-3
threshold = a.threshold or scene.get("protocol", {}).get("settle_kinetic_energy", default)
print(f"early clog threshold {threshold:g} J over the perturbation region")
rows = []
for D in a.orifices.split(","):
    for early in (False, True):
        out = os.path.join(a.out, f"D{D}_{'early' if early else 'wait'}")
        sets = ["--set", f"scene.orifice_diameter={D}", "--set", f"protocol.avalanches={a.avalanches}",
                "--set", "output.snapshot_at_clog=false"]
        if early:
            sets += ["--set", f"protocol.early_clog_kinetic_energy={threshold}"]
        subprocess.run([a.silodem, "run", a.scene, "--out", out, "--quiet", "--overwrite"] + sets, check=True)
        s = json.load(open(os.path.join(out, "summary.json")))
        st = s["state_time"]
        total = sum(st.values())
        rows.append((D, early, s["mean_avalanche"], s["stderr_avalanche"], s["n_avalanches"],
                     s["wall_seconds"], s["simulated_time"], {k: v / total for k, v in st.items()},
                     s.get("early_clogs", 0), s["mean_flow_rate"]))
print(f"{'D (m)':>6} {'mode':>6} {'<s>':>7} {'stderr':>7} {'n':>4} {'wall s':>7} {'sim s':>7} "
      f"{'clog %':>7} {'perturb %':>9} {'relax %':>8} {'flow %':>7} {'early':>6} {'rate':>7}")
for D, early, m, se, n, w, t, share, ec, rate in rows:
    print(f"{D:>6} {'early' if early else 'wait':>6} {m:7.3f} {se:7.3f} {n:4d} {w:7.1f} {t:7.2f} "
          f"{100 * share['clog']:7.1f} {100 * share['perturb']:9.1f} {100 * share['relax']:8.1f} "
          f"{100 * share['flow']:7.1f} {ec:6d} {rate:7.1f}")
