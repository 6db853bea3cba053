// `silodem run` and `silodem resume` for the silo scenes: the protocol on the engine, with
// outputs, progress, checkpoints and signals.
#pragma once

#include <string>

#include "host/run.hpp"
#include "host/scene.hpp"

namespace silodem {

struct SiloRunOptions {
  RunOptions base;
  double checkpoint_every = 600;  // wall seconds between checkpoints; 0: only on a signal
  long stop_after_steps = 0;      // > 0: checkpoint and stop at the first chunk past it (tests)
};

// The silo's dimensionless groups and its weight scale, from its scene: Pi2 = D/d,
// Pi3 = rho g d / E, and N m g d (m = rho pi d^3 / 6, the grains being spheres in both
// geometries), the energy that lifts every grain by one diameter under the scene's gravity.
// The settle threshold over it says what a threshold in J means at each g.
struct SiloGroups {
  double pi2 = 0, pi3 = 0;
  double weight_energy = 0;  // J
};
SiloGroups silo_groups(const Scene& scene);

// Exit codes: 0 done; 2 bad input; 3 the protocol stopped early (e.g. a flow that never
// clogs; outputs written, summary marked incomplete); 130/143 interrupted by SIGINT/SIGTERM
// (checkpoint written).
int run_silo(const Scene& scene, const SiloRunOptions& options);

class Simulation;
class SiloDevice;
class Protocol;
class SnapshotWriter;
struct PreparedSilo;
// DIR/checkpoint.h5: everything to continue the device's replica alone (silodem resume DIR) or
// in an ensemble (silodem ensemble DIR ...), bitwise; and DIR/avalanches.csv with the
// avalanches so far.
void save_silo_checkpoint(const std::string& dir, const Scene& scene, const Simulation& sim,
                          const SiloDevice& dev, const Protocol& proto, double wall_seconds);
// The outputs of a silo run that has ended (or stopped early, `error`): the final snapshot,
// DIR/avalanches.csv and DIR/summary.json (returned). Of the device's replica.
// `resumed_from_step`: the step of the checkpoint this session started from (0: from the start).
nlohmann::json write_silo_outputs(const std::string& dir, const Scene& scene,
                                  const PreparedSilo& prep, const Simulation& sim,
                                  const SiloDevice& dev, const Protocol& proto,
                                  SnapshotWriter& writer, const std::string& error, double wall,
                                  double compute_seconds, double particle_steps,
                                  long resumed_from_step = 0);
int resume_silo(const std::string& dir, const SiloRunOptions& options);
// Before a resume: the checkpoint's scene is the one that goes on. A DIR/scene.toml that says
// otherwise (edited by hand, or the checkpoint came from another run) is kept as
// DIR/scene.toml.replaced, with a warning naming the keys that differ, and the checkpoint's
// scene written in its place, so that the directory goes on saying what it holds.
void reconcile_run_scene(const std::string& dir, const Scene& checkpoint_scene);
// DIR/avalanches.csv with the protocol's avalanches so far (also of a run that blew up).
void write_avalanches_so_far(const std::string& dir, const Protocol& proto);

}  // namespace silodem
