#!/usr/bin/env bash
# On the device machine: the GPU's own time per kernel (Nsight Compute, gpu__time_duration;
# clocks left as found) for one quasi-2D reference silo of the carried build, per force-pass
# layout (run.device_block:run.gather_lanes), NCU_COUNT launches after NCU_SKIP (by then the
# silo is in flow), beside the registers, stack and local memory of its kernels.
# Results: $OUT/kernel_time.tar.gz.
# usage (device): [SHAPES="0:1 32:8"] [NCU_SKIP=400000] [NCU_COUNT=24] [NCU_S=45]
#   perf/gpu/run_kernel_time_device.sh
. "$(dirname "$0")/device_env.sh"
if command -v cuobjdump > /dev/null; then
  cuobjdump -res-usage "$B/silodem" 2> /dev/null | grep --no-group-separator -A1 "^\s*Function" | paste - - |
    grep -E "GatherKickDrift|GatherAndKick|PairForces|KickDrift" |
    sed -E 's/^\s*Function ([^:]*):.*REG:([0-9]+) STACK:([0-9]+) SHARED:([0-9]+) LOCAL:([0-9]+).*/\2 \3 \4 \5 \1/' |
    awk '{printf "REG %s STACK %s SHARED %s LOCAL %s %s\n", $1, $2, $3, $4, substr($5, 1, 200)}' |
    sort -u > "$out/res_usage.txt"
  echo "res-usage: $(wc -l < "$out/res_usage.txt") kernels"
  c++filt < "$out/res_usage.txt" | sed -E 's/Kokkos::Impl:://g' | cut -c1-220 | head -30
fi
command -v ncu > /dev/null || { echo "ncu: not on this machine"; pack kernel_time; exit 0; }
for s in ${SHAPES:-0:1 32:8}; do
  tag=${s/:/_}
  timeout -k 10 "${NCU_S:-45}" ncu --clock-control none --metrics gpu__time_duration.sum --csv --print-units base \
    --launch-skip "${NCU_SKIP:-400000}" --launch-count "${NCU_COUNT:-24}" \
    $B/silodem run --overwrite --out "/tmp/ncu_$tag" --set protocol.avalanches=200 $SETTLE \
    --set run.device_block="${s%:*}" --set run.gather_lanes="${s#*:}" \
    > "$out/ncu_$tag.csv" 2> "$out/ncu_${tag}_stderr.txt"
  echo "layout $s (ncu exit $?):"
  python3 - "$out/ncu_$tag.csv" <<'PY'
import collections, csv, re, statistics, sys
rows = [r for r in csv.reader(open(sys.argv[1])) if len(r) > 10]
if len(rows) < 2:
    sys.exit("  no kernels profiled")
head = rows[0]
k, v = head.index("Kernel Name"), head.index("Metric Value")
bs, gs = head.index("Block Size"), head.index("Grid Size")
t, shape = collections.defaultdict(list), {}
for r in rows[1:]:
    m = re.search(r"(?:ParallelFor|ParallelReduce)<(?:Kokkos::Impl::)?(?:CombinedFunctorReducer<)?(?:silodem::)?(\w+)", r[k])
    name = m.group(1) if m else r[k][:50]
    t[name].append(float(r[v].replace(",", "")))
    shape[name] = f"block {r[bs]} grid {r[gs]}"
for name, x in t.items():
    print(f"  {name:32s} {statistics.median(x) / 1000:8.2f} us median of {len(x):3d}  {shape[name]}")
PY
  pack kernel_time
done
