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

TEST(ContactLaw, TangentialDampingMatchesSpec) {
  // A sticking contact at e = 0.9: Ft = -kt xi - gt vt with gt = -2 sqrt(5/6) beta sqrt(St m*),
  // the spring advanced by vt dt first. vt is across the spring so the two terms are told
  // apart by direction.
  const ContactConstants c = constants(1e6, 0.9);  // friction large: never sliding
  const HertzMindlin<true> law(c);
  const double r_eff = 0.0025, m_eff = 3e-4, overlap = 2e-6, dt = 1e-6, vt = 0.02, s0 = 1e-7;
  Vec3 spring{s0, 0, 0};
  const ContactForce f = law(overlap, {0, 0, 1}, {0, vt, 0}, r_eff, m_eff, spring, dt);
  const double st = 8 * c.g_star * std::sqrt(r_eff * overlap);
  const double gt = -2 * std::sqrt(5.0 / 6.0) * c.beta * std::sqrt(st * m_eff);
  EXPECT_GT(gt, 0);
  EXPECT_NEAR(spring.x, s0, roundoff(1e-12 * s0));
  EXPECT_NEAR(spring.y, vt * dt, roundoff(1e-12 * vt * dt));
  EXPECT_NEAR(f.tangential.x, -st * s0, roundoff(1e-12 * st * s0));
  const double fy = -st * vt * dt - gt * vt;
  EXPECT_NEAR(f.tangential.y, fy, roundoff(1e-12 * std::fabs(fy)));
  EXPECT_EQ(f.tangential.z, 0.0);
}

TEST(ContactLaw, CoulombLimitUsesTheDampedNormalForce) {
  // |Ft| <= mu |Fn| with Fn = kn dn - gn vn: approaching (vn < 0) the limit is higher than the
  // elastic force alone gives, separating lower.
  const double mu = 0.5;
  const ContactConstants c = constants(mu, 0.6);
  const HertzMindlin<true> law(c);
  const double r_eff = 0.0025, m_eff = 3e-4, overlap = 2e-6;
  const double sn = 2 * c.e_star * std::sqrt(r_eff * overlap);
  const double kn = 4.0 / 3.0 * c.e_star * std::sqrt(r_eff * overlap);
  const double gn = -2 * std::sqrt(5.0 / 6.0) * c.beta * std::sqrt(sn * m_eff);
  for (const double vn : {-0.01, 0.0, 0.01}) {
    Vec3 spring{1e-4, 0, 0};  // far beyond the sticking range
    const ContactForce f = law(overlap, {0, 0, 1}, {0.01, 0, vn}, r_eff, m_eff, spring, 1e-6);
    const double fn = kn * overlap - gn * vn;
    ASSERT_GT(fn, 0) << "vn " << vn;
    EXPECT_NEAR(f.normal.z, fn, roundoff(1e-12 * fn)) << "vn " << vn;
    EXPECT_NEAR(norm(f.tangential), mu * fn, roundoff(1e-12 * fn)) << "vn " << vn;
    const double kt = 8 * c.g_star * std::sqrt(r_eff * overlap);
    EXPECT_NEAR(kt * norm(spring), mu * fn, roundoff(1e-12 * fn)) << "vn " << vn;
  }
}

TEST(ContactLaw, DissimilarMaterialsCombineAsSpec) {
  // A soft grain on a stiff wall with another Poisson ratio: E* and G* from SPEC §2's sums,
  // restitution and friction of the wall's material.
  const Material grain{2500.0, 1e7, 0.25, 0.9, 0.5};
  const Material wall{7800.0, 1e9, 0.35, 0.6, 0.3};
  const ContactConstants c = grain_wall_constants(grain, wall);
  const double inv_e = (1 - 0.25 * 0.25) / 1e7 + (1 - 0.35 * 0.35) / 1e9;
  const double inv_g = 2 * (2 - 0.25) * (1 + 0.25) / 1e7 + 2 * (2 - 0.35) * (1 + 0.35) / 1e9;
  EXPECT_NEAR(c.e_star, 1 / inv_e, roundoff(1e-12 / inv_e));
  EXPECT_NEAR(c.g_star, 1 / inv_g, roundoff(1e-12 / inv_g));
  EXPECT_NEAR(c.beta, std::log(0.6) / std::sqrt(std::pow(std::log(0.6), 2) + M_PI * M_PI),
              roundoff(1e-15));
  EXPECT_EQ(c.friction, 0.3);
  // The order of the two materials does not matter for the moduli.
  const ContactConstants swapped = grain_wall_constants(wall, grain);
  EXPECT_NEAR(swapped.e_star, c.e_star, roundoff(1e-12 * c.e_star));
  EXPECT_NEAR(swapped.g_star, c.g_star, roundoff(1e-12 * c.g_star));
}

}  // namespace
}  // namespace silodem
