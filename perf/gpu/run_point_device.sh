#!/usr/bin/env bash
# On the device machine: one point of the quasi-2D reference sweep alone (point 14, replica 0:
# D = 0.035 m, g = 98 m/s^2, seed 14001), with the default neighbour-list looks and with a
# look at every step, to the blow-up the sweep ensemble met at step 163 257 (perf/RESULTS.md).
. "$(dirname "$0")/device_env.sh"
for k in 50 1; do
  timeout 100 $B/silodem run --overwrite silo/scenes/quasi2d.toml --out /tmp/p14_$k --set scene.orifice_diameter=0.035 \
    --set scene.gravity=98 --set run.timestep=auto --set protocol.seed=14001 --set protocol.avalanches=25 \
    --set protocol.settle_kinetic_energy=1e-6 --set run.list_check_max_interval=$k --stop-after-steps 170000 \
    --progress json > $OUT/p14_$k.log 2>&1
  echo "k=$k exit $?: $(grep -E 'blow-up|stopped' $OUT/p14_$k.log | head -2)"
done
