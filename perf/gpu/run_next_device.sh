#!/usr/bin/env bash
# On the device machine, one call of about 9 minutes: what the session of 2026-12-22 left for
# the GPU (perf/RESULTS.md, "The three targets on the H100", its last list; issue 6's hour).
#   1. the stability suite of the carried build (40 s cap), and the engine's fusion test;
#   2. the periodic and silo-hook variants at 1 M grains, as run_targets_device.sh VARIANTS=1
#      (about 2 minutes);
#   3. the fused pass against the two passes apart at 1 M grains (`--unfused`), twice
#      alternated (at bae986a the fused pass took 532 us; the two took 433 at 5bd1b38);
#   4. where an ensemble's host waits on the GPU: 64 quasi-2D silos for WAITS_S seconds (default
#      40) with perf/host_waits.cpp loaded, its table beside the ensemble's host accounting
#      (issue 5: the protocols' turns took a third of the wall time on 2026-12-22);
#   5. the quasi-2D reference sweep as one ensemble from the start for SWEEP_S seconds
#      (default 200; run_sweep_device.sh, grid 100), for issue 6's one-hour estimate.
# Results: $OUT/next.tar.gz, packed after every stage.
# usage (device): [WAITS_S=40] [SWEEP_S=200] perf/gpu/run_next_device.sh
. "$(dirname "$0")/device_env.sh"
timeout 30 $B/silodem info > "$out/info.txt" 2>&1
( time timeout -k 10 40 $B/silodem_stability_tests ) > "$out/stability_tests.txt" 2>&1
echo "stability tests: exit $? $(grep -E '^\[  (PASSED|FAILED)' "$out/stability_tests.txt" | tr '\n' ' ')"
( timeout -k 10 60 $B/silodem_engine_tests --gtest_filter='TangentialSprings.*Fusion*' ) \
  > "$out/fusion_test.txt" 2>&1
echo "fusion engine test: exit $? $(grep -E '^\[  (PASSED|FAILED)' "$out/fusion_test.txt" | tr '\n' ' ')"
pack next
for v in "--side-walls --periodic 0" "--side-walls --periodic 1" "--orifice 8" \
  "--orifice 8 --silo-hooks"; do
  echo "variant $v: $(median_1m $v)"
done | tee "$out/variants_1M.txt"
pack next
for round in 1 2; do
  for f in "" --unfused; do
    echo "1M packing ${f:-fused}, round $round: $(median_1m $f)"
  done
done | tee "$out/fusion_1M.txt"
pack next
if [ -f "$B/libsilodem_host_waits.so" ]; then
  KOKKOS_TOOLS_LIBS=$PWD/$B/libsilodem_host_waits.so SILODEM_HOST_WAITS_OUT=$out/host_waits_64.txt \
    timeout -k 30 -s TERM "${WAITS_S:-40}" $B/silodem run --overwrite --replicas 64 --out /tmp/waits64 \
    --set protocol.avalanches=200 $SETTLE --progress json 2> "$out/waits64_progress.txt"
  echo "64 silos with host_waits: $(grep '^{' "$out/waits64_progress.txt" | tail -1)"
  head -25 "$out/host_waits_64.txt"
  pack next
fi
# The sweep gets what is left of a 595 s call (its stop, packing and transfer need about 50 s).
cap=$((540 - SECONDS))
[ "$cap" -le "${SWEEP_S:-200}" ] || cap=${SWEEP_S:-200}
if [ "$cap" -ge 60 ]; then
  ALIGN=100 TAG=next CAP_S=$cap OUT=$out bash "$(dirname "$0")/run_sweep_device.sh"
else
  echo "sweep: skipped, $cap s left"
fi
pack next
