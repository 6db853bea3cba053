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

}  // namespace
}  // namespace silodem
