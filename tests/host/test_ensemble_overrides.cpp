// How `silodem run --replicas N --set ...` splits its overrides among the replicas.
#include <gtest/gtest.h>

#include "host/ensemble.hpp"

namespace silodem {
namespace {

const char* kBase = R"(
[scene]
kind = "silo_quasi2d"
gravity = 9.81
[protocol]
seed = 40
[particles_like]
vector = [0, 0, -9.81]
)";

TEST(ReplicaOverrides, ListsGoOneValuePerReplicaAndSeedsCountUp) {
  const auto r = replica_overrides(
      kBase, {"scene.orifice_diameter=[0.02, 0.03, 0.04]", "protocol.avalanches=5"}, 3);
  ASSERT_EQ(r.size(), 3u);
  // Each value comes back as TOML that parses to the same double.
  auto value = [](const std::string& o) { return std::stod(o.substr(o.find('=') + 1)); };
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(r[k].size(), 3u);
    EXPECT_EQ(r[k][0].rfind("scene.orifice_diameter=", 0), 0u) << r[k][0];
    EXPECT_EQ(value(r[k][0]), 0.02 + 0.01 * k);
    EXPECT_EQ(r[k][1], "protocol.avalanches=5");
    EXPECT_EQ(r[k][2], "protocol.seed=" + std::to_string(40 + k));
  }
}

TEST(ReplicaOverrides, AVectorKeyTakesAListOfVectors) {
  // The key holds an array in the scene: a plain array is one value for all replicas.
  auto r = replica_overrides(kBase, {"particles_like.vector=[0, 0, -1]"}, 3);
  EXPECT_EQ(r[1][0], "particles_like.vector=[0, 0, -1]");
  r = replica_overrides(kBase, {"particles_like.vector=[[0, 0, -1], [0, 0, -2]]"}, 2);
  EXPECT_EQ(r[1][0], "particles_like.vector=[ 0, 0, -2 ]");
}

TEST(ReplicaOverrides, GivenSeedsAreKeptAndAScalarSeedIsTheBase) {
  auto r = replica_overrides(kBase, {"protocol.seed=[7, 9]"}, 2);
  EXPECT_EQ(r[1], (std::vector<std::string>{"protocol.seed=9"}));
  r = replica_overrides(kBase, {"protocol.seed=100"}, 2);
  EXPECT_EQ(r[1].back(), "protocol.seed=101");
}

TEST(ReplicaOverrides, AListOfTheWrongLengthNamesTheKey) {
  try {
    replica_overrides(kBase, {"scene.gravity=[1, 2]"}, 3);
    FAIL() << "accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("scene.gravity"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("2 values for 3 replicas"), std::string::npos) << e.what();
  }
  EXPECT_THROW(replica_overrides(kBase, {}, 0), SceneError);
}

}  // namespace
}  // namespace silodem
