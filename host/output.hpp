// Output files: HDF5 snapshot series with an XDMF index for ParaView, and JSON summaries.
#pragma once

#include <cstdint>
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
  // append: continue the series of an existing file (a resumed run) instead of starting anew,
  // dropping the snapshots after keep_through_step: those a run wrote after the checkpoint it
  // resumes from, before it was killed, and will write again.
  explicit SnapshotWriter(std::string dir, std::string stem = "particles", bool append = false,
                          std::int64_t keep_through_step = INT64_MAX);
  // Returns the index of the new snapshot group.
  int write(const GrainSnapshot& s, const std::vector<ContactRecord>* contacts = nullptr);
  int count() const { return static_cast<int>(entries_.size()); }
  // Step of the latest snapshot, -1 if there is none.
  std::int64_t last_step() const { return entries_.empty() ? -1 : entries_.back().step; }
  std::string h5_path() const;
  std::string xdmf_path() const;

 private:
  struct Entry {
    int index;
    double time;
    std::size_t n;
    std::int64_t step;
  };
  void write_xdmf() const;
  // The series of an existing file, through keep_through_step (later snapshots dropped).
  // Throws std::runtime_error when the file cannot be continued.
  void read_series(std::int64_t keep_through_step);
  std::string dir_, stem_;
  std::vector<Entry> entries_;
};

// Writes to a temporary name and renames, so a reader never sees half a file.
// The output directory of a command, checked before anything runs (and not made: the run
// makes it): a path that is a file, or that could not be made or written, is refused
// (std::invalid_argument naming `option`).
// With `refuse_earlier_run`, so is a directory that holds an earlier run (summary.json,
// checkpoint.h5, blowup.json or ensemble.json), unless `overwrite`: a `run` typed for a
// `resume` must not wipe a long run.
void prepare_out_dir(const std::string& dir, const char* option, bool refuse_earlier_run = false,
                     bool overwrite = false);

// DIR/scene.toml: the scene a run ran, --set applied (as ensembles and sweeps keep it), so a
// finished directory says what it holds; `silodem run DIR/scene.toml` runs it again. Not
// written over the scene file the run was read from.
void write_run_scene(const std::string& dir, const std::string& source,
                     const std::string& resolved_toml);

// A number of a summary.json: NaN where it is missing or null (an unknown error, a mean of
// no avalanches).
double number_or_nan(const nlohmann::json& j, const char* key);

// What the file system says about a failed write into `path`: that it is read-only, or how
// little space it has left (with the leading space and parentheses); "" when it says nothing.
std::string write_failure_hint(const std::string& path);

// fsync of a finished file, before it is renamed over an older one that it replaces: a crash
// after the rename must not leave an empty file in place of a good one. Throws
// std::runtime_error with the system's reason (the caller names the file).
void sync_file(const std::string& path);

// A failed write leaves no temporary file behind and throws std::runtime_error naming the path
// and what the file system says (write_failure_hint).
void write_text_atomically(const std::string& path, const std::string& text);
void write_json_atomically(const std::string& path, const nlohmann::json& j);

// A JSON file silodem wrote (summary.json, ensemble.json, plan.json, ...); one that cannot be
// read or parsed (damaged, or cut short) is std::invalid_argument naming the file.
nlohmann::json read_json_file(const std::string& path);

}  // namespace silodem
