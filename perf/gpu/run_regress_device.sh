#!/usr/bin/env bash
# On the device machine: perf/regress on two carried CUDA builds, base against tree (made by
# perf/gpu/collect_carry.sh build/cuda:double /path/to/base/build/cuda:base), alternated over
# ROUNDS rounds (default 3). Results: $OUT/regress.txt.
# usage (device): [BASE=base] [BUILD=double] [ROUNDS=3] perf/gpu/run_regress_device.sh
. "$(dirname "$0")/device_env.sh"
python3 perf/regress --builds ".carry/${BASE:-base}/bin" "$B" --rounds "${ROUNDS:-3}" 2>&1 |
  tee "$final/regress.txt"
