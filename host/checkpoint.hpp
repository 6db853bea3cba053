// Checkpoints: the complete state of a silo run (grains, every spring, protocol, counters,
// random-number state, the scene) in one HDF5 file, written atomically.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "kernels/system.hpp"

namespace silodem {

struct Checkpoint {
  std::string scene_toml;    // the resolved scene, --set applied
  std::string scene_source;  // where it came from, for messages
  nlohmann::json meta;       // protocol, device and driver state
  EngineState engine;
};

void write_checkpoint(const std::string& path, const Checkpoint& c);
Checkpoint read_checkpoint(const std::string& path);

}  // namespace silodem
