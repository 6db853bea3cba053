// The blow-up watch (Engine::check_health): each trigger fires, names the step and the grains,
// and says what to change; a healthy run never trips it.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <limits>

#include "host/timestep.hpp"
#include "tests/engine/helpers.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Runs until the watch fires; fails the test if it never does.
BlowUpError expect_blow_up(Engine& eng, long steps) {
  try {
    eng.advance(steps);
  } catch (const BlowUpError& e) {
    return e;
  }
  ADD_FAILURE() << "no blow-up reported in " << steps << " steps";
  return BlowUpError("none", BlowUpCause::non_finite, -1, 0, {});
}

TEST(BlowUpWatch, NonFiniteStateIsNamedAtTheNextCheck) {
  SystemSpec s = empty_system();
  s.grains = {grain(3, 0.01, {-0.2, 0, 0}), grain(7, 0.01, {0.2, 0, 0}),
              grain(9, 0.01, {0, 0.2, 0})};
  s.stability.check_every = 10;
  Engine eng(s);
  eng.advance(25);  // healthy so far
  eng.relocate({{7, {0.2, 0, 0}, {std::nan(""), 0, 0}}});
  const BlowUpError e = expect_blow_up(eng, 100);
  EXPECT_EQ(e.cause, BlowUpCause::non_finite);
  EXPECT_EQ(e.step, 30);  // the first check after the NaN appeared
  ASSERT_EQ(e.ids.size(), 1u);
  EXPECT_EQ(e.ids[0], 7);
  const std::string m = e.what();
  EXPECT_NE(m.find("step 30"), std::string::npos) << m;
  EXPECT_NE(m.find("grain id 7"), std::string::npos) << m;
  EXPECT_NE(m.find("smaller [run] timestep"), std::string::npos) << m;
}

// Two grains meet head on at relative speed v with step dt.
Engine head_on(double v, double dt, double max_overlap) {
  SystemSpec s = empty_system(0.9, 0.5);
  const double d = 0.01;
  s.grains = {grain(11, d, {-0.5 * d - 1e-5, 0, 0}, {0.5 * v, 0, 0}),
              grain(12, d, {0.5 * d + 1e-5, 0, 0}, {-0.5 * v, 0, 0})};
  s.timestep = dt;
  s.stability.check_every = 1;
  s.stability.max_overlap = max_overlap;
  s.stability.energy_jump = kInf;
  return Engine(s);
}

TEST(BlowUpWatch, OverlapDeeperThanAllowedNamesThePair) {
  // 5 m/s into grains of E = 1e8 (Hertz: deepest overlap 0.08 of the radius, contact time
  // 2.4e-4 s) with a step of 4e-4 s: the first step after touching drives them 2 mm (0.4 of
  // the radius) into each other, past max_overlap = 0.2.
  Engine eng = head_on(5.0, 4e-4, 0.2);
  const BlowUpError e = expect_blow_up(eng, 10);
  EXPECT_EQ(e.cause, BlowUpCause::overlap);
  ASSERT_EQ(e.ids.size(), 2u);
  EXPECT_EQ(std::min(e.ids[0], e.ids[1]), 11);
  EXPECT_EQ(std::max(e.ids[0], e.ids[1]), 12);
  EXPECT_NE(std::string(e.what()).find("max_overlap"), std::string::npos);
}

TEST(BlowUpWatch, TheSameImpactAtASafeStepNeverTripsIt) {
  Engine eng = head_on(5.0, 1e-5, 0.2);
  EXPECT_NO_THROW(eng.advance(100));
}

// A pile settled at a safe step, then continued at `factor` times that step.
Engine pile_at(double factor, const StabilitySpec& watch, long list_check_max_interval = 50) {
  SystemSpec s = empty_system(0.5, 0.5);
  s.gravity = {0, 0, -9.81};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.2};
  s.grains = testing::random_gas(150, 0.01, 0.01, {0, 0, 0}, {0.05, 0.05, 0.2}, 0.0, 3);
  s.walls = testing::open_box(0.05);
  s.skin = 0.002;
  s.timestep = 1e-5;
  Engine settled(s);
  settled.advance(60000);
  s.timestep *= factor;
  s.stability = watch;
  s.list_check_max_interval = list_check_max_interval;
  return Engine(s, settled.save_state());
}

TEST(BlowUpWatch, EnergyJumpOfAnUnstableStepIsCaught) {
  // Twice the Rayleigh time: the pile rings up by orders of magnitude within tens of steps
  // (measured: 6e-5 J to 60 J in 10 steps). Overlaps are not watched here, so the energy
  // trigger must catch it.
  StabilitySpec w;
  w.check_every = 10;
  w.max_overlap = kInf;
  Engine eng = pile_at(20.0, w);
  const BlowUpError e = expect_blow_up(eng, 2000);
  EXPECT_EQ(e.cause, BlowUpCause::energy_jump);
  // The five fastest grains of the state the check saw (the engine stops there), fastest first.
  const GrainSnapshot g = eng.snapshot();
  std::vector<std::pair<double, std::int64_t>> by_speed;
  for (size_t i = 0; i < g.id.size(); ++i) {
    const auto& v = g.velocity[i];
    by_speed.push_back({-(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), g.id[i]});
  }
  std::sort(by_speed.begin(), by_speed.end());
  ASSERT_EQ(e.ids.size(), 5u);
  for (size_t k = 0; k < 5; ++k) EXPECT_EQ(e.ids[k], by_speed[k].second) << "rank " << k;
  EXPECT_LT(e.step - 60000, 100);
  EXPECT_NE(std::string(e.what()).find("Rayleigh time"), std::string::npos);
}

TEST(BlowUpWatch, GrainsThrownOutOfTheBoxAreReportedAsTheBlowUp) {
  // Three times the Rayleigh time: grains pass the walls before the first check. The domain
  // check must name the blow-up (and its fix), not suggest a bigger box.
  // The deep-contact watch reports at the host's next look at the drift watch: with a look at
  // every step within 20 steps of the change, otherwise within one look interval more (the
  // pile is at rest at the first look, so that interval is the longest, 50 steps).
  for (const long every : {1L, 50L}) {
    Engine eng = pile_at(30.0, StabilitySpec{}, every);
    const BlowUpError e = expect_blow_up(eng, 2000);
    EXPECT_LT(e.step - 60000, 20 + (every > 1 ? every : 0))
        << "looks at most " << every << " apart";
    EXPECT_NE(std::string(e.what()).find("smaller [run] timestep"), std::string::npos) << e.what();
  }
}

TEST(BlowUpWatch, AHealthyPileAtTheSafeStepNeverTripsIt) {
  Engine eng = pile_at(1.0, StabilitySpec{});
  EXPECT_NO_THROW(eng.advance(20000));
}

// The deep-contact flag names grains by their index, which a re-sort changes. A wall contact
// flagged by a grain after grain 0 in the fused gather-and-drift pass is not in that pass's
// drift watch; a look at the next step that rebuilds (and re-sorts) must report it first, by
// the grain that made it. Grain 5 runs at 5 m/s into a plate while crossing into the cell of
// grain 1 (a re-sort); a look at every step, a skin of 0.1 um (a rebuild at every look), and
// filler grains far away so that the three grains are one thread's, in this order.
TEST(BlowUpWatch, ADeepWallContactIsNamedByTheGrainThatMadeItAcrossARebuild) {
  for (int k = 0; k < 12; ++k) {
    SystemSpec s = empty_system(0.9, 0.0);
    s.domain.min = {0, 0, 0};
    s.domain.max = {1, 1, 1};
    s.timestep = 1e-5;
    s.skin = 1e-7;
    s.max_grain_diameter = 0.099;  // cells 0.1 m wide
    s.list_check_max_interval = 1;
    s.stability.max_overlap = 0.05;
    s.stability.check_every = 1000000;
    WallSpec plate;
    plate.type = WallType::rectangle;
    plate.name = "plate";
    plate.point = {0.2 + 0.005 * 0.95 - k * 5e-6, 0.5, 0.5};
    plate.normal = {1, 0, 0};
    plate.axis_u = {0, 1, 0};
    plate.half_u = 0.01;
    plate.half_v = 0.01;
    s.walls = {plate};
    s.grains = {grain(0, 0.01, {0.05, 0.5, 0.5}), grain(1, 0.01, {0.25, 0.55, 0.5}),
                grain(5, 0.01, {0.15, 0.5, 0.5}, {5, 0, 0})};
    for (int f = 0; f < 40; ++f)
      s.grains.push_back(grain(100 + f, 0.01, {0.9, 0.02 + 0.024 * f, 0.9}));
    Engine eng(s);
    const BlowUpError e = expect_blow_up(eng, 3000);
    EXPECT_EQ(e.cause, BlowUpCause::overlap) << e.what();
    ASSERT_EQ(e.ids.size(), 1u) << e.what();
    EXPECT_EQ(e.ids[0], 5) << "placement " << k << ": " << e.what();
  }
}

// A deep contact flagged by the last force pass of an ensemble is reported before grains added
// to another replica move the grains' indices: the replica and the pair that made it.
TEST(BlowUpWatch, ADeepContactFlaggedBeforeGrainsAreAddedNamesItsReplica) {
  auto spec = [] {
    SystemSpec s = empty_system();
    s.domain.min = {0, 0, 0};
    s.domain.max = {1, 1, 1};
    s.skin = 0.002;
    s.max_grain_diameter = 0.01;
    s.stability.max_overlap = 0.02;  // of the radius
    s.stability.check_every = 1000000;
    s.overlap_tolerance = 0.05;  // of the diameter: the start is accepted
    return s;
  };
  SystemSpec a = spec(), b = spec();
  for (int k = 0; k < 5; ++k) a.grains.push_back(grain(k, 0.01, {0.1 + 0.05 * k, 0.5, 0.5}));
  // 0.05 of the radius deep, past max_overlap.
  b.grains = {grain(0, 0.01, {0.5, 0.5, 0.5}), grain(1, 0.01, {0.5 + 0.01 - 0.00025, 0.5, 0.5})};
  Engine eng(std::vector<SystemSpec>{a, b});
  std::vector<GrainSpec> more;
  for (int k = 0; k < 3; ++k) more.push_back(grain(100 + k, 0.01, {0.1 + 0.05 * k, 0.2, 0.2}));
  eng.add_grains(0, more);
  try {
    eng.advance(1);
    ADD_FAILURE() << "the deep contact was not reported";
  } catch (const ReplicaBlowUps& x) {
    ASSERT_EQ(x.failures.size(), 1u);
    EXPECT_EQ(x.failures[0].replica, 1) << x.failures[0].message;
    EXPECT_NE(x.failures[0].message.find("grains 0 and 1"), std::string::npos)
        << x.failures[0].message;
  }
  EXPECT_EQ(eng.snapshot(0).id.size(), 8u);  // replica 0 took its grains and goes on
}

// add_grains checks the engine's grains as they are (a grain already outside the box is the
// blow-up it always was) and the new ones before it changes anything.
TEST(BlowUpWatch, GrainsAddedBesideAGrainOutsideTheBoxOrOutsideThemselvesAreNamed) {
  SystemSpec s = empty_system();
  s.domain.min = {0, 0, 0};
  s.domain.max = {1, 1, 1};
  s.skin = 0.002;
  s.max_grain_diameter = 0.01;
  for (int k = 0; k < 3; ++k) s.grains.push_back(grain(k, 0.01, {0.1 + 0.05 * k, 0.5, 0.5}));
  std::vector<GrainSpec> more;
  for (int k = 0; k < 200; ++k)
    more.push_back(grain(100 + k, 0.01, {0.02 + 0.012 * (k % 80), 0.02 + 0.012 * (k / 80), 0.2}));
  {
    Engine eng(s);
    GrainMove m;
    m.id = 0;
    m.position = {1.5, 0.5, 0.5};
    eng.relocate({m});
    try {
      eng.add_grains(more);
      ADD_FAILURE() << "a grain outside the box was not reported";
    } catch (const SimulationError& e) {
      EXPECT_NE(std::string(e.what()).find("outside the domain"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("grain id 0 at x = 1.5"), std::string::npos) << e.what();
    }
  }
  for (const Vec3d x : {Vec3d{0.5, 1.2, 0.5}, Vec3d{0.5, std::nan(""), 0.5}}) {
    Engine eng(s);
    std::vector<GrainSpec> bad = more;
    bad[7].position = x;
    try {
      eng.add_grains(bad);
      ADD_FAILURE() << "a new grain at y = " << x[1] << " was taken";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("grain 107 to be added at y"), std::string::npos)
          << e.what();
    }
    EXPECT_EQ(eng.snapshot().id.size(), 3u);  // nothing changed
    eng.advance(10);
    eng.add_grains(more);  // and the engine still takes good grains
    EXPECT_EQ(eng.snapshot().id.size(), 203u);
  }
}

}  // namespace
}  // namespace silodem
