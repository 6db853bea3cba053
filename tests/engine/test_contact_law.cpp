// The contact law on its own (host-callable device struct), against closed-form values.
#include <gtest/gtest.h>

#include "precision.hpp"

#include <cmath>

#include "helpers.hpp"
#include "kernels/contact_law.hpp"

namespace silodem {
namespace {

ContactConstants constants(double mu = 0.5, double e = 0.9) {
  return grain_grain_constants(Material{1500.0, 1e8, 0.3, e, mu});
}

TEST(ContactLaw, StaticNormalForceIsHertz) {
  const ContactConstants c = constants();
  const HertzMindlin<true> law(c);
  const double r_eff = 0.0025, m_eff = 3e-4, overlap = 2e-6;
  Vec3 spring{0, 0, 0};
  const ContactForce f = law(overlap, {0, 0, 1}, {0, 0, 0}, r_eff, m_eff, spring, 1e-6);
  const double hertz = 4.0 / 3.0 * c.e_star * std::sqrt(r_eff) * std::pow(overlap, 1.5);
  EXPECT_NEAR(f.normal.z, hertz, roundoff(1e-12 * hertz));
  EXPECT_EQ(f.normal.x, 0.0);
  EXPECT_EQ(f.tangential.x, 0.0);
  // E* and G* of identical grains, SPEC §2: E* = E / (2 (1 - nu^2)), G* = E / (4 (2 - nu)(1 + nu)).
  EXPECT_NEAR(c.e_star, 1e8 / (2 * (1 - 0.09)), roundoff(1e-6));
  EXPECT_NEAR(c.g_star, 1e8 / (4 * 1.7 * 1.3), roundoff(1e-6));
  EXPECT_NEAR(c.beta, std::log(0.9) / std::sqrt(std::pow(std::log(0.9), 2) + M_PI * M_PI),
              roundoff(1e-15));
}

TEST(ContactLaw, NormalDampingMatchesSpec) {
  const ContactConstants c = constants();
  const HertzMindlin<false> law(c);
  const double r_eff = 0.0025, m_eff = 3e-4, overlap = 2e-6, vn = -0.3;
  Vec3 spring{0, 0, 0};
  const ContactForce f = law(overlap, {1, 0, 0}, {vn, 0, 0}, r_eff, m_eff, spring, 0.0);
  const double sn = 2 * c.e_star * std::sqrt(r_eff * overlap);
  const double gn = -2 * std::sqrt(5.0 / 6.0) * c.beta * std::sqrt(sn * m_eff);
  const double kn = 4.0 / 3.0 * c.e_star * std::sqrt(r_eff * overlap);
  EXPECT_NEAR(f.normal.x, kn * overlap - gn * vn, roundoff(1e-12 * std::fabs(kn * overlap)));
}

TEST(ContactLaw, SpringFollowsTheRotatingContactFrame) {
  // The contact normal turns by 90 degrees in 2000 small steps with no tangential slip: the
  // spring must keep its length, stay in the tangent plane and turn with the frame.
  const HertzMindlin<true> law(constants(1e6));  // friction large: never sliding
  const double s0 = 1e-7;
  Vec3 spring{0, s0, 0};  // normal starts along x, spring along y; rotation about z
  const int steps = 2000;
  for (int k = 1; k <= steps; ++k) {
    const double th = 0.5 * M_PI * k / steps;
    const Vec3 n{std::cos(th), std::sin(th), 0};
    law(1e-6, n, {0, 0, 0}, 0.0025, 3e-4, spring, 1e-6);
    EXPECT_NEAR(dot(spring, n), 0.0, roundoff(1e-20));
  }
  EXPECT_NEAR(norm(spring), s0, roundoff(1e-12 * s0));
  // Rotated with the frame: y -> -x.
  EXPECT_NEAR(spring.x, -s0, roundoff(1e-9 * s0));
  EXPECT_NEAR(spring.y, 0.0, roundoff(1e-9 * s0));
}

TEST(ContactLaw, SpringKeepsItsLengthAtAnyTilt) {
  // A spring tilted out of the tangent plane by theta (x = sin^2 theta from 1e-12 to 0.9) is
  // brought back into the plane with its length, to a few units of round-off.
  const HertzMindlin<true> law(constants(1e6));
  const double s0 = 1e-7;
  for (const double x : {1e-12, 1e-8, 1e-6, 0.999e-4, 1.001e-4, 1e-3, 0.1, 0.5, 0.9}) {
    const double th = std::asin(std::sqrt(x));
    Vec3 spring{s0 * std::sin(th), s0 * std::cos(th), 0};
    law(1e-6, {1, 0, 0}, {0, 0, 0}, 0.0025, 3e-4, spring, 0.0);
    EXPECT_NEAR(norm(spring), s0, roundoff(4e-16 * s0 / std::cos(th))) << "x = " << x;
    EXPECT_NEAR(spring.y, s0, roundoff(4e-16 * s0 / std::cos(th))) << "x = " << x;
    EXPECT_NEAR(spring.x, 0.0, roundoff(2e-16 * s0)) << "x = " << x;
  }
}

TEST(ContactLaw, SpringFollowsLargeTurnsOfTheFrame) {
  // The quarter turn of SpringFollowsTheRotatingContactFrame in 10 steps of 9 degrees each.
  const HertzMindlin<true> law(constants(1e6));
  const double s0 = 1e-7;
  Vec3 spring{0, s0, 0};
  for (int k = 1; k <= 10; ++k) {
    const double th = 0.5 * M_PI * k / 10;
    law(1e-6, {std::cos(th), std::sin(th), 0}, {0, 0, 0}, 0.0025, 3e-4, spring, 1e-6);
  }
  EXPECT_NEAR(norm(spring), s0, roundoff(1e-14 * s0));
  EXPECT_NEAR(spring.x, -s0, roundoff(1e-14 * s0));
  EXPECT_NEAR(spring.y, 0.0, roundoff(1e-14 * s0));
}

TEST(ContactLaw, CoulombLimitCapsForceAndSpring) {
  const double mu = 0.5;
  const ContactConstants c = constants(mu);
  const HertzMindlin<true> law(c);
  const double r_eff = 0.0025, m_eff = 3e-4, overlap = 2e-6;
  Vec3 spring{1e-4, 0, 0};  // far beyond the sticking range
  const ContactForce f = law(overlap, {0, 0, 1}, {0.01, 0, 0}, r_eff, m_eff, spring, 1e-6);
  const double fn = norm(f.normal);
  EXPECT_NEAR(norm(f.tangential), mu * fn, roundoff(1e-12 * fn));
  EXPECT_LT(f.tangential.x, 0.0);  // opposes the displacement
  const double kt = 8 * c.g_star * std::sqrt(r_eff * overlap);
  EXPECT_NEAR(kt * norm(spring), mu * fn,
              roundoff(1e-12 * fn));  // the spring alone carries the limit
}

TEST(ContactLaw, StickingSpringIsLinearMindlin) {
  const ContactConstants c = constants(0.5, 1.0);  // e = 1: no damping
  const HertzMindlin<true> law(c);
  const double r_eff = 0.0025, overlap = 2e-6, dt = 1e-6, vt = 1e-4;
  Vec3 spring{0, 0, 0};
  const ContactForce f = law(overlap, {0, 0, 1}, {vt, 0, 0}, r_eff, 3e-4, spring, dt);
  const double kt = 8 * c.g_star * std::sqrt(r_eff * overlap);
  EXPECT_NEAR(spring.x, vt * dt, roundoff(1e-24));
  EXPECT_NEAR(f.tangential.x, -kt * vt * dt, roundoff(1e-12 * kt * vt * dt));
}

}  // namespace
}  // namespace silodem
