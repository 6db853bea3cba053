// The perturbation's drive (kernels/perturb_drive.hpp) against analytic results: a grain or a
// short column pushed into a fixed lid, free grains lifted through the region, the velocity a
// driven grain keeps after the closing half-kick, and the contact peak the force passes
// record (kernels/contact_peak.hpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "helpers.hpp"
#include "precision.hpp"
#include "silo/drive_cap.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;
using testing::mass_of;

constexpr double kD = 0.01, kR = 0.5 * kD, kG = 9.81;
constexpr double kVz = 6 * kD / 0.5;  // SPEC §4: 6 d in t_pert = 0.5 s
constexpr double kLid = 0.1;          // the lid's plane, z

// The region of these tests: the quasi-2D box (planar) or the 3D cylinder, 20 d across, from
// z = 0 to `top`.
PerturbationSpec region(PerturbDrive drive, double kappa, double horizontal, bool cylindrical,
                        double top) {
  PerturbationSpec q;
  q.active = true;
  q.cylindrical = cylindrical;
  q.half_width = 10 * kD;
  q.z_low = 0;
  q.z_high = top;
  q.vz = kVz;
  q.horizontal = horizontal;
  q.seed = 777;
  q.drive = drive;
  q.max_force_weights = kappa;
  return q;
}

// The target the drive gives grain `id` at the opening kick of `step` (and the closing kick
// before it): the device's own functions, on the host.
Vec3d target_of(const PerturbationSpec& q, long step, std::int64_t id) {
  PerturbDriveLaw law = PerturbationRegion::from(q).drive;
  const std::uint64_t key = mix64(q.seed ^ mix64(static_cast<std::uint64_t>(step)));
  const Vec3 t = law.target(key, id);
  return {t.x, t.y, t.z};
}

// `n` grains of diameter d stacked on the axis under a lid at z = kLid (normal down), the top
// one `gap` below it, each `gap` above the next; gravity -z; frictionless, so that nothing
// but the normal forces acts.
SystemSpec column_under_lid(int n, double gap, double restitution) {
  SystemSpec s = empty_system(restitution, 0.0);
  s.gravity = {0, 0, -kG};
  s.timestep = 5e-6;  // a twentieth of the Rayleigh time
  s.walls = {testing::plane({0, 0, kLid}, {0, 0, -1})};
  for (int k = 0; k < n; ++k)
    s.grains.push_back(grain(k + 1, kD, {0, 0, kLid - kR - gap - k * (kD + gap)}));
  return s;
}

// The Hertz overlap of a contact that carries force f: f = 4/3 E* sqrt(R* delta) delta.
double hertz_overlap(double f, double e_star, double r_eff) {
  return std::pow(3 * f / (4 * e_star * std::sqrt(r_eff)), 2.0 / 3.0);
}

double lid_force(const Engine& eng) {
  double f = 0;
  for (const ContactRecord& c : eng.contacts())
    if (c.id_b < 0) f += -c.normal_force[2];  // on the grain, down
  return f;
}

// force_limited pushes a jammed grain with kappa of its weights: against a fixed lid, once the
// impact has rung down, the lid carries (kappa - 1) weights per grain of the column (all
// driven), and the peak the force passes report is that force and its Hertz overlap.
void expect_force_limited_column(int n, double kappa) {
  // Damped (e = 0.3), so that the impact at vz rings down within the first 0.03 s
  // (measured: the lid's force then holds to 1e-8).
  SystemSpec s = column_under_lid(n, 1e-5, 0.3);
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});  // both planes far below
  eng.set_perturbation(region(PerturbDrive::force_limited, kappa, 0.0, false, 0.2));
  const double weight = mass_of(kD, s.grain_material) * kG;
  eng.advance(10000);
  eng.reset_contact_peak();
  eng.advance(1000);
  const double expected = n * (kappa - 1) * weight;
  // Steady to 1e-6 of the force.
  EXPECT_NEAR(lid_force(eng), expected, 1e-6 * expected) << n << " grains, kappa " << kappa;
  const ContactPeak peak = eng.contact_peak();
  EXPECT_NEAR(peak.force_per_mass / kG, n * (kappa - 1), 1e-6 * n * kappa);
  // The lid's contact is the deepest (a pair of grains has R* = r/2 and carries less).
  const double e_star = effective_youngs_modulus(s.grain_material, s.wall_material);
  const double delta = hertz_overlap(expected, e_star, kR);
  double top = -1;
  for (const Vec3d& x : eng.snapshot().position) top = std::max(top, x[2]);
  EXPECT_NEAR(top + kR - kLid, delta, 1e-6 * delta);
  EXPECT_NEAR(peak.overlap, delta / kR, 1e-6 * delta / kR);
  // Nothing moves any more: the drive is a force here, not a velocity.
  for (const Vec3d& v : eng.snapshot().velocity) EXPECT_LT(testing::norm(v), 1e-6 * kVz);
  // Off, the drive lets go and the peak is no longer kept, though the lid still touches.
  PerturbationSpec off = region(PerturbDrive::force_limited, kappa, 0.0, false, 0.2);
  off.active = false;
  eng.set_perturbation(off);
  eng.reset_contact_peak();
  eng.advance(20);
  EXPECT_GT(lid_force(eng), 0);
  EXPECT_EQ(eng.contact_peak().overlap, 0);
  EXPECT_EQ(eng.contact_peak().force_per_mass, 0);
}

TEST(PerturbDrive, ForceLimitedPushesAGrainIntoALidWithKappaLessOneWeights) {
  expect_force_limited_column(1, 100);
  expect_force_limited_column(1, 30);
}

TEST(PerturbDrive, ForceLimitedPushesAColumnIntoALidWithItsGrainsDriveLessTheirWeights) {
  expect_force_limited_column(3, 100);
}

// The force-limited drive's cap (silo/drive_cap.hpp) is the Hertz force of one grain pressed on
// another by a given overlap. In a driven pair under a lid the pair's contact carries the lower
// grain's net push: at a pull of the cap plus the grain's own weight, the pair must overlap by
// exactly the cap's overlap, measured from the positions.
TEST(PerturbDrive, APullAtTheOverlapCapSqueezesAPairByThatOverlap) {
  SystemSpec s = column_under_lid(2, 1e-5, 0.3);
  const double overlap_r = 0.02;
  const double cap = hertz_force_weights(s.grain_material, kD, kG, overlap_r);
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});
  eng.set_perturbation(region(PerturbDrive::force_limited, cap + 1, 0.0, false, 0.2));
  eng.advance(12000);
  std::vector<double> z;
  for (const Vec3d& x : eng.snapshot().position) z.push_back(x[2]);
  std::sort(z.begin(), z.end());
  const double pair_overlap = kD - (z[1] - z[0]);
  EXPECT_NEAR(pair_overlap / kR, overlap_r, 1e-5 * overlap_r) << "cap " << cap << " weights";
}

TEST(PerturbDrive, KinematicDrivesAGrainIntoALidAtVzWhateverItCosts) {
  // The kinematic drive is a piston: the grain moves at vz however hard the lid pushes back,
  // so the overlap grows as vz t, and the peak the force passes report grows with it.
  SystemSpec s = column_under_lid(1, 0.0, 0.9);  // touching, at rest
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});
  eng.set_perturbation(region(PerturbDrive::kinematic, 100, 0.0, false, 0.2));
  double previous = 0;
  for (int k = 1; k <= 4; ++k) {
    eng.advance(200);
    const double t = k * 200 * s.timestep;
    const double overlap = eng.snapshot().position[0][2] - (kLid - kR);
    // Moved by exactly vz dt per step: to the round-off of the sums of positions (half a unit
    // of z per step).
    const double sums = roundoff(k * 200 * std::numeric_limits<double>::epsilon() * kLid);
    EXPECT_NEAR(overlap, kVz * t, sums);
    const ContactPeak peak = eng.contact_peak();
    // The peak is the latest overlap: the forces of the last step were taken there.
    EXPECT_NEAR(peak.overlap * kR, overlap, roundoff(1e-15));
    EXPECT_GT(peak.overlap, previous);
    previous = peak.overlap;
    // Its force is Hertz's for that overlap (the damping adds g_n vz, below 2 % here), and so
    // is the lid's.
    const double e_star = effective_youngs_modulus(s.grain_material, s.wall_material);
    const double hertz = 4.0 / 3.0 * e_star * std::sqrt(kR * overlap) * overlap;
    EXPECT_NEAR(lid_force(eng), hertz, 0.02 * hertz);
    const double weights = hertz / (mass_of(kD, s.grain_material) * kG);
    EXPECT_NEAR(peak.force_per_mass / kG, weights, 0.02 * weights);
  }
}

TEST(PerturbDrive, KinematicLeavesTheImposedVelocityStoredAfterTheClosingKick) {
  // A driven grain pressed into the lid: its stored velocity after a step is the target of
  // the next opening kick, not the target plus (dt/2) F/m of the contact (which, at the
  // 980 m/s^2 blow-ups of perf/RESULTS.md, was 2 m/s on 0.12).
  SystemSpec s = column_under_lid(1, 0.0, 0.9);
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});
  const PerturbationSpec q = region(PerturbDrive::kinematic, 100, 0.5 * kVz, false, 0.2);
  eng.set_perturbation(q);
  const double m = mass_of(kD, s.grain_material);
  for (int k = 0; k < 5; ++k) {
    eng.advance(150);
    const GrainSnapshot g = eng.snapshot();
    const double half_kick = 0.5 * s.timestep * testing::norm(g.force[0]) / m;
    ASSERT_GT(half_kick, 1e-4 * kVz) << "the contact does not load the grain yet";
    const Vec3d t = target_of(q, eng.step_count() + 1, g.id[0]);
    EXPECT_EQ(g.velocity[0][0], t[0]);
    EXPECT_EQ(g.velocity[0][1], 0.0);
    EXPECT_EQ(g.velocity[0][2], kVz);
  }
}

// Free grains (no contacts, gravity on), well inside the region for the whole run: each step
// lifts them by exactly vz dt, vy is 0 in the quasi-2D box, |vx| <= vz / 2, and once reached
// the stored velocity is the next step's target.
void expect_free_grains(PerturbDrive drive, double kappa, bool cylindrical) {
  SystemSpec s = empty_system(0.9, 0.5);
  s.gravity = {0, 0, -kG};
  s.timestep = 1e-5;
  for (int k = 0; k < 5; ++k)
    s.grains.push_back(grain(10 + k, kD, {(k - 2) * 3 * kD, 0, 0.02 + 0.01 * k}));
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});
  const PerturbationSpec q = region(drive, kappa, 0.5 * kVz, cylindrical, 0.4);
  eng.set_perturbation(q);
  // force_limited from rest: vz after vz / ((kappa - 1) g), 13 steps at kappa = 100.
  const int ramp = 1 + static_cast<int>(kVz / ((kappa - 1) * kG * s.timestep));
  eng.advance(ramp);
  // Each target reachable in a half-kick: the velocity is the target itself.
  const bool reachable =
      drive == PerturbDrive::kinematic || kappa * kG * 0.5 * s.timestep > 2 * kVz;
  GrainSnapshot before = eng.snapshot();
  for (int k = 0; k < 200; ++k) {
    eng.advance(1);
    const GrainSnapshot g = eng.snapshot();
    for (size_t i = 0; i < g.id.size(); ++i) {
      const double z0 = before.position[i][2], z1 = g.position[i][2];
      // Exactly vz dt: the drift adds dt vz to z, which rounds once.
      EXPECT_NEAR(z1 - z0, kVz * s.timestep, 2 * std::numeric_limits<double>::epsilon() * z1)
          << "grain " << g.id[i] << ", step " << g.step;
      const Vec3d& v = g.velocity[i];
      EXPECT_EQ(v[2], kVz);
      EXPECT_LE(std::fabs(v[0]), 0.5 * kVz);
      if (!cylindrical) EXPECT_EQ(v[1], 0.0);
      if (reachable) {
        const Vec3d t = target_of(q, g.step + 1, g.id[i]);
        EXPECT_EQ(v[0], t[0]);
        EXPECT_EQ(v[1], t[1]);
      }
    }
    before = g;
  }
}

TEST(PerturbDrive, KinematicLiftsFreeGrainsAtVzWithTheirTargetStored) {
  expect_free_grains(PerturbDrive::kinematic, 100, false);
  expect_free_grains(PerturbDrive::kinematic, 100, true);
}

TEST(PerturbDrive, ForceLimitedLiftsFreeGrainsAtVz) {
  // kappa = 100: vz is held (gravity needs 1 weight of the 100), the horizontal targets are
  // redrawn faster than 100 g can follow them (kappa g dt = 0.01 m/s a step at dt = 1e-5 s).
  expect_free_grains(PerturbDrive::force_limited, 100, false);
  // A limit above every change of target: the stored velocity is the target, as kinematic.
  expect_free_grains(PerturbDrive::force_limited, 1e4, false);
  expect_free_grains(PerturbDrive::force_limited, 1e4, true);
}

// A small frictional pile in an open box, driven from below: the passes fused and apart give
// the same trajectory to the bit and the same contact peak, with either drive.
void expect_fused_equals_apart(PerturbDrive drive) {
  SystemSpec s = empty_system(0.5, 0.5);
  s.gravity = {0, 0, -kG};
  s.timestep = 5e-6;
  s.skin = 0.002;
  const double w = 6 * kD;
  s.walls = testing::open_box(w);
  s.grains = testing::random_gas(40, kD, 1.2 * kD, {0, 0, 0}, {w, w, 0.04}, 0.1, 3);
  s.domain.min = {-0.05, -0.05, -0.05};
  s.domain.max = {0.15, 0.15, 0.3};
  SystemSpec on = s, off = s;
  on.drift_fusion = DriftFusion::fused;
  off.drift_fusion = DriftFusion::apart;
  Engine fused(on), apart(off);
  PerturbationSpec q = region(drive, 30, 0.5 * kVz, false, 0.03);
  q.center = {0.5 * w, 0.5 * w, 0};
  for (Engine* e : {&fused, &apart}) {
    e->enable_silo({-0.4, -0.45});
    e->advance(1000);  // collisions start
    e->set_perturbation(q);
    e->reset_contact_peak();
    e->advance(3000);
  }
  ASSERT_TRUE(testing::same_grains(fused.snapshot(), apart.snapshot(), /*forces=*/true));
  EXPECT_FALSE(fused.contacts().empty());
  const ContactPeak a = fused.contact_peak(), b = apart.contact_peak();
  EXPECT_EQ(a.overlap, b.overlap);
  EXPECT_EQ(a.force_per_mass, b.force_per_mass);
  EXPECT_GT(a.overlap, 0);
  EXPECT_GT(a.force_per_mass, kG);
}

TEST(PerturbDrive, FusedAndApartPassesDriveTheSameTrajectoryAndPeak) {
  expect_fused_equals_apart(PerturbDrive::kinematic);
  expect_fused_equals_apart(PerturbDrive::force_limited);
}

}  // namespace
}  // namespace silodem
