// Head-on impacts against Hertz theory: restitution and contact duration.
#include <gtest/gtest.h>

#include <cmath>

#include "helpers.hpp"
#include "host/timestep.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;

struct ImpactResult {
  double restitution;
  double duration;
};

// Grain a moves at v towards b (or a wall); returns the outgoing/incoming relative normal
// speed and the time spent in contact. Friction is on: a head-on impact must not use it.
ImpactResult grain_grain_impact(double e, double v, double dt) {
  SystemSpec s = empty_system(e, 0.5);
  const double d = 0.01;
  s.grains = {grain(1, d, {-0.5 * d - 1e-4, 0, 0}, {0.5 * v, 0, 0}),
              grain(2, d, {0.5 * d + 1e-4, 0, 0}, {-0.5 * v, 0, 0})};
  s.timestep = dt;
  Engine eng(s);
  double contact_time = 0;
  bool touched = false;
  for (int k = 0; k < 10000000; ++k) {
    eng.advance(1);
    const GrainSnapshot g = eng.snapshot();
    const double gap = std::fabs(g.position[1][0] - g.position[0][0]) - d;
    if (gap < 0) {
      contact_time += dt;
      touched = true;
    } else if (touched) {
      const double vrel = std::fabs(g.velocity[1][0] - g.velocity[0][0]);
      return {vrel / v, contact_time};
    }
  }
  ADD_FAILURE() << "impact never ended";
  return {0, 0};
}

ImpactResult grain_wall_impact(double e, double v, double dt, const Material* wall = nullptr) {
  SystemSpec s = empty_system(e, 0.5);
  if (wall) s.wall_material = *wall;
  const double d = 0.01;
  s.grains = {grain(1, d, {0, 0, 0.5 * d + 1e-4}, {0, 0, -v})};
  s.walls = {testing::plane({0, 0, 0}, {0, 0, 1})};
  s.timestep = dt;
  Engine eng(s);
  double contact_time = 0;
  bool touched = false;
  for (int k = 0; k < 10000000; ++k) {
    eng.advance(1);
    const GrainSnapshot g = eng.snapshot();
    if (g.position[0][2] < 0.5 * d) {
      contact_time += dt;
      touched = true;
    } else if (touched) {
      return {g.velocity[0][2] / v, contact_time};
    }
  }
  ADD_FAILURE() << "impact never ended";
  return {0, 0};
}

const Material kGrain{1500.0, 1e8, 0.3, 0.9, 0.5};
const double kD = 0.01, kV = 1.0;

double grain_grain_tc() {
  const double m = testing::mass_of(kD, kGrain);
  return hertz_contact_time(0.5 * m, 0.25 * kD, grain_grain_constants(kGrain).e_star, kV);
}
double grain_wall_tc() {
  const double m = testing::mass_of(kD, kGrain);
  return hertz_contact_time(m, 0.5 * kD, grain_wall_constants(kGrain, kGrain).e_star, kV);
}

class Restitution : public ::testing::TestWithParam<double> {};

// Tolerances are issue 2's: e within 1 %, the contact time within 2 % of Hertz for e -> 1.
// At a thousandth of the contact time per step, the integration error is far below either.
TEST_P(Restitution, GrainGrainHeadOn) {
  const double e = GetParam();
  const ImpactResult r = grain_grain_impact(e, kV, grain_grain_tc() / 1000);
  EXPECT_NEAR(r.restitution, e, 0.01 * e);
}

TEST_P(Restitution, GrainWallHeadOn) {
  const double e = GetParam();
  const ImpactResult r = grain_wall_impact(e, kV, grain_wall_tc() / 1000);
  EXPECT_NEAR(r.restitution, e, 0.01 * e);
}

INSTANTIATE_TEST_SUITE_P(SetValues, Restitution, ::testing::Values(0.3, 0.6, 0.9),
                         [](const auto& info) {
                           return "e" +
                                  std::to_string(static_cast<int>(std::lround(info.param * 10)));
                         });

TEST(ContactDuration, GrainGrainElasticMatchesHertz) {
  const double tc = grain_grain_tc();
  const ImpactResult r = grain_grain_impact(1.0, kV, tc / 1000);
  EXPECT_NEAR(r.restitution, 1.0, 0.01);
  EXPECT_NEAR(r.duration, tc, 0.02 * tc);
}

TEST(ContactDuration, GrainWallElasticMatchesHertz) {
  const double tc = grain_wall_tc();
  const ImpactResult r = grain_wall_impact(1.0, kV, tc / 1000);
  EXPECT_NEAR(r.restitution, 1.0, 0.01);
  EXPECT_NEAR(r.duration, tc, 0.02 * tc);
}

// A wall of another material (stiffer, other Poisson ratio and restitution): the contact's
// E* combines both (SPEC §2, written out here), its restitution is the wall material's.
TEST(ContactDuration, GrainOnAWallOfAnotherMaterial) {
  Material wall{7800.0, 5e8, 0.2, 1.0, 0.2};
  const double e_star = 1.0 / ((1 - 0.3 * 0.3) / kGrain.youngs_modulus + (1 - 0.2 * 0.2) / 5e8);
  const double m = testing::mass_of(kD, kGrain);
  const double tc = hertz_contact_time(m, 0.5 * kD, e_star, kV);
  const ImpactResult elastic = grain_wall_impact(0.9, kV, tc / 1000, &wall);
  EXPECT_NEAR(elastic.restitution, 1.0, 0.01);
  EXPECT_NEAR(elastic.duration, tc, 0.02 * tc);
  wall.restitution = 0.5;
  const ImpactResult damped = grain_wall_impact(0.9, kV, tc / 1000, &wall);
  EXPECT_NEAR(damped.restitution, 0.5, 0.005);
}

TEST(ContactDuration, RestitutionDoesNotDependOnImpactSpeed) {
  // A property of this damping law (force ~ overlap^{1/4} damping): e is speed independent.
  const double tc = grain_grain_tc();
  const ImpactResult slow = grain_grain_impact(0.6, 0.1, tc / 1000);
  const ImpactResult fast = grain_grain_impact(0.6, 3.0, tc / 2000);
  EXPECT_NEAR(slow.restitution, 0.6, 0.006);
  EXPECT_NEAR(fast.restitution, 0.6, 0.006);
}

}  // namespace
}  // namespace silodem
