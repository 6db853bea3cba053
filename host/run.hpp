// `silodem run` for a scene of explicit grains and walls.
#pragma once

#include <string>

#include "host/scene.hpp"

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
  double timestep = 0, rayleigh_time = 0, hertz_time = 0, impact_speed = 0, limit = 0;
  bool automatic_timestep = false, forced_timestep = false;
};
PreparedRun prepare_run(const Scene& scene);

// Runs it and writes DIR/summary.json (last), DIR/particles.h5 and DIR/particles.xdmf.
// Returns the process exit code.
int run_particles(const PreparedRun& run, const RunOptions& options);

}  // namespace silodem
