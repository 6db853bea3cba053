// Scene files (TOML): parsing, --set overrides and strict validation.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/system.hpp"

namespace silodem {

// Bad input, found before anything runs. The message names the key, the value and what is
// allowed.
struct SceneError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

struct RunSettings {
  double duration = 0;         // simulated seconds
  double timestep = 0;         // seconds; 0 means "auto"
  bool force_timestep = false;  // accept a step above the stability limit
  double skin = 0.1;           // neighbour skin in (largest) grain diameters
  double initial_overlap_tolerance = 0.05;
};

struct OutputSettings {
  double snapshot_every = 0;  // simulated seconds; 0: first and last state only
};

struct Scene {
  std::string kind;    // "particles"
  std::string source;  // the file it came from
  SystemSpec system;   // timestep and skin not yet resolved
  RunSettings run;
  OutputSettings output;
  std::string resolved_toml;  // the scene after --set, as TOML, for the record
};

// Reads a scene file and applies overrides of the form "table.key=value" (value in TOML
// syntax; a bare word is taken as a string).
Scene load_scene(const std::string& path, const std::vector<std::string>& overrides = {});
// Same, from text; relative paths inside resolve against base_dir.
Scene parse_scene(const std::string& text, const std::string& source, const std::string& base_dir,
                  const std::vector<std::string>& overrides = {});

// Reads grains from CSV with the header id,diameter,x,y,z,vx,vy,vz,wx,wy,wz.
std::vector<GrainSpec> read_grains_csv(const std::string& path);

}  // namespace silodem
