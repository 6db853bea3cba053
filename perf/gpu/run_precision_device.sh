#!/usr/bin/env bash
# On the device machine: the double and mixed CUDA builds side by side (made by
# perf/gpu/collect_carry.sh build/cuda:double build/cuda-mixed:mixed, optionally packed into
# .carry.tar.xz): the 1M-grain packing benchmark of each with per-kernel times, one quasi-2D
# reference silo through the protocol (settle at 1e-6 J, AVALANCHES avalanches) for the
# single-silo step rate, and the test suites of both. Results go to
# $OUT/precision_device.tar.gz, packed after every section so that a run cut short still
# brings back what it finished; the most wanted sections come first.
. "$(dirname "$0")/device_env.sh"
tests() {  # BUILD TEST...
  local b=$1; shift
  for t in "$@"; do
    timeout ${TEST_LIMIT_S:-150} .carry/$b/bin/$t --gtest_brief=1 > "$out/${b}_$t.txt" 2>&1
    echo "$b $t: exit $? $(grep -E 'PASSED|FAILED' "$out/${b}_$t.txt" | tr '\n' ' ')"
    pack precision_device
  done
}
bench() {  # BUILD
  .carry/$1/bin/silodem info > "$out/${1}_info.txt" 2>&1; grep precision "$out/${1}_info.txt"
  timeout 150 .carry/$1/bin/silodem_bench_packing --grains ${GRAINS:-1000000} --steps 2000 \
    --settle-steps 15000 --repeat 3 --profile > "$out/${1}_bench.txt" 2>&1
  echo "$1 bench: exit $?"
  grep -E "^\{|pair_forces|gather|kick_drift|check_health|neighbor|bin" "$out/${1}_bench.txt" | head -12
  pack precision_device
}
silo() {  # BUILD
  ( time timeout ${SILO_LIMIT_S:-150} .carry/$1/bin/silodem run --overwrite \
      --set protocol.settle_kinetic_energy=1e-6 --set protocol.avalanches=${AVALANCHES:-10} \
      --out /tmp/q2d_$1 --progress json --profile ) > "$out/${1}_q2d_run.txt" 2>&1
  echo "$1 quasi2d: exit $?"; grep -v '^{' "$out/${1}_q2d_run.txt" | tail -25
  cp /tmp/q2d_$1/summary.json "$out/${1}_q2d_summary.json" 2>/dev/null
  cp /tmp/q2d_$1/avalanches.csv "$out/${1}_q2d_avalanches.csv" 2>/dev/null
  pack precision_device
}
tests mixed silodem_engine_tests
bench mixed
bench double
silo double
tests mixed silodem_stability_tests silodem_silo_tests
tests double silodem_engine_tests silodem_stability_tests
