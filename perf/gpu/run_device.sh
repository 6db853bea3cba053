#!/usr/bin/env bash
# On the device machine: the CUDA engine tests and the packing benchmark, from a .carry/ made
# by perf/gpu/collect_carry.sh. Results go to $OUT (or ./gpu-out).
set -u
out=${OUT:-gpu-out}
mkdir -p "$out"
export LD_LIBRARY_PATH=$PWD/.carry/lib:${LD_LIBRARY_PATH:-}
B=.carry/bin
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv | tee "$out/gpu.txt"
ldd $B/silodem_engine_tests | grep "not found" && exit 1
$B/silodem info > "$out/info.txt" 2>&1; head -4 "$out/info.txt"
echo "== engine tests (CUDA)"
$B/silodem_engine_tests --gtest_brief=1 > "$out/engine_tests_cuda.txt" 2>&1
echo "engine tests exit status $?"; tail -4 "$out/engine_tests_cuda.txt"
echo "== packing benchmark (CUDA)"
for n in ${GRAINS:-16000 128000 1000000}; do
  $B/silodem_bench_packing --grains "$n" --steps 2000 --settle-steps 15000 --repeat 3 --profile \
    > "$out/bench_$n.txt" 2>&1
  grep -E "^\{|pair_forces|gather_walls|kick_drift" "$out/bench_$n.txt"
done
