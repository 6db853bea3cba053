#!/usr/bin/env bash
# On the device machine, one call of about 8 minutes: the fused gather-kick-drift pass under
# launch bounds (kernels/types.hpp, SILODEM_FUSED_MAX_THREADS / SILODEM_FUSED_MIN_BLOCKS).
# In double it takes about 180 registers on the default layout, so one block of 256 threads
# fits an SM: 8 warps to hide a memory-bound pass's latency. Builds carried: double (no
# bound) and BOUNDED (default "lb256x2 lb128x5", each made with those two macros; see
# perf/RESULTS.md for the cmake lines). Measures, per build:
#   1. the fused pass's registers, stack and spills (cuobjdump);
#   2. 1 M- and 128 000-grain packings, fused, beside the double build's --unfused;
#   3. one quasi-2D silo and 64 silos for RUN_S seconds each (default 25);
#   4. 64 silos of the double build for 30 s with perf/host_waits.cpp loaded (its fences and
#      its allocations by label), for the host turns.
# Results: $OUT/bounds.tar.gz, packed after every stage.
# usage (device): [BOUNDED="lb256x2 lb128x5"] [RUN_S=25] perf/gpu/run_bounds_device.sh
. "$(dirname "$0")/device_env.sh"
builds=""
for b in double ${BOUNDED:-lb256x2 lb128x5}; do
  if [ -x ".carry/$b/bin/silodem" ] && [ -x ".carry/$b/bin/silodem_bench_packing" ]; then
    builds="$builds $b"
  else
    echo "run_bounds: no build $b carried (.carry/$b/bin), left out"
  fi
done
if command -v cuobjdump > /dev/null; then
  for b in $builds; do
    cuobjdump -res-usage ".carry/$b/bin/silodem_bench_packing" 2> /dev/null |
      grep --no-group-separator -A1 "^\s*Function" | paste - - | grep -E "GatherKickDrift|GatherAndKick" |
      sed -E 's/^\s*Function ([^:]*):.*REG:([0-9]+) STACK:([0-9]+) SHARED:([0-9]+) LOCAL:([0-9]+).*/REG \2 STACK \3 SHARED \4 LOCAL \5 \1/' |
      c++filt | sed -E 's/Kokkos::Impl:://g; s/Kokkos:://g; s/silodem:://g' | cut -c1-200 | sort -u \
      > "$out/res_usage_$b.txt"
    echo "== $b: fused range kernels"
    grep "GatherKickDrift<" "$out/res_usage_$b.txt" | grep RangePolicy | cut -c1-110
  done
fi
pack bounds
bench() {  # build grains steps [options]: the median particle-steps/s
  local b=$1 n=$2 st=$3
  shift 3
  timeout -k 10 60 ".carry/$b/bin/silodem_bench_packing" --grains "$n" --steps "$st" \
    --settle-steps 15000 --repeat 3 "$@" 2>&1 | grep '^{' | grep -o '"median[^,]*' | grep -o '[0-9.e+]*$'
}
for n in 1000000 128000; do
  st=$((n > 500000 ? 2000 : 4000))
  for b in $builds; do echo "$n grains, $b fused: $(bench $b $n $st)"; done
  echo "$n grains, double unfused: $(bench double $n $st --unfused)"
done | tee "$out/packing.txt"
pack bounds
run_s=${RUN_S:-25}
for b in $builds; do
  for reps in 1 64; do
    rep=()
    [ "$reps" -gt 1 ] && rep=(--replicas "$reps")
    rm -rf /tmp/bounds_run
    timeout -k 20 -s TERM "$run_s" ".carry/$b/bin/silodem" run --overwrite ${rep[@]+"${rep[@]}"} \
      --out /tmp/bounds_run --set protocol.avalanches=200 $SETTLE --progress json \
      2> "$out/run_${b}_$reps.txt"
    echo "$b, $reps silo(s): $(grep '^{' "$out/run_${b}_$reps.txt" | tail -1)"
  done
done | tee "$out/runs.txt"
pack bounds
rm -rf /tmp/waits64
KOKKOS_TOOLS_LIBS=$PWD/$B/libsilodem_host_waits.so SILODEM_HOST_WAITS_OUT=$out/host_waits_64.txt \
  timeout -k 30 -s TERM 30 $B/silodem run --overwrite --replicas 64 --out /tmp/waits64 \
  --set protocol.avalanches=200 $SETTLE --progress json 2> "$out/waits64_progress.txt"
sed -n '/^allocations/,$p' "$out/host_waits_64.txt" | head -30
pack bounds
