// Scene files (TOML): parsing, --set overrides and strict validation.
#pragma once

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "host/protocol.hpp"
#include "kernels/system.hpp"
#include "silo/geometry.hpp"

namespace silodem {

// Bad input, found before anything runs. The message names the key, the value and what is
// allowed.
struct SceneError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

struct RunSettings {
  double duration = 0;          // simulated seconds
  double timestep = 0;          // seconds; 0 means "auto"
  bool force_timestep = false;  // accept a step above the stability limit
  // "auto" from `silodem accuracy`'s recommended.json for these grains (run.recommendation):
  // the file and its dt_over_rayleigh; empty and 0: the built-in recommendation.
  std::string recommendation;
  double recommended_fraction_rayleigh = 0;
  double skin = 0.1;                  // neighbour skin in (largest) grain diameters
  long rebuild_every = 0;             // 0: on displacement; N: every N steps (SystemSpec)
  long list_check_max_interval = 50;  // SystemSpec
  int device_block = 0;               // SystemSpec
  int gather_lanes = 0;               // SystemSpec
  DriftFusion drift_fusion = DriftFusion::automatic;  // run.kick_drift, SystemSpec
  double initial_overlap_tolerance = 0.05;
};

struct OutputSettings {
  double snapshot_every = 0;  // simulated seconds; 0: first and last state only
};

// A silo scene: geometry, the protocol and its perturbation region.
struct SiloSpec {
  SiloGeometry geometry;
  ProtocolParams protocol;
  std::uint64_t seed = 1;
  double fill_velocity = 1.0;  // m/s, downwards
  double perturb_width = 0;    // quasi-2D: width of the rectangle; 3D: cylinder diameter
  double perturb_height = 0;
  double perturb_velocity = 0;                           // vz = 6 d / t_pert by default
  PerturbDrive perturb_drive = PerturbDrive::kinematic;  // protocol.perturb_drive
  double perturb_max_force = 100;  // protocol.perturb_max_force: kappa, grain weights
  double perturb_max_overlap = 0.06;  // protocol.perturb_max_overlap: of one contact, radii
  // The Hertz force of that overlap in grain weights (silo/drive_cap.hpp), set by the parser:
  // the force-limited drive pulls with the lesser of it and kappa.
  double perturb_pull_cap = std::numeric_limits<double>::infinity();
  double perturb_pull() const { return std::min(perturb_max_force, perturb_pull_cap); }
  bool snapshot_at_clog = false;
};

struct Scene {
  std::string kind;    // "particles", "silo_quasi2d" or "silo3d"
  std::string source;  // the file it came from
  SystemSpec system;   // timestep and skin not yet resolved
  RunSettings run;
  OutputSettings output;
  std::string resolved_toml;  // the scene after --set, as TOML, for the record
  bool is_silo = false;
  SiloSpec silo;
};

// Reads a scene file and applies overrides of the form "table.key=value" (value in TOML
// syntax; a bare word is taken as a string).
Scene load_scene(const std::string& path, const std::vector<std::string>& overrides = {});
// Same, from text; relative paths inside resolve against base_dir.
Scene parse_scene(const std::string& text, const std::string& source, const std::string& base_dir,
                  const std::vector<std::string>& overrides = {});

// The keys (table.key, dotted) whose values differ between two scenes' TOML texts, or that
// one has and the other lacks; empty when they say the same. A text that does not parse gives
// {"(the whole file: it is not valid TOML)"}.
std::vector<std::string> differing_scene_keys(const std::string& toml_a, const std::string& toml_b);

// Reads grains from CSV with the header id,diameter,x,y,z,vx,vy,vz,wx,wy,wz, or
// id,diameter,x,y,z (at rest).
std::vector<GrainSpec> read_grains_csv(const std::string& path);

}  // namespace silodem
