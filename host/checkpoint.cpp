#include "host/checkpoint.hpp"

#include <fmt/format.h>
#include <hdf5.h>

#include <filesystem>
#include <stdexcept>

#include "host/h5_id.hpp"
#include "host/output.hpp"

namespace silodem {

namespace fs = std::filesystem;

namespace {

constexpr int kFormat = 1;

template <class T>
hid_t h5type();
template <>
hid_t h5type<double>() {
  return H5T_NATIVE_DOUBLE;
}
template <>
hid_t h5type<std::int64_t>() {
  return H5T_NATIVE_INT64;
}
template <>
hid_t h5type<int>() {
  return H5T_NATIVE_INT;
}

template <class T>
void put(hid_t f, const char* name, const std::vector<T>& v) {
  write_h5_dataset(f, name, h5type<T>(), v.data(), v.size());
}

template <class T>
std::vector<T> get(hid_t f, const char* name) {
  const std::string what = std::string("checkpoint: reading ") + name;
  H5Id d(H5Dopen2(f, name, H5P_DEFAULT), H5Dclose, what);
  H5Id space(H5Dget_space(d), H5Sclose, what);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  if (n < 0) throw std::runtime_error(what + " failed");
  std::vector<T> v(static_cast<size_t>(n));
  if (n > 0 && H5Dread(d, h5type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
    throw std::runtime_error(what + " failed");
  return v;
}

void put_text(hid_t f, const char* name, const std::string& s) {
  write_h5_dataset(f, name, H5T_NATIVE_CHAR, s.data(), s.size());
}

std::string get_text(hid_t f, const char* name) {
  const std::string what = std::string("checkpoint: reading ") + name;
  H5Id d(H5Dopen2(f, name, H5P_DEFAULT), H5Dclose, what);
  H5Id space(H5Dget_space(d), H5Sclose, what);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  if (n < 0) throw std::runtime_error(what + " failed");
  std::string s(static_cast<size_t>(n), '\0');
  if (n > 0 && H5Dread(d, H5T_NATIVE_CHAR, H5S_ALL, H5S_ALL, H5P_DEFAULT, s.data()) < 0)
    throw std::runtime_error(what + " failed");
  return s;
}

std::vector<double> flat(const std::vector<Vec3d>& v) {
  std::vector<double> out;
  out.reserve(3 * v.size());
  for (const Vec3d& a : v) out.insert(out.end(), a.begin(), a.end());
  return out;
}
std::vector<Vec3d> unflat(const std::vector<double>& v) {
  std::vector<Vec3d> out(v.size() / 3);
  for (size_t k = 0; k < out.size(); ++k) out[k] = {v[3 * k], v[3 * k + 1], v[3 * k + 2]};
  return out;
}

}  // namespace

namespace {

void write_checkpoint_file(const std::string& tmp, const Checkpoint& c) {
  H5Id f(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
         "checkpoint: creating " + tmp);
  const EngineState& e = c.engine;
  nlohmann::json meta = c.meta;
  meta["format"] = kFormat;
  meta["scene_source"] = c.scene_source;
  meta["engine"] = {{"steps", e.steps},
                    {"rebuilds", e.rebuilds},
                    {"time", e.time},
                    {"grid_origin", e.grid_origin},
                    {"gravity", e.gravity},
                    {"rebuild_pending", e.rebuild_pending},
                    {"wall_features", e.wall_features},
                    {"silo", e.silo},
                    {"counters",
                     {e.counters.crossings_down, e.counters.crossings_up,
                      e.counters.last_crossing_step, e.counters.reinjected}},
                    {"planes", {e.planes.detector_z, e.planes.reinject_z}},
                    {"perturbation",
                     {{"active", e.perturbation.active},
                      {"cylindrical", e.perturbation.cylindrical},
                      {"center", e.perturbation.center},
                      {"half_width", e.perturbation.half_width},
                      {"z_low", e.perturbation.z_low},
                      {"z_high", e.perturbation.z_high},
                      {"vz", e.perturbation.vz},
                      {"horizontal", e.perturbation.horizontal},
                      {"seed", e.perturbation.seed},
                      {"drive", perturb_drive_name(e.perturbation.drive)},
                      {"max_force_weights", e.perturbation.max_force_weights}}},
                    {"contact_peak", {e.contact_peak.overlap, e.contact_peak.force_per_mass}},
                    {"floor_open", std::vector<int>(e.floor_open.begin(), e.floor_open.end())}};
  put_text(f, "meta", meta.dump());
  put_text(f, "scene", c.scene_toml);
  put(f, "id", e.id);
  put(f, "radius", e.radius);
  put(f, "position", flat(e.position));
  put(f, "velocity", flat(e.velocity));
  put(f, "angular_velocity", flat(e.angular_velocity));
  put(f, "force", flat(e.force));
  put(f, "torque", flat(e.torque));
  put(f, "position_at_build", flat(e.position_at_build));
  put(f, "wall_spring", e.wall_spring);
  put(f, "list_partners", e.list_partners);
  put(f, "list_springs", e.list_springs);
  put(f, "reinject_ids", e.reinject_ids);
  if (H5Fflush(f, H5F_SCOPE_GLOBAL) < 0) throw std::runtime_error("checkpoint: flush failed");
  f.close();
}

}  // namespace

void write_checkpoint(const std::string& path, const Checkpoint& c) {
  const std::string tmp = path + ".tmp";
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  try {
    write_checkpoint_file(tmp, c);
    // On disk before it replaces the last good checkpoint.
    sync_file(tmp);
    fs::rename(tmp, path);
  } catch (const std::exception& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::runtime_error(fmt::format(
        "{}, writing {}{}; {}", e.what(), tmp, write_failure_hint(tmp),
        fs::exists(path, ec)
            ? "the earlier " + path + " is as it was: `silodem resume` continues from it"
            : "there is no earlier checkpoint"));
  }
}

Checkpoint read_checkpoint(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (!fs::exists(path)) throw std::invalid_argument("no checkpoint at " + path);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) throw std::invalid_argument(path + " is not an HDF5 checkpoint");
  Checkpoint c;
  try {
    if (H5Lexists(f, "meta", H5P_DEFAULT) <= 0 || H5Lexists(f, "scene", H5P_DEFAULT) <= 0)
      throw std::invalid_argument(path + " is an HDF5 file but not a silodem checkpoint");
    c.meta = nlohmann::json::parse(get_text(f, "meta"));
    if (c.meta.value("format", 0) != kFormat)
      throw std::invalid_argument(path + ": checkpoint format " +
                                  std::to_string(c.meta.value("format", 0)) +
                                  ", this silodem reads format " + std::to_string(kFormat));
    c.scene_toml = get_text(f, "scene");
    c.scene_source = c.meta.value("scene_source", std::string("checkpoint"));
    EngineState& e = c.engine;
    const auto& m = c.meta.at("engine");
    e.steps = m.at("steps");
    e.rebuilds = m.at("rebuilds");
    e.time = m.at("time");
    e.grid_origin = m.at("grid_origin");
    e.has_gravity = m.contains("gravity");
    if (e.has_gravity) e.gravity = m.at("gravity");
    e.rebuild_pending = m.value("rebuild_pending", false);
    e.wall_features = m.at("wall_features");
    e.silo = m.at("silo");
    const auto& k = m.at("counters");
    e.counters = {k[0], k[1], k[2], k[3]};
    e.planes = {m.at("planes")[0], m.at("planes")[1]};
    const auto& p = m.at("perturbation");
    e.perturbation.active = p.at("active");
    e.perturbation.cylindrical = p.at("cylindrical");
    e.perturbation.center = p.at("center");
    e.perturbation.half_width = p.at("half_width");
    e.perturbation.z_low = p.at("z_low");
    e.perturbation.z_high = p.at("z_high");
    e.perturbation.vz = p.at("vz");
    e.perturbation.horizontal = p.at("horizontal");
    e.perturbation.seed = p.at("seed");
    // Absent in checkpoints from before the drive could be chosen: the kinematic one.
    const std::string drive = p.value("drive", std::string("kinematic"));
    bool known = false;
    for (PerturbDrive d : kPerturbDrives)
      if (drive == perturb_drive_name(d)) {
        e.perturbation.drive = d;
        known = true;
      }
    if (!known)
      throw std::invalid_argument(path + ": unknown perturbation drive \"" + drive + "\"");
    e.perturbation.max_force_weights =
        p.value("max_force_weights", PerturbationSpec{}.max_force_weights);
    if (m.contains("contact_peak"))
      e.contact_peak = {m.at("contact_peak")[0], m.at("contact_peak")[1]};
    for (int v : m.at("floor_open").get<std::vector<int>>())
      e.floor_open.push_back(static_cast<char>(v));
    e.id = get<std::int64_t>(f, "id");
    e.radius = get<double>(f, "radius");
    e.position = unflat(get<double>(f, "position"));
    e.velocity = unflat(get<double>(f, "velocity"));
    e.angular_velocity = unflat(get<double>(f, "angular_velocity"));
    e.force = unflat(get<double>(f, "force"));
    e.torque = unflat(get<double>(f, "torque"));
    e.position_at_build = unflat(get<double>(f, "position_at_build"));
    e.wall_spring = get<double>(f, "wall_spring");
    e.list_partners = get<int>(f, "list_partners");
    e.list_springs = get<double>(f, "list_springs");
    e.reinject_ids = get<std::int64_t>(f, "reinject_ids");
  } catch (...) {
    H5Fclose(f);
    throw;
  }
  H5Fclose(f);
  return c;
}

}  // namespace silodem
