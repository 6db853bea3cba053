// Tangential springs belong to the pair: they survive rebuilds and re-sorting, and vanish
// when the contact opens.
#include <gtest/gtest.h>

#include "precision.hpp"

#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <tuple>

#include "helpers.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;

SystemSpec frictional_pile() {
  SystemSpec s = empty_system(0.5, 0.5);
  s.gravity = {0, 0, -9.81};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.08, 0.08, 0.3};
  s.grains = testing::random_gas(150, 0.009, 0.011, {0, 0, 0}, {0.08, 0.08, 0.12}, 0.1, 42);
  s.walls = testing::open_box(0.08);
  s.timestep = 5e-6;
  s.skin = 0.001;
  return s;
}

using WallKey = std::tuple<std::int64_t, int, int>;
std::map<WallKey, Vec3d> wall_springs(const Engine& e) {
  std::map<WallKey, Vec3d> m;
  for (const ContactRecord& c : e.contacts())
    if (c.id_b < 0) m[{c.id_a, c.wall, c.feature}] = c.tangential_spring;
  return m;
}

TEST(TangentialSprings, SurviveForcedRebuildAndResort) {
  Engine eng(frictional_pile());
  eng.advance(40000);  // 0.2 s: the pile has formed, grains still slide and roll
  const auto pairs_before = testing::pair_springs(eng);
  const auto walls_before = wall_springs(eng);
  int nonzero = 0;
  for (const auto& [k, v] : pairs_before) nonzero += (v[0] != 0 || v[1] != 0 || v[2] != 0);
  ASSERT_GT(nonzero, 50) << "the test needs many loaded springs";
  int walls_loaded = 0;
  for (const auto& [k, v] : walls_before) walls_loaded += (v[0] != 0 || v[1] != 0 || v[2] != 0);
  ASSERT_GT(walls_loaded, 10) << "the test needs loaded wall springs";
  const std::vector<std::int64_t> order_before = eng.snapshot().id;

  // Moving the grid origin by a fraction of a cell changes most cell indices: the rebuild
  // then really re-sorts the grains.
  const double c = 1.0 / eng.grid().inv_cell.x;
  eng.shift_cell_grid({0.37 * c, 0.41 * c, 0.29 * c});
  eng.rebuild();
  const std::vector<std::int64_t> order_after = eng.snapshot().id;
  int moved = 0;
  for (size_t i = 0; i < order_before.size(); ++i) moved += order_before[i] != order_after[i];
  ASSERT_GT(moved, 100) << "the re-sort did not reorder the grains";

  const auto pairs_after = testing::pair_springs(eng);
  ASSERT_EQ(pairs_after.size(), pairs_before.size());
  for (const auto& [k, v] : pairs_before) {
    ASSERT_EQ(pairs_after.count(k), 1u);
    for (int a = 0; a < 3; ++a) EXPECT_EQ(pairs_after.at(k)[a], v[a]) << k.first << "-" << k.second;
  }
  EXPECT_EQ(wall_springs(eng), walls_before);
}

// Forces at an instant (after grains are added, or gravity changes) are a look, not a step:
// the law there would rotate and cap the springs with velocities half a step on, and a
// sliding contact's cap then moves with its damping.
TEST(TangentialSprings, UnchangedByALookAtTheForces) {
  Engine eng(frictional_pile());
  eng.advance(40000);
  const auto pairs_before = testing::pair_springs(eng);
  const auto walls_before = wall_springs(eng);
  int sliding = 0;
  for (const ContactRecord& c : eng.contacts())
    sliding += testing::norm(c.tangential_force) > (1 - 1e-9) * 0.5 * testing::norm(c.normal_force);
  ASSERT_GT(sliding, 5) << "the test needs springs at the Coulomb limit";
  eng.set_gravity(0, {0, 0, -7.0});
  EXPECT_EQ(testing::pair_springs(eng), pairs_before);
  EXPECT_EQ(wall_springs(eng), walls_before);
}

TEST(TangentialSprings, TrajectoryUnchangedByResort) {
  // Two copies of the same pile; one is re-sorted mid-run. Everything must agree to round-off.
  Engine a(frictional_pile()), b(frictional_pile());
  a.advance(20000);
  b.advance(20000);
  const double c = 1.0 / b.grid().inv_cell.x;
  b.shift_cell_grid({0.5 * c, 0.5 * c, 0.5 * c});
  b.rebuild();
  a.advance(200);
  b.advance(200);
  const GrainSnapshot sa = a.snapshot(), sb = b.snapshot();
  std::map<std::int64_t, size_t> where;
  for (size_t i = 0; i < sb.id.size(); ++i) where[sb.id[i]] = i;
  double worst = 0;
  for (size_t i = 0; i < sa.id.size(); ++i)
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, std::fabs(sa.position[i][k] - sb.position[where[sa.id[i]]][k]));
  EXPECT_LT(worst, at_least_ulps(1e-9, 1e2) * 0.01);
  const auto pa = testing::pair_springs(a), pb = testing::pair_springs(b);
  ASSERT_EQ(pa.size(), pb.size());
  for (const auto& [k, v] : pa)
    for (int q = 0; q < 3; ++q) EXPECT_NEAR(pb.at(k)[q], v[q], at_least_ulps(1e-9, 1e3) * 1e-5);
}

TEST(TangentialSprings, OnePassForTwoKicksChangesNothing) {
  // advance(n) fuses each step's closing kick with the next step's drift; one step per call
  // never does. The same pile both ways: bitwise the same grains and springs.
  Engine fused(frictional_pile()), apart(frictional_pile());
  fused.advance(20000);  // 0.1 s: falling, landing, the first contacts with walls
  for (int k = 0; k < 20000; ++k) apart.advance(1);
  ASSERT_TRUE(testing::same_grains(fused.snapshot(), apart.snapshot(), /*forces=*/true));
  EXPECT_EQ(testing::pair_springs(fused), testing::pair_springs(apart));
  EXPECT_EQ(wall_springs(fused), wall_springs(apart));
  EXPECT_GT(fused.rebuild_count(), 0);
  EXPECT_FALSE(testing::pair_springs(fused).empty());
}

// Launches of the fused pass, counted through the Kokkos Tools callback while a CountFused
// lives (testing::ScopedToolCallback).
long fused_launches = 0;
Kokkos::Tools::beginFunction chained_begin = nullptr;
void count_fused(const char* name, std::uint32_t device, std::uint64_t* id) {
  if (std::string(name) == "silodem::gather_walls_kick_drift") ++fused_launches;
  if (chained_begin)
    chained_begin(name, device, id);
  else
    *id = 0;
}
struct CountFused : testing::ScopedToolCallback<Kokkos::Tools::beginFunction> {
  CountFused()
      : ScopedToolCallback(
            &count_fused, Kokkos::Tools::Experimental::get_callbacks().begin_parallel_reduce,
            &Kokkos::Tools::Experimental::set_begin_parallel_reduce_callback, chained_begin) {}
};

TEST(TangentialSprings, TheFusionSwitchedOffRunsThePassesApartToTheSameTrajectory) {
  // SystemSpec::drift_fusion = apart (run.kick_drift = "apart"): a step's gather and the
  // next step's kick-drift as two passes. The same pile both ways within one advance call:
  // bitwise the same grains and springs, and no fused pass when it is off.
  SystemSpec on = frictional_pile(), off = frictional_pile();
  on.drift_fusion = DriftFusion::fused;
  off.drift_fusion = DriftFusion::apart;
  Engine fused(on), apart(off);
  ASSERT_TRUE(fused.fuse_now());
  ASSERT_FALSE(apart.fuse_now());
  long with_fusion = 0, without = 0;
  {
    const CountFused counting;
    fused_launches = 0;
    fused.advance(20000);
    with_fusion = fused_launches;
    fused_launches = 0;
    apart.advance(20000);
    without = fused_launches;
  }
  // Unfused only before each blow-up check and at the end of the call.
  EXPECT_GE(with_fusion, 20000 - 20000 / off.stability.check_every - 1);
  EXPECT_EQ(without, 0);
  ASSERT_TRUE(testing::same_grains(fused.snapshot(), apart.snapshot(), /*forces=*/true));
  EXPECT_EQ(testing::pair_springs(fused), testing::pair_springs(apart));
  EXPECT_EQ(wall_springs(fused), wall_springs(apart));
  EXPECT_FALSE(testing::pair_springs(fused).empty());
}

// Advances `chunk` steps at a time (at most `most` steps) until the single contact has loaded its
// spring and then opened; false if it never loaded.
bool run_until_a_loaded_contact_opens(Engine& eng, int chunk, int most) {
  bool loaded = false;
  for (int steps = 0; steps < most; steps += chunk) {
    eng.advance(chunk);
    const auto c = eng.contacts();
    if (!c.empty()) {
      const Vec3d& sp = c[0].tangential_spring;
      loaded = loaded || (sp[0] * sp[0] + sp[1] * sp[1] + sp[2] * sp[2]) > 0;
    } else if (loaded) {
      break;
    }
  }
  return loaded;
}

TEST(TangentialSprings, DeletedWhenTheContactOpens) {
  // An oblique frictional collision loads the spring; once the grains part it must be zero.
  SystemSpec s = empty_system(0.9, 0.5);
  const double d = 0.01;
  const double dy = 0.004, dx = 0.5 * std::sqrt((d + 1e-4) * (d + 1e-4) - 4 * dy * dy);
  s.grains = {grain(1, d, {-dx, dy, 0}, {0.5, 0, 0}), grain(2, d, {dx, -dy, 0}, {-0.5, 0, 0})};
  s.skin = 0.02;  // the pair stays in the list after it separates
  s.timestep = 1e-7;
  Engine eng(s);
  ASSERT_TRUE(run_until_a_loaded_contact_opens(eng, 1, 20000));
  ASSERT_TRUE(eng.contacts().empty());
  const NeighborList& l = eng.neighbor_list();
  ASSERT_EQ(l.pairs, 1) << "the separated pair must still be listed for this check";
  auto spring = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), l.tangential_spring);
  EXPECT_EQ(spring(0, 0), 0.0);
  EXPECT_EQ(spring(0, 1), 0.0);
  EXPECT_EQ(spring(0, 2), 0.0);
}

// A wall contact that opens must zero its spring, or a later touch would start from the old
// displacement. Two ways to open: bouncing off a plane (the grain leaves the wall's reach, a
// bound that for a plane is exact), and sliding off the edge of a rectangle under gravity
// (still within the plate's slab, where the cheap bound says "may touch" and the exact
// nearest-point test says no).
void expect_wall_spring_cleared_one(const SystemSpec& s, const char* what) {
  Engine eng(s);
  ASSERT_TRUE(run_until_a_loaded_contact_opens(eng, 10, 20000))
      << what << ", lanes " << s.gather_lanes;
  ASSERT_TRUE(eng.contacts().empty())
      << what << ": still touching after " << eng.step_count() << " steps";
  auto spring =
      Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), eng.particles().wall_spring);
  for (int f = 0; f < static_cast<int>(spring.extent(1)); ++f)
    for (int a = 0; a < 3; ++a)
      EXPECT_EQ(spring(0, f, a), 0.0)
          << what << ", lanes " << s.gather_lanes << ": feature " << f << " axis " << a;
}

void expect_wall_spring_cleared(SystemSpec s, const char* what) {
  for (const int lanes : {0, 4}) {  // the default pass, and walls shared out over lanes
    s.gather_lanes = lanes;
    expect_wall_spring_cleared_one(s, what);
  }
}

TEST(TangentialSprings, WallSpringDeletedWhenTheContactOpens) {
  const double d = 0.01, r = 0.5 * d;
  SystemSpec s = empty_system(0.9, 0.5);
  s.timestep = 1e-6;
  s.domain.min = {-0.1, -0.1, -0.1};
  s.domain.max = {0.1, 0.1, 0.1};
  s.walls = {testing::plane({0, 0, 0}, {0, 0, 1})};
  s.grains = {grain(1, d, {0, 0, r + 1e-5}, {0.3, 0.1, -0.5})};
  expect_wall_spring_cleared(s, "bounce off a plane");
  s.walls = {testing::floor_with_hole({0.05, 0, 0}, HoleShape::circle, 0.03)};
  expect_wall_spring_cleared(s, "bounce off a floor with a hole, beside the hole");

  WallSpec plate;
  plate.type = WallType::rectangle;
  plate.name = "plate";
  plate.point = {0, 0, 0};
  plate.normal = {0, 0, 1};
  plate.axis_u = {1, 0, 0};
  plate.half_u = plate.half_v = 0.02;
  s.walls = {plate};
  s.gravity = {0, 0, -9.81};
  // Resting on the plate (Hertz depth under its weight is ~1e-6 m) and sliding off its edge.
  s.grains = {grain(1, d, {0.012, 0, r - 5e-7}, {1.0, 0, 0})};
  expect_wall_spring_cleared(s, "slide off a rectangle's edge");
}

}  // namespace
}  // namespace silodem
