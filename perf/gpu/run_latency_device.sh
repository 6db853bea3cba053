#!/usr/bin/env bash
# On the device machine: the CUDA test suites, then the latency-bound cases with and without
# the deferred neighbour-list looks (run.list_check_max_interval = 1 is a look at every step):
# one quasi-2D reference silo alone, an ensemble of 64, and a short profile of each.
# With .carry/asan (an AddressSanitizer CUDA build of the engine tests), also runs those.
# usage (device): perf/gpu/run_latency_device.sh   [BUILD=double] [CAP_S=45] [TESTS="engine ..."]
. "$(dirname "$0")/device_env.sh"
cap=${CAP_S:-45}
for t in ${TESTS:-engine host silo stability}; do
  [ -x $B/silodem_${t}_tests ] || continue
  ( time timeout ${TEST_S:-150} $B/silodem_${t}_tests ) > "$out/${t}_tests.txt" 2>&1
  echo "$t tests: exit $? $(grep -E '^\[  (PASSED|FAILED) ' "$out/${t}_tests.txt" | tr '\n' ' ')"
done
if [ -x .carry/asan/bin/silodem_engine_tests ]; then
  ASAN_OPTIONS=protect_shadow_gap=0:detect_leaks=0:replace_intrin=0 timeout ${ASAN_S:-120} \
    .carry/asan/bin/silodem_engine_tests --gtest_filter='Ensemble.*' > "$out/asan_ensemble.txt" 2>&1
  echo "asan ensemble tests: exit $?"; grep -m3 -E "ERROR: AddressSanitizer|PASSED|FAILED" "$out/asan_ensemble.txt"
fi
pack latency_device
for k in 1 50; do
  timeout -s TERM "$cap" $B/silodem run --overwrite --out /tmp/alone$k --progress json --set protocol.avalanches=200 \
    $SETTLE --set run.list_check_max_interval=$k 2> "$out/alone_k${k}_progress.txt"
  echo "alone, list_check_max_interval $k: $(tail -1 "$out/alone_k${k}_progress.txt")"
done
for k in 1 50; do
  timeout -s TERM $((cap + 30)) $B/silodem run --overwrite --replicas 64 --set protocol.avalanches=200 $SETTLE \
    --set run.list_check_max_interval=$k --out /tmp/ens$k --progress json \
    2> "$out/ensemble64_k${k}_progress.txt"
  echo "ensemble 64, list_check_max_interval $k: $(tail -1 "$out/ensemble64_k${k}_progress.txt")"
  cp /tmp/ens$k/ensemble.json "$out/ensemble64_k$k.json" 2>/dev/null
  pack latency_device
done
timeout -s TERM 30 $B/silodem run --overwrite --out /tmp/prof1 --progress json --profile $SETTLE \
  --set protocol.avalanches=200 2> "$out/alone_profile.txt"
grep -A14 "time per kernel" "$out/alone_profile.txt"
timeout -s TERM 40 $B/silodem run --overwrite --replicas 64 --set protocol.avalanches=200 $SETTLE --out /tmp/prof64 \
  --progress json --profile 2> "$out/ensemble64_profile.txt"
grep -A14 "time per kernel" "$out/ensemble64_profile.txt"
pack latency_device
