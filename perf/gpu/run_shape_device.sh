#!/usr/bin/env bash
# On the device machine: the layout of the force passes (run.device_block = threads per block,
# run.gather_lanes = vector lanes per grain in the gather) on one quasi-2D reference silo and
# on an ensemble of 64. Every run is capped in wall time and reports particle-steps/s over its
# compute time; the default layout (0:1) runs first and last, so a drift of the card shows.
# Then a fenced per-kernel profile of the default and of PROFILE_SHAPE (none: no profile).
# usage (device): [SHAPES="0:1 64:4 ..."] [SHAPES64="0:1 128:4"] [CAP_S=20] [CAP64_S=40]
#                 [PROFILE_SHAPE=64:4] perf/gpu/run_shape_device.sh
. "$(dirname "$0")/device_env.sh"
# replicas block lanes cap [extra args]
one() {
  local n=$1 b=$2 l=$3 cap=$4 tag="n$1_b$2_l$3${5:+_prof}"
  local rep=()
  [ "$n" -gt 1 ] && rep=(--replicas "$n")
  timeout -s TERM "$cap" $B/silodem run --overwrite "${rep[@]}" --out "/tmp/$tag" --progress json \
    --set protocol.avalanches=200 $SETTLE --set run.device_block="$b" --set run.gather_lanes="$l" \
    ${5:-} 2> "$out/$tag.txt"
  echo "$n silo(s), block $b, lanes $l${5:+ (profiled)}: $(grep '^{' "$out/$tag.txt" | tail -1)"
}
for s in ${SHAPES:-0:1 32:1 64:1 64:2 64:4 64:8 128:4 128:8 32:8 0:1}; do
  one 1 "${s%:*}" "${s#*:}" "${CAP_S:-20}"
done
pack shape_device
for s in ${SHAPES64:-0:1 128:4 0:1}; do
  one 64 "${s%:*}" "${s#*:}" "${CAP64_S:-40}"
done
pack shape_device
[ "${PROFILE_SHAPE:-}" = none ] && exit 0
for s in 0:1 ${PROFILE_SHAPE:-64:4}; do
  one 1 "${s%:*}" "${s#*:}" "${CAP_S:-20}" --profile
  grep -A8 "time per kernel" "$out/n1_b${s%:*}_l${s#*:}_prof.txt"
done
pack shape_device
