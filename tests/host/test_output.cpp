// Snapshot files read back through the HDF5 library; the XDMF index points at them.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "host/output.hpp"

namespace silodem {
namespace {

namespace fs = std::filesystem;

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
  s.velocity = s.position;
  s.angular_velocity = s.position;
  w.write(s);
  s.time = 0.5;
  w.write(s);

  const hid_t f = H5Fopen(w.h5_path().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const hid_t d = H5Dopen2(f, "/snapshots/1/position", H5P_DEFAULT);
  ASSERT_GE(d, 0);
  double pos[9];
  ASSERT_GE(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, pos), 0);
  EXPECT_EQ(pos[0], 2.0);  // id 2 first
  EXPECT_EQ(pos[8], 9.0);
  H5Dclose(d);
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

}  // namespace
}  // namespace silodem
