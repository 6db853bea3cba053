#!/usr/bin/env bash
# On the device machine: the CUDA engine tests (the ensemble's bitwise checks among them), the
# command-line ensemble check, one quasi-2D reference silo alone, and ensembles of the same silo
# (64 and 256 replicas, seeds k), each capped in wall time: their JSON progress gives the
# aggregate particle-steps/s; a short profiled ensemble gives the time per kernel.
# usage (device): perf/gpu/run_ensemble_device.sh   [BUILD=double] [SIZES="64 256"] [CAP_S=150]
. "$(dirname "$0")/device_env.sh"
cap=${CAP_S:-150}
# The 1e-9 J reference settle never ends on the GPU (RESULTS: settling and spinning grains).
( time timeout 120 $B/silodem_engine_tests --gtest_brief=1 ) > "$out/engine_tests.txt" 2>&1
echo "engine tests: exit $? $(grep -E 'PASSED|FAILED' "$out/engine_tests.txt" | tr '\n' ' ')"
timeout 100 python3 tests/cli/check_cli.py $B/silodem "$PWD" /tmp/cli_ensemble ensemble \
  > "$out/cli_ensemble.txt" 2>&1
echo "cli ensemble: exit $? $(tail -1 "$out/cli_ensemble.txt")"
pack ensemble_device
# One silo alone: steps per second of the latency-bound case.
timeout -s TERM 60 $B/silodem run --overwrite --out /tmp/alone --progress json --set protocol.avalanches=200 $SETTLE \
  2> "$out/alone_progress.txt"
tail -1 "$out/alone_progress.txt"
for n in ${SIZES:-64 256}; do
  timeout -s TERM "$cap" $B/silodem run --overwrite --replicas "$n" --set protocol.avalanches=200 $SETTLE \
    --out /tmp/ens$n --progress json 2> "$out/ensemble_${n}_progress.txt"
  echo "ensemble $n: exit $?"
  tail -1 "$out/ensemble_${n}_progress.txt"
  cp /tmp/ens$n/ensemble.json "$out/ensemble_$n.json" 2>/dev/null
  pack ensemble_device
done
timeout -s TERM 45 $B/silodem run --overwrite --replicas 64 --set protocol.avalanches=200 $SETTLE --out /tmp/prof \
  --progress json --profile 2> "$out/ensemble_64_profile.txt"
grep -A12 "time per kernel" "$out/ensemble_64_profile.txt"
pack ensemble_device
