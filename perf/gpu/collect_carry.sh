#!/usr/bin/env bash
# Copies CUDA builds' programs (stripped: the device code stays, the symbols go) and the shared
# libraries they need (except the C/C++ runtime and the driver, which the device machine has)
# into .carry/, for a device run: .carry/<name>/bin per build, one .carry/lib for all.
# usage: perf/gpu/collect_carry.sh [BUILD[:NAME] ...]   (default: build/cuda:double)
#   e.g. perf/gpu/collect_carry.sh build/cuda:double build/cuda-mixed:mixed
set -euo pipefail
dest=.carry
rm -rf "$dest" && mkdir -p "$dest/lib"
[ $# -gt 0 ] || set -- build/cuda:double
all=()
for spec in "$@"; do
  build=${spec%%:*}
  name=${spec#*:}
  [ "$name" != "$spec" ] || name=$(basename "$build")
  progs=("$build/silodem" "$build/tests/silodem_engine_tests" "$build/tests/silodem_host_tests"
         "$build/tests/silodem_silo_tests" "$build/tests/silodem_stability_tests"
         "$build/perf/silodem_bench_packing" "$build/perf/silodem_bench_bandwidth"
         "$build/perf/silodem_bench_baton"
         "$build/perf/libsilodem_host_waits.so")
  mkdir -p "$dest/$name/bin"
  # Its shipped scripts and scenes, where bin/silodem looks for them (bin/../share/silodem).
  [ ! -d "$build/share" ] || cp -r "$build/share" "$dest/$name/"
  for p in "${progs[@]}"; do
    # A build older than a program (silodem_bench_bandwidth came with 4c4f6ff), or one made for
    # a few targets, goes without it.
    if [ ! -e "$p" ]; then
      [ "$(basename "$p")" != silodem ] || { echo "collect_carry: $build has no silodem" >&2; exit 1; }
      echo "collect_carry: $build has no $(basename "$p"), left out" >&2
      continue
    fi
    strip --strip-unneeded -o "$dest/$name/bin/$(basename "$p")" "$p"
    all+=("$p")
  done
done
skip='^(libc|libm|libdl|libpthread|librt|ld-linux|libgcc_s|libstdc\+\+|libcuda)\.'
for p in "${all[@]}"; do
  ldd "$p" | awk '$3 ~ /^\// {print $3}'
done | sort -u | while read -r lib; do
  base=$(basename "$lib")
  [[ $base =~ $skip ]] || cp -L "$lib" "$dest/lib/"
done
# The source tree the builds were configured from: the tests read its scene files
# (device_env.sh links that path to the device's copy of the tree).
build=${1%%:*}
sed -n 's/^CMAKE_HOME_DIRECTORY:INTERNAL=//p' "$build/CMakeCache.txt" > "$dest/source_dir"
du -sh "$dest"/*
