// Stress cases at the edges of the 3D silo's parameter ranges (SPEC §3): head-on impacts at
// the free-fall speed through the silo height and at ten times that, and a pile under 100 g.
// Hertz theory says beforehand how deep each impact goes. One shallower than the blow-up
// watch's limit must come out right at the automatic step; one well beyond it would drive
// grains through each other and must be stopped by the watch, never run on silently.
#include <gtest/gtest.h>

#include <cmath>

#include "host/timestep.hpp"
#include "tests/engine/helpers.hpp"

namespace silodem {
namespace {

using testing::grain;

struct Extreme {
  double youngs_modulus, gravity, density;
  const char* name;
};

void PrintTo(const Extreme& x, std::ostream* os) {
  *os << x.name;
}

constexpr double kD = 0.092;           // 3D silo grain, m
constexpr double kHeight = 65.2 * kD;  // silo height

class ExtremeImpacts : public ::testing::TestWithParam<Extreme> {};

TEST_P(ExtremeImpacts, WithinHertzAccurateBeyondItStopped) {
  const Extreme x = GetParam();
  for (double factor : {1.0, 10.0}) {
    const double v = factor * std::sqrt(2 * x.gravity * kHeight);
    SystemSpec s = testing::empty_system(0.9, 0.5);
    s.grain_material.youngs_modulus = x.youngs_modulus;
    s.grain_material.density = x.density;
    s.wall_material = s.grain_material;
    s.domain.min = {-10 * kD, -10 * kD, -10 * kD};
    s.domain.max = {10 * kD, 10 * kD, 10 * kD};
    const double gap = 1e-3 * kD;
    s.grains = {grain(1, kD, {0, 0, -0.5 * kD - gap}, {0, 0, 0.5 * v}),
                grain(2, kD, {0, 0, 0.5 * kD + gap}, {0, 0, -0.5 * v})};
    const TimestepReport ts = resolve_timestep(s, 0, false);
    s.timestep = ts.timestep;
    const double m = x.density * M_PI * kD * kD * kD / 6;
    const double e_star = grain_grain_constants(s.grain_material).e_star;
    const double depth = hertz_max_overlap(0.5 * m, 0.25 * kD, e_star, v) / (0.5 * kD);
    Engine eng(s);
    const long steps = static_cast<long>(4 * ts.hertz_time / ts.timestep) + 100;
    // The watch stops a pair deeper than stability.max_overlap radii; the undamped Hertz
    // depth overestimates the damped one, so between it and 1.5 times the limit either
    // outcome is allowed. Below the limit the run must go on and give the set restitution:
    // Hertz's law with this damping has a restitution independent of the impact speed, so
    // the engine owes e however deep the overlap, realistic for grains or not.
    const bool must_run = depth < 0.9 * s.stability.max_overlap;
    const bool must_stop = depth > 1.5 * s.stability.max_overlap;
    try {
      eng.advance(steps);
      EXPECT_FALSE(must_stop) << "an impact " << depth << " radii deep ran on at " << factor << "x";
      const GrainSnapshot g = eng.snapshot();
      const double out = g.velocity[1][2] - g.velocity[0][2];
      // 1 %: the automatic step is at most t_c / 20 at the fastest grain's speed (t_c / 17
      // at this pair's closing speed, twice that), where velocity Verlet's error in e is of
      // order (dt / t_c)^2, a few tenths of a per cent.
      EXPECT_NEAR(out / v, 0.9, 0.01 * 0.9) << factor << "x free fall, depth " << depth;
    } catch (const BlowUpError& e) {
      EXPECT_FALSE(must_run) << "stopped at depth " << depth << ", " << factor << "x: " << e.what();
      EXPECT_EQ(e.cause, BlowUpCause::overlap) << e.what();
      EXPECT_EQ(e.ids.size(), 2u);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(SiloRanges, ExtremeImpacts,
                         ::testing::Values(Extreme{1e7, 271, 1000, "soft_fast_light"},
                                           Extreme{1e7, 271, 4000, "soft_fast_heavy"},
                                           Extreme{1e9, 1.3, 1000, "stiff_slow_light"},
                                           Extreme{1e9, 1.3, 4000, "stiff_slow_heavy"},
                                           Extreme{1e8, 9.81, 4000, "reference_heavy"}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(ExtremePile, HundredTimesGravityStaysWithinHertz) {
  // 150 grains settled under 981 m/s^2 at the automatic step: no blow-up, no contact deeper
  // than the Hertz overlap that the whole pile's weight would cause on one contact, and the
  // walls carrying the pile's weight.
  SystemSpec s = testing::empty_system(0.5, 0.5);
  const double d = 0.01, g = 981;
  s.gravity = {0, 0, -g};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.2};
  s.grains = testing::random_gas(150, d, d, {0, 0, 0}, {0.05, 0.05, 0.2}, 0.0, 3);
  s.walls = testing::open_box(0.05);
  s.skin = 0.002;
  const TimestepReport ts = resolve_timestep(s, 0, false);
  s.timestep = ts.timestep;
  Engine eng(s);
  ASSERT_NO_THROW(eng.advance(static_cast<long>(0.1 / s.timestep)));
  const double m = testing::mass_of(d, s.grain_material);
  const double weight = 150 * m * g;
  const double e_star = grain_wall_constants(s.grain_material, s.wall_material).e_star;
  // F = 4/3 E* sqrt(R) delta^3/2 for a grain on a wall (R* = r): the deepest possible contact.
  const double bound = std::pow(3 * weight / (4 * e_star * std::sqrt(0.5 * d)), 2.0 / 3.0);
  double deepest = 0, carried = 0;
  for (const ContactRecord& c : eng.contacts()) {
    deepest = std::max(deepest, c.overlap);
    if (c.id_b < 0) carried += c.normal_force[2] + c.tangential_force[2];
  }
  EXPECT_GT(deepest, 0);
  EXPECT_LT(deepest, bound) << "bound " << bound;
  EXPECT_LT(eng.kinetic_energy(), 1e-3 * weight * d) << "not settled";
  // At rest the walls carry the whole weight: the pair forces cancel in the pile's balance.
  // 1e-3, the share of W d the settle test above leaves in kinetic energy; a wall force law
  // or sum that is wrong (a lost feature, a sign, a missing tangential part) is off by order
  // one, and the deepest-contact bound alone would pass a stiffness 28x too low.
  EXPECT_NEAR(carried / weight, 1.0, 1e-3);
}

}  // namespace
}  // namespace silodem
