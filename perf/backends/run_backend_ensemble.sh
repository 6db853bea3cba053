#!/usr/bin/env bash
# The same short silo study on whichever backend SILODEM was built for, as one ensemble:
# 16 tiny quasi-2D silos (tests/cli/tiny_silo.toml) at D = 2.5 d, which clog often (<s>), and
# 16 at D = 4 d, whose avalanches run for seconds (the discharge rate). Seeds SEED0 (default
# 101) to SEED0 + 31: a SEED0 at least 32 away gives an independent set of the same study.
# compare_backends.py then compares two such runs (issue 5: CUDA against OpenMP).
# usage: [SEED0=101] perf/backends/run_backend_ensemble.sh SILODEM OUT_DIR [AVALANCHES_SMALL AVALANCHES_WIDE]
set -euo pipefail
silodem=$1
out=$2
small=${3:-12}
wide=${4:-3}
src=$(cd "$(dirname "$0")/../.." && pwd)
orifice=() avalanches=() seeds=()
for k in $(seq 0 31); do
  if [ "$k" -lt 16 ]; then orifice+=(0.025); avalanches+=("$small"); else orifice+=(0.04); avalanches+=("$wide"); fi
  seeds+=($((10#${SEED0:-101} + k)))
done
list() { local IFS=,; echo "[$*]"; }
# exec: a timeout around this script then stops silodem itself, not just the shell.
exec "$silodem" run "$src/tests/cli/tiny_silo.toml" --replicas 32 --out "$out" --quiet \
  --set "scene.orifice_diameter=$(list "${orifice[@]}")" \
  --set "protocol.avalanches=$(list "${avalanches[@]}")" \
  --set "protocol.seed=$(list "${seeds[@]}")"
