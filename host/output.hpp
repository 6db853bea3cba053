// Output files: HDF5 snapshot series with an XDMF index for ParaView, and JSON summaries.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "kernels/system.hpp"

namespace silodem {

// particles.h5: /snapshots/<k> groups with datasets id, position, velocity,
// angular_velocity, radius (grains ordered by id) and attributes time, step; particles.xdmf
// beside it lists the series as a temporal collection of point clouds.
class SnapshotWriter {
 public:
  // append: continue the series of an existing file (a resumed run) instead of starting anew.
  explicit SnapshotWriter(std::string dir, std::string stem = "particles", bool append = false);
  // Returns the index of the new snapshot group.
  int write(const GrainSnapshot& s, const std::vector<ContactRecord>* contacts = nullptr);
  int count() const { return static_cast<int>(entries_.size()); }
  std::string h5_path() const;
  std::string xdmf_path() const;

 private:
  struct Entry {
    int index;
    double time;
    std::size_t n;
  };
  void write_xdmf() const;
  std::string dir_, stem_;
  std::vector<Entry> entries_;
};

// Writes to a temporary name and renames, so a reader never sees half a file.
void write_text_atomically(const std::string& path, const std::string& text);
void write_json_atomically(const std::string& path, const nlohmann::json& j);

}  // namespace silodem
