# Sourced by the device scripts (perf/gpu/run_*_device.sh): their common setup.
#   final   where results go: $OUT on the device machine, else ./gpu-out
#   out     a scratch folder; `pack NAME` packs it into $final/NAME.tar.gz (the device
#           brings back at most 8 files, so many small ones travel as one)
#   B       the carried build's programs, .carry/$BUILD/bin (BUILD=double; see collect_carry.sh)
#   SETTLE  the settle threshold override, SETTLE_J=1e-6 J unless set
# Unpacks .carry.tar.xz afresh (a warm device machine keeps an earlier call's .carry/, which
# may hold older programs), and stops if a program lacks a library.
set -u
final=${OUT:-gpu-out}
out=$(mktemp -d)
mkdir -p "$final"
[ ! -f .carry.tar.xz ] || { rm -rf .carry && tar -xJf .carry.tar.xz; }
# The tests read scene files from the source tree they were built in (SILODEM_SOURCE_DIR,
# compiled in); here that tree is this copy, wherever it lies.
if [ -f .carry/source_dir ]; then
  src=$(cat .carry/source_dir)
  if [ -n "$src" ] && [ ! -e "$src" ] && [ "$src" != "$PWD" ]; then
    mkdir -p "$(dirname "$src")" && ln -sfn "$PWD" "$src"
  fi
fi
export LD_LIBRARY_PATH=$PWD/.carry/lib:${LD_LIBRARY_PATH:-}
B=.carry/${BUILD:-double}/bin
SETTLE="--set protocol.settle_kinetic_energy=${SETTLE_J:-1e-6}"
# The median particle-steps/s of the 1 M-grain packing benchmark with extra options ($@), as
# a JSON fragment; capped, so that a hang does not take the rest of the call.
median_1m() {
  timeout -k 10 "${MEDIAN_1M_S:-60}" "$B/silodem_bench_packing" --grains 1000000 --steps 2000 \
    --settle-steps 15000 --repeat 3 "$@" 2>&1 | grep '^{' | grep -o '"median[^,]*'
}
# 64 quasi-2D reference silos as one ensemble (seeds 1-64) from the start, with the carried
# build BUILD for CAP seconds and the options after: its --progress json log goes to
# $out/run_TAG.txt, and its last progress line is printed after "TAG: ".
run_64_silos() {  # build tag cap [options]
  rm -rf /tmp/run_64_silos
  timeout -k 20 -s TERM "$3" ".carry/$1/bin/silodem" run --overwrite --replicas 64 \
    --out /tmp/run_64_silos --set protocol.avalanches=200 $SETTLE --progress json "${@:4}" \
    2> "$out/run_$2.txt"
  echo "$2: $(grep '^{' "$out/run_$2.txt" | tail -1)"
}
# Into place by rename: a call cut off while packing keeps the last whole archive.
pack() { tar -C "$out" -czf "$final/$1.tar.gz.part" . && mv -f "$final/$1.tar.gz.part" "$final/$1.tar.gz"; }
if [ ! -x "$B/silodem" ]; then
  echo "device_env: no $B/silodem (carry .carry.tar.xz made by perf/gpu/collect_carry.sh)" >&2
  exit 1
fi
if ldd "$B/silodem" | grep "not found" >&2; then
  echo "device_env: $B/silodem lacks the libraries above" >&2
  exit 1
fi
if command -v nvidia-smi > /dev/null; then
  nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader |
    tee "$out/gpu.txt"
fi
