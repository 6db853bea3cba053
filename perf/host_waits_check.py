#!/usr/bin/env python3
"""Checks perf/host_waits.cpp on a short run: silodem with the library loaded as a Kokkos tool
writes a table whose rows name the engine's own fences, with counts that match the run, and a
table of allocations that names the engine's arrays.
usage: host_waits_check.py SILODEM LIBRARY SOURCE_DIR WORK_DIR"""
import os
import re
import shutil
import subprocess
import sys

silodem, lib, source, work = sys.argv[1:5]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
table = os.path.join(work, "host_waits.txt")
env = dict(os.environ, KOKKOS_TOOLS_LIBS=os.path.abspath(lib), SILODEM_HOST_WAITS_OUT=table)
steps = 200
scene = os.path.join(source, "silo", "examples", "hopper.toml")
r = subprocess.run([silodem, "run", scene, "--quiet", "--out", os.path.join(work, "out"),
                    "--set", "run.timestep=2e-5", "--set", f"run.duration={steps * 2e-5}",
                    "--set", "output.snapshot_every=0"],
                   env=env, capture_output=True, text=True)
failures = []
if r.returncode != 0:
    failures.append(f"silodem exit {r.returncode}: {r.stderr[-800:]}")
elif not os.path.exists(table):
    failures.append(f"no table written to {table}; stderr: {r.stderr[-800:]}")
else:
    text = open(table).read()
    waits, _, allocs = text.partition("\n\n")
    lines = waits.splitlines() or [""]
    head = re.match(r"host waits: (\d+) labels, ([0-9.e+-]+) s summed", lines[0])
    rows = {}
    for line in lines[2:]:
        count, seconds, each, label = line.split(None, 3)
        rows[label] = (int(count), float(seconds))
    alines = allocs.splitlines() or [""]
    ahead = re.match(r"allocations: (\d+) labels, (\d+) in all", alines[0])
    arows = {}
    for line in alines[2:]:
        count, mb, label = line.split(None, 2)
        arows[label] = (int(count), float(mb))
    if not ahead or int(ahead.group(1)) != len(arows):
        failures.append(f"allocation header does not count its rows: {alines[0]} ({len(arows)} rows)")
    elif int(ahead.group(2)) != sum(c for c, _ in arows.values()):
        failures.append(f"allocation total {ahead.group(2)} is not the sum of its rows")
    # The engine's particle arrays are allocated once, at least, under their own labels.
    if not any(label.endswith(" silodem::grains::position") and c >= 1 for label, (c, _) in arows.items()):
        failures.append(f"no allocation of silodem::grains::position among {sorted(arows)[:12]}")
    if not head or int(head.group(1)) != len(rows):
        failures.append(f"header does not count the rows: {lines[0]} ({len(rows)} rows)")
    if any(c <= 0 or s < 0 for c, s in rows.values()):
        failures.append("a row with no count or a negative time")
    if head and not float(head.group(2)) > 0:
        failures.append(f"no time recorded at all: {lines[0]}")
    advance = [c for label, (c, s) in rows.items() if label == "fence  silodem::Engine::advance"]
    # The run's advance calls each end with one fence: at least one, at most one per step.
    if not advance or not 1 <= advance[0] <= steps:
        failures.append(f"Engine::advance fences: {advance} (expected 1..{steps})")
    if not any(label.startswith("copy   ") for label in rows):
        failures.append("no deep copy recorded")
for f in failures:
    print("FAIL:", f)
sys.exit(1 if failures else 0)
