// `silodem run` for a scene of explicit grains and walls.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "host/scene.hpp"
#include "host/timestep.hpp"

namespace silodem {

enum class ProgressFormat { text, json };

struct RunOptions {
  std::string out_dir = "silodem-out";
  bool quiet = false;
  ProgressFormat progress = ProgressFormat::text;
  double progress_interval = 2.0;  // wall seconds between progress lines
  bool profile = false;            // time per kernel, printed at the end
};

// Everything that can be known before the first step: throws SceneError (or
// std::invalid_argument) on bad input, touches no file.
struct PreparedRun {
  Scene scene;
  TimestepReport timestep;
};
PreparedRun prepare_run(const Scene& scene);

class Simulation;
// The summary.json keys every run has: what ran, where, how long, at what rate and step.
// particle_steps: sum over advance calls of grains x steps. Of one replica of an ensemble.
nlohmann::json engine_summary(const Scene& scene, const Simulation& sim, const TimestepReport& ts,
                              double wall_seconds, double compute_seconds, double particle_steps,
                              int replica = 0);

// "42 s", "3.5 min", "2.1 h" (an ETA or a wall time); "?" for a negative or unknown one.
std::string format_duration(double seconds);

// Exit status of a run stopped by the blow-up watch.
constexpr int kExitBlowUp = 4;
// What a driver does when the engine reports a blow-up: the state of that step (grains and
// contacts) to DIR/blowup.h5 + .xdmf, the cause to DIR/blowup.json, the message to stderr.
// Returns kExitBlowUp. A silo run gives `avalanches_counted` (>= 0): blowup.json records it, so
// that a sweep pooling the avalanches.csv written beside it can tell that list is whole.
int report_blow_up(const std::string& dir, const Simulation& sim, const BlowUpError& e,
                   long avalanches_counted = -1);
// The same for one replica of an ensemble, frozen where it blew up while the others went on:
// its state from the failure, into its own DIR; one line to stderr unless quiet.
void report_replica_blow_up(const std::string& dir, const ReplicaFailure& f, bool quiet,
                            long avalanches_counted = -1);
// The report of a blow-up the engine threw: replica e.replica's state and contacts now.
ReplicaFailure failure_of(const Simulation& sim, const BlowUpError& e);

// Runs it and writes DIR/summary.json (last), DIR/particles.h5 and DIR/particles.xdmf.
// Returns the process exit code.
int run_particles(const PreparedRun& run, const RunOptions& options);

}  // namespace silodem
