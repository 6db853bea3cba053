#!/usr/bin/env python3
"""An installed silodem is self-contained: `cmake --install` into a prefix, the prefix moved
elsewhere, and from there `silodem run` on a shipped scene, a tiny sweep and `silodem plot`
of it all work, finding the scripts and scenes relative to the binary (no source tree).

usage: check_install.py CMAKE BUILD_DIR SOURCE_DIR WORK_DIR
"""
import csv
import os
import shutil
import subprocess
import sys

cmake, build, source, work = sys.argv[1:5]
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what)


shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
first, moved = os.path.join(work, "prefix"), os.path.join(work, "moved", "elsewhere")
r = subprocess.run([cmake, "--install", build, "--prefix", first], capture_output=True, text=True)
check(r.returncode == 0, f"cmake --install failed: {r.stdout} {r.stderr}")
os.makedirs(os.path.dirname(moved))
os.rename(first, moved)

# The usual layout, and nothing of the build's Kokkos (silodem links it statically).
top = sorted(os.listdir(moved))
check(top == ["bin", "share"], f"the prefix holds {top}, expected bin and share only")
check(sorted(os.listdir(os.path.join(moved, "bin"))) == ["silodem"],
      f"bin holds {os.listdir(os.path.join(moved, 'bin'))}")
check(sorted(os.listdir(os.path.join(moved, "share"))) == ["silodem"],
      f"share holds {os.listdir(os.path.join(moved, 'share'))}")
share = os.path.join(moved, "share", "silodem")
for rel in ("plots/plot_sweep.py", "plots/plot_accuracy.py", "data/literature_materials.csv",
            "scenes/quasi2d.toml",
            "scenes/silo3d.toml", "sweeps/quasi2d_reference.toml", "sweeps/silo3d_reference.toml",
            "examples/hopper.toml", "examples/hopper_grains.csv"):
    check(os.path.isfile(os.path.join(share, rel)), f"not installed: share/silodem/{rel}")

silodem = os.path.join(moved, "bin", "silodem")
# Run from a folder unrelated to the source and build trees, with nothing pointing at them.
env = {k: v for k, v in os.environ.items() if k != "SILODEM_DATA_DIR"}
env.update(OMP_NUM_THREADS="2", OMP_PROC_BIND="false")


def run(args):
    return subprocess.run([silodem] + args, capture_output=True, text=True, timeout=600,
                          cwd=work, env=env)


r = run(["info"])
check(r.returncode == 0 and f"shipped files: {os.path.normpath(share)}" in r.stdout,
      f"info does not name the moved share/silodem: {r.stdout} {r.stderr}")
check("Kokkos build: Kokkos 4." in r.stdout, f"info does not say which Kokkos: {r.stdout}")

# A shipped particle scene, read from the moved prefix.
out = os.path.join(work, "hopper")
r = run(["run", os.path.join(share, "examples", "hopper.toml"), "--quiet", "--set",
         "run.duration=0.01", "--out", out])
check(r.returncode == 0 and os.path.isfile(os.path.join(out, "summary.json")),
      f"run of the installed example: {r.returncode} {r.stderr}")

# A tiny sweep (two gravities of the tests' tiny silo, two avalanches each) and its plots.
spec = os.path.join(work, "tiny_sweep.toml")
with open(spec, "w") as f:
    f.write(f'[sweep]\nbase = "{os.path.join(source, "tests", "cli", "tiny_silo.toml")}"\n'
            'replicas = 1\n[sweep.set]\n"protocol.avalanches" = 2\n'
            '[[axis]]\nkey = "scene.gravity"\nvalues = [98.1, 150]\n')
sweep = os.path.join(work, "sweep")
r = run(["sweep", spec, "--quiet", "--out", sweep])
check(r.returncode == 0, f"sweep with the installed binary: {r.returncode} {r.stderr}")
rows = list(csv.DictReader(open(os.path.join(sweep, "points.csv")))) if r.returncode == 0 else []
check(len(rows) == 2 and all(row["complete"] == "1" for row in rows), f"points.csv: {rows}")
r = run(["plot", sweep])
check(r.returncode == 0, f"plot with the installed binary: {r.returncode} {r.stderr}")
for name in ("scaling_law", "ccdf", "histogram"):
    path = os.path.join(sweep, "plots", f"{name}.png")
    check(os.path.exists(path) and os.path.getsize(path) > 5000, f"no {path}")

# With its shipped files gone, the binary says where it looked instead of failing obscurely.
shutil.rmtree(os.path.join(share, "plots"))
r = run(["plot", sweep])
check(r.returncode == 1 and "plot_sweep.py" in r.stderr and "not found" in r.stderr,
      f"plot without its script: {r.returncode} {r.stderr}")

if failures:
    print(f"{len(failures)} failure(s)")
    sys.exit(1)
print("install: all checks passed")
