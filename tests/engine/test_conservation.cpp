// Conservation laws of the integrator and the contact loop.
#include <gtest/gtest.h>

#include "precision.hpp"

#include <cmath>

#include "helpers.hpp"
#include "host/timestep.hpp"

namespace silodem {
namespace {

TEST(Conservation, ElasticFrictionlessGasKeepsItsEnergy) {
  // e = 1, mu = 0: Hertz contacts are conservative, so velocity Verlet must hold the total
  // energy (kinetic + elastic + gravity) to within 1e-4 over 1e5 steps (issue 2's bound).
  SystemSpec s = testing::empty_system(1.0, 0.0);
  s.gravity = {0, 0, -9.81};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.06, 0.06, 0.06};
  s.grains = testing::random_gas(80, 0.008, 0.012, {0, 0, 0}, {0.06, 0.06, 0.06}, 0.5, 11);
  s.walls = {testing::plane({0, 0, 0}, {0, 0, 1}), testing::plane({0, 0, 0.06}, {0, 0, -1}),
             testing::plane({0, 0, 0}, {1, 0, 0}), testing::plane({0.06, 0, 0}, {-1, 0, 0}),
             testing::plane({0, 0, 0}, {0, 1, 0}), testing::plane({0, 0.06, 0}, {0, -1, 0})};
  // 1/50 of the shortest Hertz contact at twice the largest initial speed.
  double v_max = 0;
  for (const GrainSpec& g : s.grains)
    v_max =
        std::max(v_max, std::sqrt(g.velocity[0] * g.velocity[0] + g.velocity[1] * g.velocity[1] +
                                  g.velocity[2] * g.velocity[2]));
  const double m = testing::mass_of(0.008, s.grain_material);
  s.timestep = hertz_contact_time(0.5 * m, 0.002, grain_grain_constants(s.grain_material).e_star,
                                  2 * v_max) /
               50;
  Engine eng(s);
  const double e0 = eng.energy().total();
  const double ke0 = eng.energy().translational;
  // Grain-grain contacts seen at 100 instants: without them only the walls would be tested.
  int pair_contacts = 0;
  for (int k = 0; k < 100; ++k) {
    eng.advance(1000);
    for (const ContactRecord& c : eng.contacts()) pair_contacts += c.id_b >= 0;
  }
  const EnergyReport e1 = eng.energy();
  EXPECT_NEAR(e1.total(), e0, 1e-4 * std::fabs(e0));
  EXPECT_GT(pair_contacts, 20);
  EXPECT_GT(eng.rebuild_count(), 5);
  // The gas has thermalised: energy moved between grains, not just preserved by standing still.
  EXPECT_GT(e1.translational, 0.1 * ke0);
}

// The kinetic energy over a region (early clog confirmation watches the one over the
// orifice): exactly the grains inside, translation and spin, for the box and the cylinder.
// Engine::set_gravity (protocol.fill_gravity): a free grain falls under the first gravity,
// then under the second from the next step on. Velocity Verlet is exact for a constant force,
// so v = g1 t1 + g2 t2 to round-off.
TEST(Gravity, ChangedMidRunActsFromTheNextStep) {
  SystemSpec s = testing::empty_system();
  s.gravity = {0, 0, -9.8};
  s.grains = {testing::grain(1, 0.01, {0, 0, 0.4})};
  Engine eng(s);
  eng.advance(10000);
  eng.set_gravity(0, {0, 0, -98});
  eng.advance(5000);
  const double v = eng.snapshot().velocity[0][2];
  EXPECT_NEAR(v, -(9.8 * 10000 + 98 * 5000) * s.timestep, roundoff(1e-12) * std::fabs(v));
  EXPECT_THROW(eng.set_gravity(1, {0, 0, -1}), std::out_of_range);
  // A saved state keeps the changed gravity: the engine restored from it goes on bitwise.
  Engine resumed(s, eng.save_state());
  eng.advance(3000);
  resumed.advance(3000);
  EXPECT_EQ(resumed.snapshot().velocity[0][2], eng.snapshot().velocity[0][2]);
  EXPECT_EQ(resumed.snapshot().position[0][2], eng.snapshot().position[0][2]);
}

TEST(Conservation, KineticEnergyInARegionCountsOnlyTheGrainsInside) {
  SystemSpec s = testing::empty_system();
  const double d = 0.01;
  s.grains = {testing::grain(1, d, {0.02, 0, 0.01}, {1, 0, 0}, {0, 0, 30}),
              testing::grain(2, d, {0.08, 0, 0.01}, {0, 2, 0}),
              testing::grain(3, d, {0, 0.06, 0.05}, {0, 0, 3}),
              testing::grain(4, d, {0.06, 0.06, 0.05}, {0, 0, 4})};
  Engine eng(s);
  const double m = testing::mass_of(d, s.grain_material), inertia = 0.4 * m * 0.25 * d * d;
  PerturbationSpec box;
  box.half_width = 0.05;  // |x| <= 5 cm, any y
  box.z_low = 0;
  box.z_high = 0.03;
  EXPECT_NEAR(eng.kinetic_energy_in(box), 0.5 * m * 1 + 0.5 * inertia * 900, roundoff(1e-12) * m);
  PerturbationSpec cylinder = box;
  cylinder.cylindrical = true;
  // r <= 7 cm: grains 1 and 3 (r = 2 and 6 cm), not 2 (8 cm) nor 4 (8.5 cm, though |x| and
  // |y| are 6 cm: a square would hold it).
  cylinder.half_width = 0.07;
  cylinder.z_high = 0.1;
  EXPECT_NEAR(eng.kinetic_energy_in(cylinder), 0.5 * m * 1 + 0.5 * inertia * 900 + 0.5 * m * 9,
              roundoff(1e-12) * m);
  // Off the axis: around (2, 6) cm with r <= 3 cm, grain 3 alone (2 cm away; 1 and 4: 6, 4 cm).
  cylinder.center = {0.02, 0.06, 0};
  cylinder.half_width = 0.03;
  EXPECT_NEAR(eng.kinetic_energy_in(cylinder), 0.5 * m * 9, roundoff(1e-12) * m);
  EXPECT_NEAR(eng.kinetic_energy(), 0.5 * m * (1 + 4 + 9 + 16) + 0.5 * inertia * 900,
              roundoff(1e-12) * m);
}

TEST(Conservation, IsolatedGasKeepsItsMomentum) {
  // Friction and damping on, no walls, no gravity, periodic: internal forces cancel pairwise.
  SystemSpec s = testing::empty_system(0.6, 0.5);
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.08, 0.08, 0.08};
  s.domain.periodic = {true, true, true};
  s.grains =
      testing::random_gas(400, 0.008, 0.012, s.domain.min, s.domain.max, 1.0, 5, s.domain.periodic);
  s.timestep = 2e-6;
  Engine eng(s);
  const Vec3d p0 = eng.momentum();
  const double ke0 = eng.energy().translational;
  double scale = 0;  // sum of |m v|
  for (const GrainSpec& g : s.grains)
    scale += testing::mass_of(g.diameter, s.grain_material) *
             std::sqrt(g.velocity[0] * g.velocity[0] + g.velocity[1] * g.velocity[1] +
                       g.velocity[2] * g.velocity[2]);
  eng.advance(20000);
  const Vec3d p1 = eng.momentum();
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(p1[a], p0[a], roundoff(1e-12 * scale)) << "axis " << a;
  EXPECT_GT(eng.rebuild_count(), 5);
  // Dissipative: the gas has cooled, so collisions really happened.
  EXPECT_LT(eng.energy().translational, 0.9 * ke0);
}

TEST(Conservation, PeriodicCrossingKeepsVelocity) {
  SystemSpec s = testing::empty_system(0.9, 0.5);
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.05};
  s.domain.periodic = {false, false, true};
  s.grains = {testing::grain(1, 0.01, {0.025, 0.025, 0.045}, {0, 0, 2.0})};
  s.timestep = 1e-5;
  Engine eng(s);
  eng.advance(1000);  // 0.01 s: crosses the top at z = 0.05 and re-enters at the bottom
  eng.rebuild();      // coordinates are wrapped at rebuilds
  const GrainSnapshot g = eng.snapshot();
  const double z = 0.045 + 2.0 * eng.time();
  EXPECT_NEAR(g.position[0][2], z - 0.05 * std::floor(z / 0.05),
              at_least_ulps(1e-12 / 0.05, 8) * 0.05);
  EXPECT_SCALAR_EQ(g.velocity[0][2], 2.0);
}

}  // namespace
}  // namespace silodem
