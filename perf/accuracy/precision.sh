#!/usr/bin/env bash
# `silodem accuracy` for each precision of the device scalars: builds the presets openmp
# (double), openmp-mixed and openmp-float, runs the harness from each on the same scene, and merges their
# accuracy.csv into OUT/accuracy.csv (the precision column tells them apart; each is measured
# against its own finest step) with one plot, OUT/accuracy.png (float: hollow markers).
# usage: perf/accuracy/precision.sh OUT [--quick] [SCENE.toml] [--set key=value]...
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: $0 OUT [--quick] [SCENE.toml] [--set key=value]..." >&2; exit 2; }
# OUT and a SCENE path are the caller's: the builds run in the source tree, the harness here.
out=$(realpath -m "$1")
shift
root=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$out"
for preset in openmp openmp-mixed openmp-float; do
  (cd "$root" && cmake --preset "$preset" > /dev/null && cmake --build --preset "$preset")
  "$root/build/$preset/silodem" accuracy "$@" --out "$out/$preset"
done
python3 - "$out" <<'PY'
import os, sys
out = sys.argv[1]
lines = []
for preset in ("openmp", "openmp-mixed", "openmp-float"):
    with open(os.path.join(out, preset, "accuracy.csv")) as f:
        rows = f.read().splitlines()
    if not lines:
        lines.append(rows[0])
    lines += rows[1:]
with open(os.path.join(out, "accuracy.csv"), "w") as f:
    f.write("\n".join(lines) + "\n")
PY
/usr/bin/python3 "$root/silo/plots/plot_accuracy.py" "$out"
echo "precision.sh: $out/accuracy.csv, $out/accuracy.png; recommendations in $out/openmp*/recommended.json"
