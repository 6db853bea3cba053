#include "host/output.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <fmt/core.h>

#include "host/h5_id.hpp"

namespace silodem {

namespace fs = std::filesystem;

namespace {

void check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("HDF5: " + what + " failed");
}

void attribute(hid_t obj, const char* name, hid_t type, const void* value) {
  H5Id space(H5Screate(H5S_SCALAR), H5Sclose, "HDF5: H5Screate");
  H5Id a(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
         std::string("HDF5: attribute ") + name);
  check(H5Awrite(a, type, value), name);
  a.close();
  space.close();
}

std::vector<double> flatten(const std::vector<Vec3d>& v, const std::vector<std::size_t>& order) {
  std::vector<double> out;
  out.reserve(3 * order.size());
  for (std::size_t k : order) out.insert(out.end(), v[k].begin(), v[k].end());
  return out;
}

}  // namespace

SnapshotWriter::SnapshotWriter(std::string dir, std::string stem, bool append,
                               std::int64_t keep_through_step)
    : dir_(std::move(dir)), stem_(std::move(stem)) {
  fs::create_directories(dir_);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (append && fs::exists(h5_path())) {
    try {
      read_series(keep_through_step);
      write_xdmf();
      return;
    } catch (const std::runtime_error& e) {
      // A series this run cannot go on with (cut by a failed write, or held open by another
      // program) is kept aside, not thrown away, and a new one starts at the checkpoint.
      entries_.clear();
      const std::string aside = h5_path() + ".unreadable";
      std::error_code ec;
      fs::rename(h5_path(), aside, ec);
      if (ec) throw;
      std::fprintf(stderr,
                   "silodem: warning: %s; it is kept as %s and the snapshot series starts anew "
                   "at the checkpoint\n",
                   e.what(), aside.c_str());
    }
  }
  try {
    H5Id f(H5Fcreate(h5_path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
           "HDF5: creating " + h5_path());
    // Snapshots in the order written: readers that list a group (h5py's keys(), HDFView)
    // then give 0, 1, 2, ..., 10, 11, not the name order 0, 1, 10, 11, 2.
    H5Id gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose, "HDF5: group properties");
    check(H5Pset_link_creation_order(gcpl, H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED),
          "HDF5: link creation order");
    H5Id g(H5Gcreate2(f, "snapshots", H5P_DEFAULT, gcpl, H5P_DEFAULT), H5Gclose,
           "HDF5: creating /snapshots");
    g.close();
    gcpl.close();
    f.close();
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(e.what() + write_failure_hint(h5_path()));
  }
  write_xdmf();
}

void SnapshotWriter::read_series(std::int64_t keep_through_step) {
  const std::string damaged = fmt::format(
      "{} cannot be continued (cut short by a failed write, or open in another program?)",
      h5_path());
  const hid_t opened = H5Fopen(h5_path().c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (opened < 0) throw std::runtime_error(damaged);
  H5Id f(opened, H5Fclose, damaged);
  bool dropping = false;
  auto read_attribute = [&](hid_t g, const char* name, hid_t type, void* value) {
    if (H5Aexists(g, name) <= 0) throw std::runtime_error(damaged);
    H5Id at(H5Aopen(g, name, H5P_DEFAULT), H5Aclose, damaged);
    if (H5Aread(at, type, value) < 0) throw std::runtime_error(damaged);
    at.close();
  };
  for (int k = 0;; ++k) {
    const std::string name = "/snapshots/" + std::to_string(k);
    if (H5Lexists(f, "/snapshots", H5P_DEFAULT) <= 0) throw std::runtime_error(damaged);
    if (H5Lexists(f, name.c_str(), H5P_DEFAULT) <= 0) break;
    std::int64_t step = 0;
    double t = 0;
    hssize_t n = -1;
    {
      H5Id g(H5Gopen2(f, name.c_str(), H5P_DEFAULT), H5Gclose, damaged);
      read_attribute(g, "step", H5T_NATIVE_INT64, &step);
      dropping = dropping || step > keep_through_step;
      if (!dropping) {
        read_attribute(g, "time", H5T_NATIVE_DOUBLE, &t);
        if (H5Lexists(g, "id", H5P_DEFAULT) <= 0) throw std::runtime_error(damaged);
        H5Id d(H5Dopen2(g, "id", H5P_DEFAULT), H5Dclose, damaged);
        H5Id sp(H5Dget_space(d), H5Sclose, damaged);
        n = H5Sget_simple_extent_npoints(sp);
        if (n < 0) throw std::runtime_error(damaged);
      }
    }
    if (dropping) {
      check(H5Ldelete(f, name.c_str(), H5P_DEFAULT), "dropping " + name);
      continue;
    }
    entries_.push_back({k, t, static_cast<std::size_t>(n), step});
  }
  f.close();
}

std::string SnapshotWriter::h5_path() const {
  return (fs::path(dir_) / (stem_ + ".h5")).string();
}
std::string SnapshotWriter::xdmf_path() const {
  return (fs::path(dir_) / (stem_ + ".xdmf")).string();
}

int SnapshotWriter::write(const GrainSnapshot& s, const std::vector<ContactRecord>* contacts) {
  // HDF5's error printing is switched per thread, and ensemble replicas write from their own.
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const int index = count();
  const std::size_t n = s.id.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return s.id[a] < s.id[b]; });
  std::vector<std::int64_t> id(n);
  std::vector<double> radius(n);
  for (std::size_t k = 0; k < n; ++k) {
    id[k] = s.id[order[k]];
    radius[k] = s.radius[order[k]];
  }
  try {
    H5Id f(H5Fopen(h5_path().c_str(), H5F_ACC_RDWR, H5P_DEFAULT), H5Fclose,
           "HDF5: opening " + h5_path());
    const std::string name = "/snapshots/" + std::to_string(index);
    H5Id g(H5Gcreate2(f, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
           "HDF5: " + name);
    attribute(g, "time", H5T_NATIVE_DOUBLE, &s.time);
    attribute(g, "step", H5T_NATIVE_INT64, &s.step);
    write_h5_dataset(g, "id", H5T_NATIVE_INT64, id.data(), n, 1);
    write_h5_dataset(g, "radius", H5T_NATIVE_DOUBLE, radius.data(), n, 1);
    write_h5_dataset(g, "position", H5T_NATIVE_DOUBLE, flatten(s.position, order).data(), n, 3);
    write_h5_dataset(g, "velocity", H5T_NATIVE_DOUBLE, flatten(s.velocity, order).data(), n, 3);
    write_h5_dataset(g, "angular_velocity", H5T_NATIVE_DOUBLE,
                     flatten(s.angular_velocity, order).data(), n, 3);
    if (contacts) {
      H5Id c(H5Gcreate2(g, "contacts", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
             "HDF5: contacts");
      const std::size_t m = contacts->size();
      std::vector<std::int64_t> a(m), b(m);
      std::vector<double> fn(3 * m), ft(3 * m), ov(m);
      for (std::size_t k = 0; k < m; ++k) {
        const ContactRecord& r = (*contacts)[k];
        a[k] = r.id_a;
        b[k] = r.id_b;
        ov[k] = r.overlap;
        for (int q = 0; q < 3; ++q) {
          fn[3 * k + q] = r.normal_force[q];
          ft[3 * k + q] = r.tangential_force[q];
        }
      }
      write_h5_dataset(c, "id_a", H5T_NATIVE_INT64, a.data(), m, 1);
      write_h5_dataset(c, "id_b", H5T_NATIVE_INT64, b.data(), m, 1);
      write_h5_dataset(c, "overlap", H5T_NATIVE_DOUBLE, ov.data(), m, 1);
      write_h5_dataset(c, "normal_force", H5T_NATIVE_DOUBLE, fn.data(), m, 3);
      write_h5_dataset(c, "tangential_force", H5T_NATIVE_DOUBLE, ft.data(), m, 3);
      c.close();
    }
    g.close();
    check(H5Fflush(f, H5F_SCOPE_GLOBAL), "flush of " + h5_path());
    f.close();
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(fmt::format("writing snapshot {} into {}: {}{}", index, h5_path(),
                                         e.what(), write_failure_hint(h5_path())));
  }
  entries_.push_back({index, s.time, n, s.step});
  write_xdmf();
  return index;
}

void SnapshotWriter::write_xdmf() const {
  const std::string h5 = stem_ + ".h5";
  std::string x =
      "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
      "<Xdmf Version=\"3.0\">\n <Domain>\n"
      "  <Grid Name=\"grains\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const Entry& e : entries_) {
    const std::string p = fmt::format("{}:/snapshots/{}", h5, e.index);
    auto item = [&](const char* field, const char* type, int precision, int cols) {
      return fmt::format(
          "     <DataItem Dimensions=\"{}{}\" NumberType=\"{}\" Precision=\"{}\" "
          "Format=\"HDF\">{}/{}</DataItem>\n",
          e.n, cols > 1 ? " 3" : "", type, precision, p, field);
    };
    x += fmt::format("   <Grid Name=\"snapshot_{}\" GridType=\"Uniform\">\n", e.index);
    x += fmt::format("    <Time Value=\"{:.17g}\"/>\n", e.time);
    x += fmt::format(
        "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\" "
        "NodesPerElement=\"1\"/>\n",
        e.n);
    x += "    <Geometry GeometryType=\"XYZ\">\n" + item("position", "Float", 8, 3) +
         "    </Geometry>\n";
    x += "    <Attribute Name=\"radius\" AttributeType=\"Scalar\" Center=\"Node\">\n" +
         item("radius", "Float", 8, 1) + "    </Attribute>\n";
    x += "    <Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\">\n" +
         item("id", "Int", 8, 1) + "    </Attribute>\n";
    x += "    <Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">\n" +
         item("velocity", "Float", 8, 3) + "    </Attribute>\n";
    x += "    <Attribute Name=\"angular_velocity\" AttributeType=\"Vector\" Center=\"Node\">\n" +
         item("angular_velocity", "Float", 8, 3) + "    </Attribute>\n";
    x += "   </Grid>\n";
  }
  x += "  </Grid>\n </Domain>\n</Xdmf>\n";
  write_text_atomically(xdmf_path(), x);
}

void prepare_out_dir(const std::string& dir, const char* option, bool refuse_earlier_run,
                     bool overwrite) {
  const fs::path d = fs::absolute(dir);
  std::error_code ec;
  if (fs::exists(d, ec) && !fs::is_directory(d, ec))
    throw std::invalid_argument(
        fmt::format("{} {}: exists and is not a directory; give a directory", option, dir));
  // Made to see that it can be, then unmade: input found bad later must leave no directory
  // behind (the run makes it again). access() alone would let root through into /proc.
  std::vector<fs::path> made;
  for (fs::path p = d; !fs::exists(p, ec) && p.has_parent_path() && p.parent_path() != p;
       p = p.parent_path())
    made.push_back(p);
  fs::create_directories(d, ec);
  const bool writable = !ec && access(d.c_str(), W_OK | X_OK) == 0;
  const std::string why = ec ? ec.message() : std::strerror(errno);
  for (const fs::path& p : made) fs::remove(p, ec);  // deepest first; only if still empty
  if (!writable)
    throw std::invalid_argument(
        fmt::format("{} {}: cannot make or write the directory: {}", option, dir, why));
  if (!refuse_earlier_run || overwrite) return;
  for (const char* mark : {"checkpoint.h5", "summary.json", "blowup.json", "ensemble.json"})
    if (fs::exists(d / mark))
      throw std::invalid_argument(fmt::format(
          "{} {} holds an earlier run ({}){}: give another {}, or --overwrite to replace it",
          option, dir, mark,
          std::string(mark) == "checkpoint.h5" || std::string(mark) == "ensemble.json"
              ? fmt::format("; continue it with `silodem resume {}`", dir)
              : "",
          option));
}

void write_run_scene(const std::string& dir, const std::string& source,
                     const std::string& resolved_toml) {
  const fs::path target = fs::path(dir) / "scene.toml";
  std::error_code ec;
  if (fs::exists(source, ec) && fs::equivalent(source, target, ec)) return;
  write_text_atomically(target.string(), resolved_toml);
}

double number_or_nan(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : std::nan("");
}

std::string write_failure_hint(const std::string& path) {
  std::error_code ec;
  fs::path dir = fs::absolute(path, ec).parent_path();
  while (!dir.empty() && !fs::exists(dir, ec) && dir.has_parent_path() && dir.parent_path() != dir)
    dir = dir.parent_path();
  struct statvfs v {};
  if (statvfs(dir.c_str(), &v) != 0) return "";
  if (v.f_flag & ST_RDONLY) return fmt::format(" ({} is on a read-only file system)", dir.string());
  const double free_bytes = static_cast<double>(v.f_bavail) * static_cast<double>(v.f_frsize);
  if (free_bytes < 64.0 * 1024 * 1024)
    return fmt::format(" (the file system holding {} has {:.3g} MB free)", dir.string(),
                       free_bytes / 1e6);
  return "";
}

void sync_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0 || ::fsync(fd) != 0) {
    const std::string why = std::strerror(errno);
    if (fd >= 0) ::close(fd);
    throw std::runtime_error(fmt::format("syncing to disk failed: {}", why));
  }
  ::close(fd);
}

void write_text_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  bool written = false;
  {
    std::ofstream o(tmp, std::ios::trunc);
    if (o) {
      o << text;
      o.close();
      written = !o.fail();
    }
  }
  if (!written) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::runtime_error(fmt::format("writing {} failed{}", path, write_failure_hint(path)));
  }
  fs::rename(tmp, path);
}

nlohmann::json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(fmt::format("cannot open {}", path));
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return nlohmann::json::parse(ss.str());
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(fmt::format(
        "{} is not valid JSON (damaged, or cut short?): {}; repair it or move its run away", path,
        e.what()));
  }
}

void write_json_atomically(const std::string& path, const nlohmann::json& j) {
  write_text_atomically(path, j.dump(2) + "\n");
}

}  // namespace silodem
