#!/usr/bin/env bash
# On the device machine, in one call of under 10 minutes: issue 5's three throughput targets at
# the carried build, with the card's own bandwidth beside them.
#   1. the card's copy, triad and read bandwidth (silodem_bench_bandwidth);
#   2. the 1 M-grain settled packing and the 1 M-grain discharging silo (--orifice 8: a
#      circular orifice of 8 d opened after the settle), each with a fenced profile per kernel;
#   3. one quasi-2D reference silo alone (steps per second), with the default force-pass
#      layout and with LAYOUT (default 64:8, run.device_block:run.gather_lanes);
#   4. 64 quasi-2D reference silos as one ensemble (aggregate particle-steps/s), then a short
#      fenced profile of the same.
# A stage given 0 s is skipped. Then, if SWEEP_S > 0 (default 0), the quasi-2D reference
# sweep from the start for SWEEP_S seconds (run_sweep_device.sh, grid 100), for issue 6's
# one-hour estimate.
# Results: $OUT/targets.tar.gz, packed after every stage.
# usage (device): [SILO_S=30] [ENS_S=90] [PROF_S=40] [PACKING_S=120 per 1 M benchmark]
#   [LAYOUT=64:8] [VARIANTS=0] [SWEEP_S=0]
#   perf/gpu/run_targets_device.sh
. "$(dirname "$0")/device_env.sh"
timeout 30 $B/silodem info > "$out/info.txt" 2>&1
# Caps on programs that have not run on a GPU yet: a hang must not take the rest of the call.
timeout -k 10 90 $B/silodem_bench_bandwidth --mib 2048 --repeat 20 > "$out/bandwidth.txt" 2>&1
echo "bandwidth: exit $? $(tail -1 "$out/bandwidth.txt")"
pack targets
for what in "packing:" "discharge:--orifice 8"; do
  name=${what%%:*}
  ( time timeout -k 10 "${PACKING_S:-120}" $B/silodem_bench_packing --grains 1000000 --steps 2000 --settle-steps 15000 --repeat 3 \
      --profile ${what#*:} ) > "$out/bench_${name}_1M.txt" 2>&1
  echo "$name 1M: exit $?"
  grep -E "^repeat|^\{" "$out/bench_${name}_1M.txt"
  grep -A14 "time per kernel" "$out/bench_${name}_1M.txt" | head -15
  pack targets
done
common="--set protocol.avalanches=200 $SETTLE --progress json"
# The last JSON progress line: after a stop by the cap, stderr ends with the stop message.
rate() { grep '^{' "$1" | tail -1; }
layout=${LAYOUT:-64:8}
if [ "${SILO_S:-30}" != 0 ]; then
  for shape in default "$layout"; do
    extra=
    [ "$shape" = default ] ||
      extra="--set run.device_block=${shape%%:*} --set run.gather_lanes=${shape#*:}"
    timeout -k 30 -s TERM "${SILO_S:-30}" $B/silodem run --overwrite --out "/tmp/alone_${shape/:/_}" $common \
      $extra 2> "$out/alone_${shape/:/_}_progress.txt"
    echo "one silo, layout $shape: $(rate "$out/alone_${shape/:/_}_progress.txt")"
  done
  pack targets
fi
if [ "${ENS_S:-90}" != 0 ]; then
  timeout -k 30 -s TERM "${ENS_S:-90}" $B/silodem run --overwrite --replicas 64 --out /tmp/ens64 $common \
    2> "$out/ensemble_64_progress.txt"
  echo "ensemble 64: exit $? $(rate "$out/ensemble_64_progress.txt")"
  cp /tmp/ens64/ensemble.json "$out/ensemble_64.json" 2> /dev/null
  pack targets
fi
if [ "${PROF_S:-40}" != 0 ]; then
  timeout -k 30 -s TERM "${PROF_S:-40}" $B/silodem run --overwrite --replicas 64 --out /tmp/prof64 $common \
    --profile 2> "$out/ensemble_64_profile.txt"
  grep -A16 "time per kernel" "$out/ensemble_64_profile.txt" | head -17
  pack targets
fi
# The periodic and silo-hook variants on one scene each (RESULTS, "The periodic and silo-hook
# variants on one scene each"), if VARIANTS=1 (default 0): about 2 minutes at 1 M grains.
if [ "${VARIANTS:-0}" = 1 ]; then
  for v in "--side-walls --periodic 0" "--side-walls --periodic 1" "--orifice 8" \
    "--orifice 8 --silo-hooks"; do
    echo "variant $v: $(median_1m $v)"
  done | tee "$out/variants_1M.txt"
  pack targets
fi
if [ "${SWEEP_S:-0}" != 0 ]; then
  ALIGN=100 TAG=targets CAP_S=$SWEEP_S OUT=$out bash "$(dirname "$0")/run_sweep_device.sh"
  pack targets
fi
