// Snapshot files read back through the HDF5 library; the XDMF index points at them.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/resource.h>

#include <csignal>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "host/checkpoint.hpp"
#include "host/output.hpp"

namespace silodem {
namespace {

namespace fs = std::filesystem;

// As silodem's main does, before any HDF5 call: the file whose close fails below stays
// registered with HDF5 1.10, and its exit handler would crash on it after the tests passed.
const int kNoHdf5ExitHandler = (H5dont_atexit(), 0);

// Names that sort otherwise than their numbers (10 before 2): a reader that lists the group
// by creation order, as h5py does where the group tracks it, gets them as written.
TEST(Output, SnapshotGroupListsInTheOrderWritten) {
  const fs::path dir = fs::temp_directory_path() / "silodem_output_order_test";
  fs::remove_all(dir);
  SnapshotWriter w(dir.string());
  GrainSnapshot s;
  s.id = {1};
  s.radius = {0.5};
  s.position = {{0, 0, 0}};
  s.velocity = {{0, 0, 0}};
  s.angular_velocity = {{0, 0, 0}};
  for (int k = 0; k < 12; ++k) {
    s.step = k;
    w.write(s);
  }
  const hid_t f = H5Fopen(w.h5_path().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const hid_t g = H5Gopen2(f, "/snapshots", H5P_DEFAULT);
  ASSERT_GE(g, 0);
  const hid_t gcpl = H5Gget_create_plist(g);
  unsigned flags = 0;
  ASSERT_GE(H5Pget_link_creation_order(gcpl, &flags), 0);
  EXPECT_TRUE(flags & H5P_CRT_ORDER_TRACKED);
  EXPECT_TRUE(flags & H5P_CRT_ORDER_INDEXED);
  H5Pclose(gcpl);
  std::vector<std::string> names;
  hsize_t at = 0;
  ASSERT_GE(H5Literate(
                g, H5_INDEX_CRT_ORDER, H5_ITER_INC, &at,
                [](hid_t, const char* name, const H5L_info_t*, void* out) -> herr_t {
                  static_cast<std::vector<std::string>*>(out)->push_back(name);
                  return 0;
                },
                &names),
            0);
  std::vector<std::string> written;
  for (int k = 0; k < 12; ++k) written.push_back(std::to_string(k));
  EXPECT_EQ(names, written);
  H5Gclose(g);
  H5Fclose(f);
}

TEST(Output, SnapshotsAreOrderedByIdAndIndexedByXdmf) {
  const fs::path dir = fs::temp_directory_path() / "silodem_output_test";
  fs::remove_all(dir);
  SnapshotWriter w(dir.string());
  GrainSnapshot s;
  s.time = 0.25;
  s.step = 7;
  s.id = {5, 2, 9};
  s.radius = {0.5, 0.2, 0.9};
  s.position = {{5, 5, 5}, {2, 2, 2}, {9, 9, 9}};
  // Every field tells its grain and its name apart: id k has position k, velocity 10 k,
  // spin -k and radius k / 10.
  s.velocity = {{50, 50, 50}, {20, 20, 20}, {90, 90, 90}};
  s.angular_velocity = {{-5, -5, -5}, {-2, -2, -2}, {-9, -9, -9}};
  w.write(s);
  s.time = 0.5;
  w.write(s);

  const hid_t f = H5Fopen(w.h5_path().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  auto read = [&](const char* name, hid_t type, void* into) {
    const hid_t d = H5Dopen2(f, (std::string("/snapshots/1/") + name).c_str(), H5P_DEFAULT);
    ASSERT_GE(d, 0) << name;
    ASSERT_GE(H5Dread(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, into), 0) << name;
    H5Dclose(d);
  };
  long long id[3];
  double pos[9], vel[9], spin[9], rad[3];
  read("id", H5T_NATIVE_LLONG, id);
  read("position", H5T_NATIVE_DOUBLE, pos);
  read("velocity", H5T_NATIVE_DOUBLE, vel);
  read("angular_velocity", H5T_NATIVE_DOUBLE, spin);
  read("radius", H5T_NATIVE_DOUBLE, rad);
  const long long order[3] = {2, 5, 9};  // by id
  for (int i = 0; i < 3; ++i) {
    const double k = static_cast<double>(order[i]);
    EXPECT_EQ(id[i], order[i]);
    EXPECT_DOUBLE_EQ(rad[i], 0.1 * k);
    for (int a = 0; a < 3; ++a) {
      EXPECT_EQ(pos[3 * i + a], k);
      EXPECT_EQ(vel[3 * i + a], 10 * k);
      EXPECT_EQ(spin[3 * i + a], -k);
    }
  }
  const hid_t g = H5Gopen2(f, "/snapshots/1", H5P_DEFAULT);
  const hid_t a = H5Aopen(g, "time", H5P_DEFAULT);
  double t = 0;
  H5Aread(a, H5T_NATIVE_DOUBLE, &t);
  EXPECT_EQ(t, 0.5);
  H5Aclose(a);
  H5Gclose(g);
  H5Fclose(f);

  std::ifstream x(w.xdmf_path());
  std::stringstream ss;
  ss << x.rdbuf();
  const std::string xml = ss.str();
  EXPECT_NE(xml.find("particles.h5:/snapshots/1/position"), std::string::npos);
  EXPECT_NE(xml.find("CollectionType=\"Temporal\""), std::string::npos);
  EXPECT_NE(xml.find("<Time Value=\"0.5\"/>"), std::string::npos);
  fs::remove_all(dir);
}

// What the engine needs to go on exactly comes back from the file: the gravity of the moment
// and a rebuild still pending after a re-injection on a fixed interval. A file written before
// the pending rebuild was saved reads as none pending.
TEST(Checkpoint, EngineStateThatIsNotInTheGrainsComesBack) {
  const fs::path dir = fs::temp_directory_path() / "silodem_checkpoint_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  Checkpoint c;
  c.scene_toml = "[scene]\n";
  c.scene_source = "test";
  c.meta = {{"driver", 1}};
  EngineState& e = c.engine;
  e.steps = 1234;
  e.rebuilds = 17;
  e.time = 0.5;
  e.wall_features = 1;
  e.has_gravity = true;
  e.gravity = {0, 0, -98.1};
  e.id = {3, 1};
  e.radius = {0.005, 0.006};
  e.position = e.velocity = e.angular_velocity = e.force = e.torque =
      e.position_at_build = {{0.1, 0.2, 0.3}, {0.4, 0.5, 0.6}};
  e.wall_spring = std::vector<double>(6, 0.0);
  for (const bool pending : {true, false}) {
    e.rebuild_pending = pending;
    const std::string path = (dir / "checkpoint.h5").string();
    write_checkpoint(path, c);
    const Checkpoint back = read_checkpoint(path);
    EXPECT_EQ(back.engine.rebuild_pending, pending);
    EXPECT_EQ(back.engine.steps, 1234);
    EXPECT_EQ(back.engine.rebuilds, 17);
    EXPECT_TRUE(back.engine.has_gravity);
    EXPECT_EQ(back.engine.gravity[2], -98.1);
    EXPECT_EQ(back.engine.id, e.id);
    EXPECT_EQ(back.engine.position_at_build[1][2], 0.6);
    EXPECT_EQ(back.meta.value("driver", 0), 1);
  }
  // The same file without the key, as an older silodem wrote it: its meta text replaced.
  {
    const std::string path = (dir / "old.h5").string();
    e.rebuild_pending = true;
    write_checkpoint(path, c);
    nlohmann::json meta = read_checkpoint(path).meta;
    ASSERT_TRUE(meta["engine"].contains("rebuild_pending"));
    meta["engine"].erase("rebuild_pending");
    const std::string text = meta.dump();
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    ASSERT_GE(H5Ldelete(f, "meta", H5P_DEFAULT), 0);
    const hsize_t n = text.size();
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t d =
        H5Dcreate2(f, "meta", H5T_NATIVE_CHAR, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(d, 0);
    H5Dwrite(d, H5T_NATIVE_CHAR, H5S_ALL, H5S_ALL, H5P_DEFAULT, text.data());
    H5Dclose(d);
    H5Sclose(space);
    H5Fclose(f);
    const Checkpoint back = read_checkpoint(path);
    EXPECT_FALSE(back.engine.rebuild_pending);
    EXPECT_EQ(back.engine.steps, 1234);
  }
  fs::remove_all(dir);
}

// A write that the disk cannot take (here a file-size limit, as a full disk would) must fail
// loudly and leave the last good checkpoint in place. HDF5 reports it only when the datasets
// and the file are closed: every dataset below is smaller than its 64 KiB sieve buffer, so
// none of it reaches the disk at H5Dwrite.
TEST(Checkpoint, AWriteTheDiskCannotTakeFailsAndKeepsTheEarlierOne) {
  const fs::path dir = fs::temp_directory_path() / "silodem_checkpoint_full";
  fs::remove_all(dir);
  fs::create_directories(dir);
  Checkpoint c;
  c.scene_toml = "[scene]\n";
  c.scene_source = "test";
  EngineState& e = c.engine;
  e.steps = 1234;
  e.wall_features = 1;
  const int n = 2000;  // 48 kB per vector field
  for (int i = 0; i < n; ++i) {
    e.id.push_back(i);
    e.radius.push_back(0.005);
    e.position.push_back({0.01 * i, 0.5, 0.25});
  }
  e.velocity = e.angular_velocity = e.force = e.torque = e.position_at_build = e.position;
  e.wall_spring = std::vector<double>(3 * n, 1e-6);
  const std::string path = (dir / "checkpoint.h5").string();
  write_checkpoint(path, c);
  const auto size_before = fs::file_size(path);
  ASSERT_GT(size_before, 300000u);

  e.steps = 5678;
  struct rlimit before {};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &before), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);  // EFBIG instead of a signal
  struct rlimit small = before;
  small.rlim_cur = 100000;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  std::string what;
  try {
    write_checkpoint(path, c);
  } catch (const std::runtime_error& err) {
    what = err.what();
  }
  // The snapshot series fails the same way, naming the file.
  std::string snapshot_what;
  try {
    SnapshotWriter w((dir / "series").string());
    GrainSnapshot s;
    s.id = e.id;
    s.radius = e.radius;
    s.position = s.velocity = s.angular_velocity = e.position;
    w.write(s);
    w.write(s);
  } catch (const std::runtime_error& err) {
    snapshot_what = err.what();
  }
  setrlimit(RLIMIT_FSIZE, &before);
  std::signal(SIGXFSZ, old_handler);

  EXPECT_NE(what.find("the earlier " + path + " is as it was"), std::string::npos) << what;
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_EQ(fs::file_size(path), size_before);
  EXPECT_EQ(read_checkpoint(path).engine.steps, 1234);
  EXPECT_NE(snapshot_what.find("particles.h5"), std::string::npos) << snapshot_what;
  EXPECT_NE(what.find("failed"), std::string::npos) << what;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace silodem
