// Wall geometry and wall contacts: rolling on a plane, the orifice rim, falling through.
#include <gtest/gtest.h>

#include "precision.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "helpers.hpp"
#include "kernels/walls.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;

// The overlap at which a grain of diameter d rests on a plane wall under gravity g.
double resting_overlap(const SystemSpec& s, double d, double g) {
  const double m = testing::mass_of(d, s.grain_material);
  const double e_star = grain_wall_constants(s.grain_material, s.wall_material).e_star;
  return std::pow(m * g / (4.0 / 3.0 * e_star * std::sqrt(0.5 * d)), 2.0 / 3.0);
}

TEST(WallGeometry, NearestPoints) {
  const PlaneWall plane{{0, 0, 1}, {0, 0, 1}};
  EXPECT_SCALAR_EQ(plane.proximity({3, 4, 1.5}).distance, 0.5);
  EXPECT_SCALAR_EQ(plane.proximity({3, 4, 0.5}).distance, -0.5);  // behind: still pushed out

  const RectangleWall rect{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 1.0, 2.0};
  EXPECT_SCALAR_EQ(rect.proximity({0.5, 0.5, 0.3}).distance, 0.3);              // face
  EXPECT_SCALAR_EQ(rect.proximity({0.5, 0.5, -0.3}).distance, 0.3);             // other face
  EXPECT_SCALAR_EQ(rect.proximity({1.3, 0.0, 0.4}).distance, 0.5);              // edge
  EXPECT_SCALAR_EQ(rect.proximity({1.0 + 0.2, 2.0 + 0.2, 0.1}).distance, 0.3);  // corner

  const CylinderWall cyl{{0, 0, 0}, {0, 0, 1}, 2.0};
  const WallProximity c = cyl.proximity({1.5, 0, 7});
  EXPECT_SCALAR_EQ(c.distance, 0.5);
  EXPECT_SCALAR_EQ(c.normal.x, -1.0);  // towards the axis

  FloorWithHoleWall circle{};
  circle.point = {0, 0, 0};
  circle.normal = {0, 0, 1};
  circle.half_width = 1.0;
  circle.kind = FloorWithHoleWall::circle;
  circle.open = 1;
  EXPECT_SCALAR_EQ(circle.proximity({2, 0, 0.3}, 0).distance, 0.3);  // flat part
  const WallProximity rim = circle.proximity({0.6, 0.0, 0.3}, 0);    // over the hole
  EXPECT_NEAR(rim.distance, 0.5, roundoff(1e-15));                   // to (1, 0, 0)
  EXPECT_NEAR(rim.normal.x, -0.8, roundoff(1e-15));
  EXPECT_NEAR(rim.normal.z, 0.6, roundoff(1e-15));
  circle.open = 0;
  EXPECT_SCALAR_EQ(circle.proximity({0.6, 0, 0.3}, 0).distance, 0.3);  // closed: a full plate

  FloorWithHoleWall slot{};
  slot.point = {0, 0, 0};
  slot.normal = {0, 0, 1};
  slot.slot_axis = {0, 1, 0};
  slot.across = cross(slot.normal, slot.slot_axis);  // (-1, 0, 0)
  slot.half_width = 1.0;
  slot.kind = FloorWithHoleWall::slot;
  slot.open = 1;
  // Centre over the slot at x = 0.6: nearest edges at x = +1 (distance 0.5 with z = 0.3) and
  // x = -1 (1.6 horizontally).
  const WallProximity e0 = slot.proximity({0.6, 5, 0.3}, 0);
  const WallProximity e1 = slot.proximity({0.6, 5, 0.3}, 1);
  EXPECT_NEAR(std::min(e0.distance, e1.distance), 0.5, roundoff(1e-15));
  EXPECT_NEAR(std::max(e0.distance, e1.distance), std::hypot(1.6, 0.3), roundoff(1e-15));
  EXPECT_SCALAR_EQ(
      slot.proximity({3, 5, 0.3}, 0).distance + slot.proximity({3, 5, 0.3}, 1).distance,
      0.3 + std::hypot(4.0, 0.3));
}

TEST(WallContact, SlidingSphereRollsAtFiveSevenths) {
  const double d = 0.01, r = 0.5 * d, v0 = 0.5, mu = 0.5, g = 9.81;
  SystemSpec s = empty_system(0.9, mu);
  s.gravity = {0, 0, -g};
  s.domain.min = {-0.1, -0.1, -0.1};
  s.domain.max = {0.5, 0.1, 0.1};
  // Start at the static overlap so that the normal force is steady.
  const double delta = resting_overlap(s, d, g);
  s.grains = {grain(1, d, {0, 0, r - delta}, {v0, 0, 0})};
  s.walls = {testing::plane({0, 0, 0}, {0, 0, 1})};
  s.timestep = 5e-6;
  Engine eng(s);
  const double t_roll = 2 * v0 / (7 * mu * g);  // sliding phase of a solid sphere
  // Mid-way through sliding: Coulomb force, deceleration mu g.
  eng.advance(std::lround(0.5 * t_roll / s.timestep));
  {
    const auto c = eng.contacts();
    ASSERT_EQ(c.size(), 1u);
    const double fn = testing::norm(c[0].normal_force);
    const double ft = std::hypot(c[0].tangential_force[0], c[0].tangential_force[1]);
    EXPECT_NEAR(ft, mu * fn, 1e-9 * fn);
    EXPECT_LT(c[0].tangential_force[0], 0.0);
    // Coulomb from the first step on (the limit needs 0.5 um of spring; a step slides 2.5 um)
    // with Fn the weight: a constant force, which velocity Verlet integrates exactly. 1e-6
    // leaves room for float forces (mixed); measured 3e-13 in double.
    EXPECT_NEAR(eng.snapshot().velocity[0][0], v0 - mu * g * eng.time(), 1e-6 * v0);
  }
  // Well after the sliding phase: pure rolling at 5/7 v0 and v = omega r.
  eng.advance(std::lround(1.5 * t_roll / s.timestep));
  double v_mean = 0, w_mean = 0;
  const int samples = 200;
  for (int k = 0; k < samples; ++k) {
    eng.advance(10);
    const GrainSnapshot sn = eng.snapshot();
    v_mean += sn.velocity[0][0] / samples;
    w_mean += sn.angular_velocity[0][1] / samples;
  }
  EXPECT_NEAR(v_mean, 5.0 / 7.0 * v0, 0.005 * v0);
  EXPECT_NEAR(w_mean * (r - delta), v_mean, 0.005 * v0);
}

// A closed slot floor is one plate, an open one two half-plates: a grain rolling far from the
// slot touches the floor all along, so its spring must survive the opening, and it must roll
// on exactly as on a floor that stays closed (the half-plate is the same plane there).
TEST(WallContact, SlotFloorKeepsItsSpringsWhenTheOrificeOpens) {
  const double d = 0.01, r = 0.5 * d, v0 = 0.3, mu = 0.5, g = 9.81;
  SystemSpec s = empty_system(0.9, mu);
  s.gravity = {0, 0, -g};
  s.domain.min = {-0.2, -0.1, -0.1};
  s.domain.max = {0.2, 0.5, 0.1};
  const double delta = resting_overlap(s, d, g);
  // One grain on either side of a 2 d slot along y, both sliding along it.
  s.grains = {grain(1, d, {0.1, 0, r - delta}, {0, v0, 0}),
              grain(2, d, {-0.1, 0, r - delta}, {0, v0, 0})};
  s.walls = {testing::floor_with_hole({0, 0, 0}, HoleShape::slot, 2 * d)};
  s.walls[0].open = false;
  s.timestep = 5e-6;
  Engine opens(s), stays_closed(s);
  // Into the rolling phase, where the stuck spring carries the friction force.
  const long steps = std::lround(1.5 * 2 * v0 / (7 * mu * g) / s.timestep);
  opens.advance(steps);
  stays_closed.advance(steps);

  std::map<std::int64_t, ContactRecord> before, after;
  for (const ContactRecord& c : opens.contacts()) before[c.id_a] = c;
  ASSERT_EQ(before.size(), 2u);
  for (const auto& [id, c] : before)
    ASSERT_GT(testing::norm(c.tangential_spring), 0.0)
        << "grain " << id << ": the test needs a loaded spring";
  opens.set_orifice_open(true);
  for (const ContactRecord& c : opens.contacts()) {
    ASSERT_EQ(after.count(c.id_a), 0u) << "grain " << c.id_a << " touches both half-plates";
    after[c.id_a] = c;
  }
  ASSERT_EQ(after.size(), 2u);
  EXPECT_NE(after[1].feature, after[2].feature) << "both grains on the same half-plate";
  for (const auto& [id, c] : before)
    for (int a = 0; a < 3; ++a)
      EXPECT_EQ(after[id].tangential_spring[a], c.tangential_spring[a]) << "grain " << id;

  opens.advance(2000);
  stays_closed.advance(2000);
  const GrainSnapshot a = opens.snapshot(), b = stays_closed.snapshot();
  for (int i = 0; i < 2; ++i)
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(a.velocity[i][k], b.velocity[i][k], roundoff(1e-12 * v0)) << "grain " << a.id[i];
      EXPECT_NEAR(a.angular_velocity[i][k], b.angular_velocity[i][k], roundoff(1e-12 * v0 / r))
          << "grain " << a.id[i];
    }
}

// A grain wider than a slot rests on both edges: the equilibrium from the force balance
// 2 F_n(delta) h / (r - delta) = m g with h = sqrt((r - delta)^2 - a^2).
TEST(WallContact, GrainRestsOnSlotRimWithForcesNormalToEdges) {
  const double d = 0.01, r = 0.5 * d, a = 0.003, g = 9.81;
  SystemSpec s = empty_system(0.3, 0.0);  // no friction: the equilibrium is unique
  s.gravity = {0, 0, -g};
  s.domain.min = {-0.05, -0.05, -0.05};
  s.domain.max = {0.05, 0.05, 0.05};
  s.walls = {testing::floor_with_hole({0, 0, 0}, HoleShape::slot, 2 * a)};
  s.grains = {grain(1, d, {0, 0, std::sqrt(r * r - a * a)})};
  s.timestep = 2e-6;
  Engine eng(s);
  eng.advance(40000);  // 0.08 s: hundreds of damped oscillation periods

  const double m = testing::mass_of(d, s.grain_material);
  const double e_star = grain_wall_constants(s.grain_material, s.wall_material).e_star;
  auto residual = [&](double delta) {
    const double h = std::sqrt((r - delta) * (r - delta) - a * a);
    return 2 * 4.0 / 3.0 * e_star * std::sqrt(r) * std::pow(delta, 1.5) * h / (r - delta) - m * g;
  };
  double lo = 0, hi = 1e-4;
  for (int k = 0; k < 200; ++k) ((residual(0.5 * (lo + hi)) > 0) ? hi : lo) = 0.5 * (lo + hi);
  const double delta = 0.5 * (lo + hi);
  const double h = std::sqrt((r - delta) * (r - delta) - a * a);

  const GrainSnapshot sn = eng.snapshot();
  EXPECT_NEAR(sn.position[0][0], 0.0, roundoff(1e-12));
  EXPECT_NEAR(sn.position[0][2], h, 1e-4 * delta);
  const auto contacts = eng.contacts();
  ASSERT_EQ(contacts.size(), 2u);
  for (const ContactRecord& c : contacts) {
    EXPECT_NEAR(c.overlap, delta, 1e-3 * delta);
    // Normal to the rim edge (along y): no y component, pointing from the edge to the centre.
    EXPECT_NEAR(c.normal[1], 0.0, roundoff(1e-12));
    EXPECT_NEAR(std::fabs(c.normal[0]), a / (r - delta), 1e-6);
    EXPECT_NEAR(c.normal[2], h / (r - delta), 1e-6);
  }
  EXPECT_LT(contacts[0].normal[0] * contacts[1].normal[0], 0.0);  // one on each edge
}

TEST(WallContact, CircularRimForceIsNormalToTheRimEdge) {
  const double d = 0.01, r = 0.5 * d, R = 0.015, rho = 0.013, overlap = 1e-5;
  SystemSpec s = empty_system(0.9, 0.5);
  s.domain.min = {-0.05, -0.05, -0.05};
  s.domain.max = {0.05, 0.05, 0.05};
  s.walls = {testing::floor_with_hole({0, 0, 0}, HoleShape::circle, 2 * R)};
  const double phi = 0.7;
  const double h = std::sqrt((r - overlap) * (r - overlap) - (R - rho) * (R - rho));
  s.grains = {grain(1, d, {rho * std::cos(phi), rho * std::sin(phi), h})};
  Engine eng(s);
  const auto c = eng.contacts();
  ASSERT_EQ(c.size(), 1u);
  const double rim[3] = {R * std::cos(phi), R * std::sin(phi), 0};
  const double x[3] = {rho * std::cos(phi), rho * std::sin(phi), h};
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(c[0].normal[k], (x[k] - rim[k]) / (r - overlap), roundoff(1e-12));
  EXPECT_NEAR(c[0].overlap, overlap, roundoff(1e-15));
  const double e_star = grain_wall_constants(s.grain_material, s.wall_material).e_star;
  const double fn = 4.0 / 3.0 * e_star * std::sqrt(r) * std::pow(overlap, 1.5);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(c[0].normal_force[k], fn * c[0].normal[k], roundoff(1e-9 * fn));
  // The step applies that force (the look above is computed apart from the step's passes):
  // from rest, one step gives v = dt F / m, to the force's change over the step (its damping,
  // about 3e-4 of it here, and the 1e-10 m it moves: 2e-5).
  eng.advance(1);
  const double m = testing::mass_of(d, s.grain_material);
  const Vec3d v = eng.snapshot().velocity[0];
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(v[k], s.timestep * fn * c[0].normal[k] / m, 2e-3 * s.timestep * fn / m);
}

class FallThrough : public ::testing::TestWithParam<HoleShape> {};

TEST_P(FallThrough, GrainOverTheHoleCentreFallsFreely) {
  const double d = 0.01, g = 9.81;
  SystemSpec s = empty_system(0.9, 0.5);
  s.gravity = {0, 0, -g};
  s.domain.min = {-0.05, -0.05, -0.2};
  s.domain.max = {0.05, 0.05, 0.05};
  // D/d = 1.5, the smallest of the sweeps
  s.walls = {testing::floor_with_hole({0, 0, 0}, GetParam(), 0.015)};
  const double z0 = 0.02;
  s.grains = {grain(1, d, {0, 0, z0})};
  s.timestep = 1e-5;
  Engine eng(s);
  for (int k = 0; k < 20; ++k) {
    eng.advance(500);
    EXPECT_TRUE(eng.contacts().empty()) << "t = " << eng.time();
  }
  const GrainSnapshot sn = eng.snapshot();
  const double t = eng.time();
  // A free fall has no error but rounding: each of the 10 000 steps adds g dt to the velocity
  // with a rounding of at most a unit of the running sum, so 1e4 units (2.2e-12 relative in
  // double) bound it. A wall touched by mistake would change the velocity by far more.
  EXPECT_NEAR(sn.velocity[0][2], -g * t, at_least_ulps(1e4 * 2.2204e-16, 1e4) * g * t);
  EXPECT_NEAR(sn.position[0][2], z0 - 0.5 * g * t * t,
              std::max(1e-9, at_least_ulps(0, 1) * 0.5 * g * t * t));
  EXPECT_LT(sn.position[0][2], -2 * d);
}

INSTANTIATE_TEST_SUITE_P(Orifices, FallThrough,
                         ::testing::Values(HoleShape::circle, HoleShape::slot),
                         [](const auto& info) {
                           return std::string(info.param == HoleShape::circle ? "circle" : "slot");
                         });

TEST(WallContact, CylinderAndRectangleBounceElastically) {
  const double d = 0.01;
  SystemSpec s = empty_system(1.0, 0.0);
  s.gravity = {0, 0, -9.81};
  s.domain.min = {-0.1, -0.1, -0.1};
  s.domain.max = {0.1, 0.1, 0.1};
  WallSpec cyl;
  cyl.type = WallType::cylinder;
  cyl.name = "cyl";
  cyl.point = {0, 0, 0};
  cyl.axis = {0, 0, 1};
  cyl.radius = 0.05;
  WallSpec rect;
  rect.type = WallType::rectangle;
  rect.name = "rect";
  rect.point = {0, 0, -0.03};
  rect.normal = {0, 0, 1};
  rect.axis_u = {1, 0, 0};
  rect.half_u = 0.06;  // covers the cylinder's cross-section
  rect.half_v = 0.06;
  s.walls = {cyl, rect};
  s.grains = {grain(1, d, {0.0, 0.0, 0.0}, {0.7, 0, -0.4})};
  s.timestep = 2e-6;
  Engine eng(s);
  const double e0 = eng.energy().total();
  eng.advance(100000);  // several bounces on both walls
  const GrainSnapshot sn = eng.snapshot();
  const double r2 = sn.position[0][0] * sn.position[0][0] + sn.position[0][1] * sn.position[0][1];
  EXPECT_LT(std::sqrt(r2), 0.05);
  EXPECT_GT(sn.position[0][2], -0.03);
  EXPECT_NEAR(eng.energy().total(), e0, 1e-4 * e0);
}

}  // namespace
}  // namespace silodem
