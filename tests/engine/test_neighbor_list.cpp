// The half Verlet list against a brute-force all-pairs search.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <set>

#include "helpers.hpp"
#include "precision.hpp"

namespace silodem {
namespace {

using Pair = std::pair<std::int64_t, std::int64_t>;

std::set<Pair> listed_pairs(const Engine& e) {
  const NeighborList& l = e.neighbor_list();
  auto off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), l.offsets);
  auto part = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), l.partners);
  auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), e.particles().id);
  std::set<Pair> s;
  for (int i = 0; i < e.grain_count(); ++i)
    for (int k = off(i); k < off(i + 1); ++k) {
      const Pair p{std::min(id(i), id(part(k))), std::max(id(i), id(part(k)))};
      EXPECT_TRUE(s.insert(p).second) << "pair listed twice: " << p.first << "-" << p.second;
    }
  return s;
}

// Pairs closer than r_i + r_j + extra, by brute force with the minimum image.
std::set<Pair> brute_force(const GrainSnapshot& g, const DomainSpec& d, double extra) {
  std::set<Pair> s;
  const size_t n = g.id.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) {
      double r2 = 0;
      for (int a = 0; a < 3; ++a) {
        double dx = g.position[i][a] - g.position[j][a];
        if (d.periodic[a]) {
          const double L = d.max[a] - d.min[a];
          dx -= L * std::nearbyint(dx / L);
        }
        r2 += dx * dx;
      }
      const double c = g.radius[i] + g.radius[j] + extra;
      if (r2 < c * c) s.insert({std::min(g.id[i], g.id[j]), std::max(g.id[i], g.id[j])});
    }
  return s;
}

struct Case {
  std::array<bool, 3> periodic;
  double d_min, d_max;
  const char* name;
};

void PrintTo(const Case& c, std::ostream* os) {
  *os << c.name;
}

class NeighborListVsBruteForce : public ::testing::TestWithParam<Case> {};

TEST_P(NeighborListVsBruteForce, RandomPackings) {
  const Case c = GetParam();
  for (unsigned seed : {1u, 2u, 3u}) {
    SystemSpec s = testing::empty_system();
    s.domain.min = {-0.06, -0.05, -0.04};
    s.domain.max = {0.06, 0.05, 0.04};
    s.domain.periodic = c.periodic;
    s.grains = testing::random_gas(400, c.d_min, c.d_max, s.domain.min, s.domain.max, 0.0, seed,
                                   c.periodic);
    s.skin = 0.3 * c.d_max;  // a generous skin: many pairs in the list that do not touch
    Engine eng(s);
    const std::set<Pair> listed = listed_pairs(eng);
    const std::set<Pair> expected = brute_force(eng.snapshot(), s.domain, s.skin);
    EXPECT_GT(expected.size(), 300u);
    EXPECT_EQ(listed, expected) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Boundaries, NeighborListVsBruteForce,
    ::testing::Values(Case{{false, false, false}, 0.01, 0.01, "closed_monodisperse"},
                      Case{{true, true, true}, 0.01, 0.01, "periodic_monodisperse"},
                      Case{{false, true, false}, 0.006, 0.012, "periodic_y_polydisperse"},
                      Case{{true, true, true}, 0.006, 0.012, "periodic_polydisperse"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(NeighborList, NoContactIsEverMissedBetweenRebuilds) {
  // A hot gas in a periodic box: at every check, each touching pair must be in the list.
  SystemSpec s = testing::empty_system(0.9, 0.5);
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.1, 0.1, 0.1};
  s.domain.periodic = {true, true, true};
  s.grains =
      testing::random_gas(600, 0.008, 0.012, s.domain.min, s.domain.max, 1.0, 7, s.domain.periodic);
  s.skin = 0.001;
  s.timestep = 2e-6;
  Engine eng(s);
  const GrainSnapshot start = eng.snapshot();
  for (int k = 0; k < 100; ++k) {
    eng.advance(25);
    const std::set<Pair> listed = listed_pairs(eng);
    for (const Pair& p : brute_force(eng.snapshot(), s.domain, 0.0))
      ASSERT_TRUE(listed.count(p)) << "touching pair " << p.first << "-" << p.second
                                   << " missing at step " << eng.step_count();
  }
  EXPECT_GT(eng.rebuild_count(), 10);  // the skin criterion fired
  // After the gas has moved and grains have wrapped, a rebuild lists exactly the brute-force
  // pairs within the skin, as at the first build.
  const GrainSnapshot now = eng.snapshot();
  std::map<std::int64_t, Vec3d> was;
  for (size_t i = 0; i < start.id.size(); ++i) was[start.id[i]] = start.position[i];
  int wrapped = 0;
  for (size_t i = 0; i < now.id.size(); ++i)
    for (int a = 0; a < 3; ++a) wrapped += std::fabs(now.position[i][a] - was[now.id[i]][a]) > 0.05;
  EXPECT_GT(wrapped, 5) << "too few grains crossed a periodic boundary to test it";
  eng.rebuild();
  EXPECT_EQ(listed_pairs(eng), brute_force(eng.snapshot(), s.domain, s.skin));
}

// Two grains closing head-on from a gap of one diameter, ten times the skin: the fixed-interval
// policy (SystemSpec::rebuild_every) does what it says, including the contact it misses.
TEST(NeighborList, FixedIntervalRebuildsOnScheduleAndMissesWhatFormsBetween) {
  auto final_velocity = [](long rebuild_every, long* rebuilds) {
    SystemSpec s = testing::empty_system(0.9, 0.5);
    const double d = 0.01;
    s.grains = {testing::grain(1, d, {-d, 0, 0}, {1, 0, 0}),
                testing::grain(2, d, {d, 0, 0}, {-1, 0, 0})};
    s.rebuild_every = rebuild_every;
    Engine eng(s);  // 1e-6 s steps, skin 1 mm: the gap closes at step 5000
    eng.advance(10000);
    *rebuilds = eng.rebuild_count();
    return eng.snapshot().velocity[0][0];
  };
  long on_displacement = 0, every_100 = 0, never = 0;
  const double v_checked = final_velocity(0, &on_displacement);
  EXPECT_NEAR(v_checked, -0.9, 0.01);  // bounced with e = 0.9
  // Each grain moves 0.1 mm per 100 steps, well inside the 1 mm skin: nothing is missed.
  EXPECT_NEAR(final_velocity(100, &every_100), v_checked, roundoff(1e-12));
  EXPECT_EQ(every_100, 100);
  // One interval longer than the run: the pair was not in the first list and never enters.
  EXPECT_EQ(final_velocity(1000000, &never), 1.0);
  EXPECT_EQ(never, 0);
}

// On a fixed interval a grain moved by hand (a re-injection) is listed at the next step, also
// when the state is saved right after the move and the run goes on from it: the saved state
// carries the pending rebuild (the list is restored where it was built, before the move).
TEST(NeighborList, AResumeRightAfterAMoveOnAFixedIntervalListsTheMovedGrain) {
  SystemSpec s = testing::empty_system();
  s.domain.min = {0, 0, 0};
  s.domain.max = {1, 1, 1};
  s.skin = 0.002;
  s.rebuild_every = 10;
  s.grains = {testing::grain(0, 0.01, {0.2, 0.5, 0.5}), testing::grain(1, 0.01, {0.8, 0.5, 0.5})};
  Engine a(s);
  a.advance(3);
  GrainMove m;
  m.id = 0;
  m.position = {0.8 - 0.0099, 0.5, 0.5};  // 0.1 mm into grain 1
  a.relocate({m});
  Engine b(s, a.save_state());
  a.advance(1);
  b.advance(1);
  ASSERT_EQ(a.contacts().size(), 1u);
  EXPECT_EQ(b.contacts().size(), 1u);
  EXPECT_EQ(a.rebuild_count(), b.rebuild_count());
  const GrainSnapshot ga = a.snapshot(), gb = b.snapshot();
  for (size_t i = 0; i < ga.id.size(); ++i) {
    EXPECT_GT(std::fabs(ga.velocity[i][0]), 0) << "grain " << ga.id[i] << " felt no contact";
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(ga.velocity[i][c], gb.velocity[i][c]) << "grain " << ga.id[i];
  }
}

// 150 grains falling at 50 m/s^2 into an open box, with friction: they collide and compress
// against the walls, and the quarter-millimetre half skin is crossed every few steps.
SystemSpec falling_pile() {
  SystemSpec s = testing::empty_system(0.5, 0.5);
  s.gravity = {0, 0, -50};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.3};
  s.grains = testing::random_gas(150, 0.008, 0.012, {0, 0, 0}, {0.05, 0.05, 0.3}, 0.5, 4);
  s.walls = testing::open_box(0.05);
  s.timestep = 5e-6;
  s.skin = 0.0005;
  return s;
}

// The pile after 30 000 steps, advanced in six calls.
std::unique_ptr<Engine> fallen(const SystemSpec& s) {
  auto e = std::make_unique<Engine>(s);
  for (int k = 0; k < 6; ++k) e->advance(5000);
  return e;
}

// The host looks at the device's displacement watch every few steps (SystemSpec::
// list_check_max_interval), not every step. The list is rebuilt at the same steps as with a
// look at every step, so the trajectory is the same to the bit, in a pile that falls, collides
// and compresses against walls with friction.
TEST(NeighborList, LooksEveryFewStepsWithoutChangingTheTrajectory) {
  auto run = [](long max_interval) {
    SystemSpec s = falling_pile();
    s.list_check_max_interval = max_interval;
    return fallen(s);
  };
  const auto every = run(1), few = run(50);
  ASSERT_TRUE(testing::same_grains(every->snapshot(), few->snapshot()));
  EXPECT_GT(every->rebuild_count(), 50);
  EXPECT_EQ(few->rebuild_count(), every->rebuild_count());
  EXPECT_EQ(few->late_rebuild_count(), 0);
  EXPECT_EQ(every->look_count(), 30000);
  // Grains at a few m/s against a quarter-millimetre half skin at 5 us steps: a look-ahead of
  // five to ten steps at twice the top speed, longer as the pile slows.
  EXPECT_LT(few->look_count(), 30000 / 3);
}

// The skin decides how often the list is rebuilt and how many pairs it holds, never a force:
// listed pairs that do not touch add exact zeros, and a grain sums its contacts by partner id
// whatever the grid (cells are sized by the cutoff) and the order the sort left. So the skin is
// a pure cost knob: six times the skin, far fewer rebuilds, the same pile to the bit.
TEST(NeighborList, TheSkinChangesTheRebuildsButNotTheTrajectory) {
  auto run = [](double skin) {
    SystemSpec s = falling_pile();
    s.skin = skin;
    return fallen(s);
  };
  const auto thin = run(0.0005), thick = run(0.003);
  // Cells as wide as the cutoff: the two grids sort the grains differently.
  ASSERT_NE(thin->snapshot().id, thick->snapshot().id);
  ASSERT_TRUE(testing::same_grains(testing::by_id(thin->snapshot()),
                                   testing::by_id(thick->snapshot()), true));
  EXPECT_GT(thin->rebuild_count(), 50);
  EXPECT_LT(thick->rebuild_count(), thin->rebuild_count() / 2);
}

// Two grains at rest, overlapping by 2 % of their diameter: at the first look nothing moves,
// so the look-ahead is the longest allowed, and the contact drives them past half of a 1 um
// skin within it. The watch on the device sees the steps in between, and counts them.
TEST(NeighborList, TheWatchCountsALookAheadThatWasFooled) {
  auto late = [](long max_interval) {
    SystemSpec s = testing::empty_system(0.9, 0.5);
    const double d = 0.01;
    s.grains = {testing::grain(1, d, {-0.49 * d, 0, 0}), testing::grain(2, d, {0.49 * d, 0, 0})};
    s.skin = 1e-6;
    s.list_check_max_interval = max_interval;
    Engine eng(s);
    eng.advance(200);
    EXPECT_GT(eng.snapshot().velocity[1][0], 0.01);  // they did fly apart
    return eng.late_rebuild_count();
  };
  EXPECT_GT(late(50), 0);
  EXPECT_EQ(late(1), 0);  // a look at every step cannot be late
}

// The look-ahead is carried from one advance() to the next: calls between which the host only
// reads look exactly where one long call does, and end in the same state, bit for bit.
TEST(NeighborList, CallsWithOnlyReadsBetweenThemLookAsOneCallDoes) {
  const SystemSpec s = falling_pile();
  Engine whole(s), chunked(s);
  whole.advance(12000);
  long read_sum = 0;
  for (int k = 0; k < 1200; ++k) {
    chunked.advance(k % 2 == 0 ? 7 : 13);
    if (k % 100 == 0) read_sum += static_cast<long>(chunked.snapshot().id.size());
  }
  EXPECT_EQ(read_sum, 12 * 150);
  ASSERT_EQ(chunked.ensemble_step_count(), whole.ensemble_step_count());
  EXPECT_EQ(chunked.look_count(), whole.look_count());
  EXPECT_LT(whole.look_count(), 12000 / 3);  // the look-ahead did span several steps
  EXPECT_EQ(chunked.rebuild_count(), whole.rebuild_count());
  EXPECT_TRUE(testing::same_grains(whole.snapshot(), chunked.snapshot()));
}

// What moves grains, or changes how fast they may go, brings the next look to the next step.
TEST(NeighborList, MovesAndNewGravityBringTheNextLookForward) {
  SystemSpec s = testing::empty_system(0.9, 0.5);
  const double d = 0.01;
  s.grains = {testing::grain(1, d, {-d, 0, 0}), testing::grain(2, d, {d, 0, 0})};
  s.list_check_max_interval = 50;
  Engine eng(s);
  eng.advance(1);
  ASSERT_EQ(eng.look_count(), 1);  // the first step of an engine is looked at
  for (int k = 0; k < 10; ++k) eng.advance(1);
  EXPECT_EQ(eng.look_count(), 1);  // at rest: the look-ahead is the longest allowed
  eng.relocate({GrainMove{1, {-1.5 * d, 0, 0}, {0, 0, 0}}});
  eng.advance(1);
  EXPECT_EQ(eng.look_count(), 2);
  eng.set_gravity(0, {0, 0, -9.81});
  eng.advance(1);
  EXPECT_EQ(eng.look_count(), 3);
  eng.advance(1);
  EXPECT_EQ(eng.look_count(), 3);  // grains at rest under g: the next look is steps away
}

// The build keeps the first 16 partners of a grain from its counting walk and walks again for a
// grain with more: with a skin of 1.2 diameters, grains on both sides of that count, and both
// paths give the brute-force list.
TEST(NeighborList, GrainsWithMoreAndFewerPartnersThanTheBuildKeeps) {
  for (unsigned seed : {4u, 5u}) {
    SystemSpec s = testing::empty_system();
    s.domain.min = {-0.06, -0.05, -0.04};
    s.domain.max = {0.06, 0.05, 0.04};
    s.domain.periodic = {true, false, true};
    s.grains = testing::random_gas(400, 0.008, 0.01, s.domain.min, s.domain.max, 0.0, seed,
                                   s.domain.periodic);
    s.skin = 0.012;
    Engine eng(s);
    const std::set<Pair> listed = listed_pairs(eng);
    EXPECT_EQ(listed, brute_force(eng.snapshot(), s.domain, s.skin)) << "seed " << seed;
    std::map<std::int64_t, int> owned;  // a pair belongs to its smaller id
    for (const Pair& p : listed) ++owned[p.first];
    int above = 0, at_most = 0;
    for (const auto& [id, n] : owned) (n > NeighborList::kStaged ? above : at_most) += 1;
    EXPECT_GT(above, 10) << "seed " << seed;
    EXPECT_GT(at_most, 10) << "seed " << seed;
  }
}

TEST(NeighborList, GrowsBeyondItsFirstCapacity) {
  // Start dilute, then compress by gravity into a corner: the list must grow, not drop pairs.
  SystemSpec s = testing::empty_system(0.3, 0.5);
  s.gravity = {0, 0, -50};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.4};
  s.grains = testing::random_gas(200, 0.01, 0.01, {0, 0, 0.0}, {0.05, 0.05, 0.4}, 0.0, 9);
  s.walls = testing::open_box(0.05);
  s.timestep = 5e-6;
  Engine eng(s);
  const int cap0 = eng.neighbor_list().capacity();
  eng.advance(40000);
  EXPECT_GT(eng.neighbor_list().pairs, cap0);
  const std::set<Pair> listed = listed_pairs(eng);
  const std::set<Pair> touching = brute_force(eng.snapshot(), s.domain, 0.0);
  EXPECT_GT(touching.size(), 300u);
  for (const Pair& p : touching) EXPECT_TRUE(listed.count(p)) << p.first << "-" << p.second;
}

}  // namespace
}  // namespace silodem
