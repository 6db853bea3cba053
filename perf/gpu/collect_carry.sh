#!/usr/bin/env bash
# Copies the CUDA build's programs and the shared libraries they need (except the C/C++
# runtime and the driver, which the device machine has) into .carry/, for a device run.
# usage: perf/gpu/collect_carry.sh [build/cuda]
set -euo pipefail
build=${1:-build/cuda}
dest=.carry
rm -rf "$dest" && mkdir -p "$dest/bin" "$dest/lib"
progs=("$build/silodem" "$build/tests/silodem_engine_tests" "$build/tests/silodem_host_tests"
       "$build/tests/silodem_silo_tests" "$build/tests/silodem_stability_tests"
       "$build/perf/silodem_bench_packing")
cp "${progs[@]}" "$dest/bin/"
skip='^(libc|libm|libdl|libpthread|librt|ld-linux|libgcc_s|libstdc\+\+|libcuda)\.'
for p in "${progs[@]}"; do
  ldd "$p" | awk '$3 ~ /^\// {print $3}'
done | sort -u | while read -r lib; do
  base=$(basename "$lib")
  [[ $base =~ $skip ]] || cp -L "$lib" "$dest/lib/"
done
du -sh "$dest"
