// Time scales against the independent figures of the LIGGGHTS reference decks
// (shared/peers/liggghts/README.md, "Time step" table).
#include <gtest/gtest.h>

#include <cmath>

#include "host/timestep.hpp"

namespace silodem {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(Timescales, RayleighTimeOfReferenceScenes) {
  EXPECT_NEAR(rayleigh_time(0.005, Material{1500, 1e8, 0.3, 0.9, 0.5}), 1.060e-4, 0.001 * 1.060e-4);
  EXPECT_NEAR(rayleigh_time(0.046, Material{2500, 1e8, 0.3, 0.9, 0.5}), 1.259e-3, 0.001 * 1.259e-3);
}

TEST(Timescales, HertzTimeOfReferenceScenes) {
  // The decks quote t_c = 2.87 (m*^2/(R* Y*^2 v))^(1/5); the exact constant is 2.868.
  const double y = 1e8 / (2 * (1 - 0.09));
  const double m2 = 1500 * kPi * 1e-6 / 6, m3 = 2500 * kPi * std::pow(0.092, 3) / 6;
  EXPECT_NEAR(hertz_contact_time(0.5 * m2, 0.0025, y, 3.571), 2.565e-4, 0.002 * 2.565e-4);
  EXPECT_NEAR(hertz_contact_time(0.5 * m3, 0.023, y, 10.85), 2.318e-3, 0.002 * 2.318e-3);
  // Grain-wall (walls of the same E): R* = R, m* = m.
  EXPECT_NEAR(hertz_contact_time(m2, 0.005, y, 3.571), 2.946e-4, 0.002 * 2.946e-4);
}

SystemSpec quasi2d_like() {
  SystemSpec s;
  s.domain.min = {0, 0, -0.05};
  s.domain.max = {0.402, 0.011, 0.65};
  s.gravity = {0, 0, -9.81};
  s.grain_material = {1500, 1e8, 0.3, 0.9, 0.5};
  s.wall_material = s.grain_material;
  GrainSpec g;
  g.diameter = 0.01;
  s.grains = {g};
  WallSpec w;
  s.walls = {w};
  return s;
}

TEST(TimestepPolicy, ReferenceStepIsAcceptedAndTooLargeIsRefused) {
  const SystemSpec s = quasi2d_like();
  EXPECT_NO_THROW(resolve_timestep(s, 1.25e-5, false));  // the LIGGGHTS deck's step
  try {
    resolve_timestep(s, 1e-4, false);
    FAIL() << "a step near the Rayleigh time was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("run.timestep"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("force_timestep"), std::string::npos);
  }
  const TimestepReport forced = resolve_timestep(s, 1e-4, true);
  EXPECT_TRUE(forced.forced);
  EXPECT_DOUBLE_EQ(forced.timestep, 1e-4);
}

// The scales written out: t_R of the deck's grain (its README: 1.060e-4 s), the grain-grain
// Hertz time at the free-fall speed over the 0.7 m domain, and the policy's fractions of them.
TEST(TimestepPolicy, AutoIsBelowTheLimit) {
  const TimestepReport r = resolve_timestep(quasi2d_like(), 0, false);
  const double t_r = 1.060e-4, v = std::sqrt(2 * 9.81 * 0.7);
  const double m_eff = 0.5 * 1500 * kPi * 1e-6 / 6, r_eff = 0.0025, e_star = 1e8 / (2 * (1 - 0.09));
  const double t_c = 2.868 * std::pow(m_eff * m_eff / (r_eff * e_star * e_star * v), 0.2);
  EXPECT_TRUE(r.automatic);
  EXPECT_NEAR(r.impact_speed, v, 1e-12 * v);
  EXPECT_NEAR(r.rayleigh_time, t_r, 0.001 * t_r);
  EXPECT_NEAR(r.hertz_time, t_c, 0.002 * t_c);
  EXPECT_NEAR(r.limit, std::min(0.2 * t_r, t_c / 10), 0.002 * r.limit);
  EXPECT_NEAR(r.timestep, std::min(0.1 * t_r, t_c / 20), 0.002 * r.timestep);
  EXPECT_LE(r.timestep, r.limit);
}

}  // namespace
}  // namespace silodem
