// The settle error's account of where the kinetic energy is: shares against hand-computed
// energies, and a grain spinning about the line through its contacts recognised as such.
#include <gtest/gtest.h>

#include <cmath>

#include "host/motion.hpp"

namespace silodem {
namespace {

// Three grains of radius r: grain 7 sits between 3 (below) and 9 (above) on a line tilted
// 30 degrees from the vertical.
struct Column3 {
  GrainSnapshot s;
  std::vector<ContactRecord> contacts;
  Vec3d axis{std::sin(0.5236), 0, std::cos(0.5236)};
  Column3(Vec3d spin_of_7, Vec3d velocity_of_3) {
    const double r = 0.005;
    s.id = {3, 7, 9};
    s.radius = {r, r, r};
    for (int k = 0; k < 3; ++k) {
      s.position.push_back({axis[0] * 2 * r * k, 0, axis[2] * 2 * r * k});
      s.velocity.push_back({0, 0, 0});
      s.angular_velocity.push_back({0, 0, 0});
    }
    s.angular_velocity[1] = spin_of_7;
    s.velocity[0] = velocity_of_3;
    ContactRecord below, above;
    below.id_a = 7, below.id_b = 3, below.normal = axis;
    above.id_a = 9, above.id_b = 7, above.normal = axis;
    contacts = {below, above};
  }
};

TEST(KineticEnergyHolders, SharesMatchHandComputedEnergies) {
  // Grain 7 spins at 4 rad/s, grain 3 moves at 2 cm/s: with m = rho 4/3 pi r^3, I = 2/5 m r^2,
  // rotational 0.2 m r^2 w^2 = 0.2 m 25e-6 16 = 8e-5 m, translational 0.5 m 4e-4 = 2e-4 m.
  const Column3 c({4 * std::sin(0.5236), 0, 4 * std::cos(0.5236)}, {0.02, 0, 0});
  const auto held = kinetic_energy_holders(c.s, c.contacts, 1.0, 5);
  ASSERT_EQ(held.size(), 2u);
  EXPECT_EQ(held[0].id, 3);
  EXPECT_NEAR(held[0].share, 2e-4 / 2.8e-4, 1e-12);
  EXPECT_NEAR(held[0].rotational, 0.0, 1e-12);
  EXPECT_EQ(held[1].id, 7);
  EXPECT_NEAR(held[1].share, 0.8e-4 / 2.8e-4, 1e-12);
  EXPECT_NEAR(held[1].rotational, 1.0, 1e-12);
  EXPECT_NEAR(held[1].spin, 4.0, 1e-12);
  EXPECT_EQ(held[1].contacts, 2);
  EXPECT_NEAR(held[1].spin_on_contacts, 1.0, 1e-9);
}

TEST(KineticEnergyHolders, SpinAboutTheContactLineIsNamed) {
  const Column3 on_axis({4 * std::sin(0.5236), 0, 4 * std::cos(0.5236)}, {0, 0, 0});
  const std::string a = describe_kinetic_energy(on_axis.s, on_axis.contacts);
  EXPECT_NE(a.find("grain 7 (100 %"), std::string::npos) << a;
  EXPECT_NE(a.find("spinning about the line through them"), std::string::npos) << a;
  EXPECT_NE(a.find("twisting resistance"), std::string::npos) << a;
  // Spin across the contact line slides at both contacts: friction takes it, no such claim.
  const Column3 across({0, 4, 0}, {0, 0, 0});
  const std::string b = describe_kinetic_energy(across.s, across.contacts);
  EXPECT_NE(b.find("grain 7"), std::string::npos) << b;
  EXPECT_EQ(b.find("spinning about the line"), std::string::npos) << b;
  // A pile at rest: nothing to say.
  const Column3 rest({0, 0, 0}, {0, 0, 0});
  EXPECT_EQ(describe_kinetic_energy(rest.s, rest.contacts), "");
}

}  // namespace
}  // namespace silodem
