// `silodem run --replicas N`: N silos in one engine (an ensemble, kernels/engine.hpp), each with
// its own scene values, seed, protocol and outputs. Each replica's protocol runs on a thread of
// its own that holds the engine only while the coordinator waits: the protocol code is the one
// of a single run, and every replica evolves bitwise as it would alone.
#pragma once

#include <string>
#include <vector>

#include "host/scene.hpp"
#include "host/silo_run.hpp"

namespace silodem {

// The overrides of each of `n` replicas from the run's --set list. A value that is a TOML
// array is one value per replica when the key holds a scalar in the scene (`base_toml`, or
// not there at all): `scene.orifice_diameter=[0.004, 0.005]`; for a key that holds an array
// (a vector), a per-replica list is an array of arrays. A list must have n entries. Unless
// protocol.seed is listed, replica k runs with the scene's seed + k.
std::vector<std::vector<std::string>> replica_overrides(const std::string& base_toml,
                                                        const std::vector<std::string>& overrides,
                                                        int n);

struct EnsembleMember {
  Scene scene;  // unused for a member resumed from DIR/checkpoint.h5 or already finished
  std::string dir;
  std::vector<std::string> overrides;  // for the record
};

// Runs the members (silo scenes that differ only in what an ensemble allows: orifice, gravity,
// materials, seed, protocol) as one ensemble, member k into its dir (summary.json,
// avalanches.csv, particles.h5, scene.toml and, while it runs, checkpoint.h5, as a single
// run), with ensemble.json over them written to each of `records`. With `resume`, a member
// whose dir has a summary is done already and one with a checkpoint goes on from it; the
// others start afresh. Checkpoints every options.checkpoint_every wall seconds and on SIGINT
// or SIGTERM: each replica saves at the end of its next chunk of steps, so each checkpoint is
// one a single run could have written (silodem resume DIR of a member continues it alone).
// Exit codes as run_silo, the worst of the replicas.
int run_silo_ensemble(const std::vector<EnsembleMember>& members,
                      const std::vector<std::string>& records, const SiloRunOptions& options,
                      bool resume);
// Continues the ensemble of DIR/ensemble.json (silodem run --replicas into DIR).
int resume_silo_ensemble(const std::string& dir, const SiloRunOptions& options);

}  // namespace silodem
