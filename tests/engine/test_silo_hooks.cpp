// What the discharge protocol asks of the time loop (SPEC §4), on the engine alone: the
// perturbation's imposed velocities, the detection plane's crossing counts and the grains
// handed over for re-injection.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "helpers.hpp"
#include "precision.hpp"

namespace silodem {
namespace {

using testing::empty_system;
using testing::grain;

constexpr double kD = 0.01;

// Grains on a loose lattice (1.2 diameters apart: no contacts), no gravity: between two
// perturbed steps nothing but the perturbation changes a velocity.
SystemSpec lattice(int nx, int ny, int nz) {
  SystemSpec s = empty_system();
  s.timestep = 1e-6;
  std::int64_t id = 1;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k)
        s.grains.push_back(grain(id++, kD,
                                 {(i - 0.5 * (nx - 1)) * 1.2 * kD, (j - 0.5 * (ny - 1)) * 1.2 * kD,
                                  (k + 0.5) * 1.2 * kD}));
  return s;
}

// Kolmogorov-Smirnov distance of samples in [-1, 1] from the uniform distribution there.
double ks_uniform(std::vector<double> u) {
  std::sort(u.begin(), u.end());
  const double n = static_cast<double>(u.size());
  double worst = 0;
  for (size_t i = 0; i < u.size(); ++i) {
    const double cdf = 0.5 * (u[i] + 1);
    worst = std::max({worst, std::fabs(cdf - i / n), std::fabs((i + 1) / n - cdf)});
  }
  return worst;
}

void expect_spec_perturbation(bool cylindrical) {
  const SystemSpec s = lattice(40, 20, 20);
  Engine eng(s);
  eng.enable_silo({-0.4, -0.45});  // both planes below every grain
  const double t_pert = 0.5, vz = 6 * kD / t_pert;
  PerturbationSpec q;
  q.active = true;
  q.cylindrical = cylindrical;
  q.center = {0.0, 0.0, 0.0};
  q.half_width = 10 * kD;  // 20 d across
  q.z_low = 0.1;
  q.z_high = 0.1 + 6 * kD;  // 6 d high
  q.vz = vz;
  q.horizontal = 0.5 * vz;
  q.seed = 12345;
  eng.set_perturbation(q);
  const GrainSnapshot before = eng.snapshot();
  eng.advance(1);
  const GrainSnapshot after = eng.snapshot();
  ASSERT_EQ(before.id, after.id);
  auto inside = [&](const Vec3d& x) {
    if (x[2] < q.z_low || x[2] > q.z_high) return false;
    return cylindrical ? x[0] * x[0] + x[1] * x[1] <= q.half_width * q.half_width
                       : std::fabs(x[0]) <= q.half_width;
  };
  std::vector<double> ux, uy;
  double sxy = 0;
  for (size_t i = 0; i < after.id.size(); ++i) {
    const Vec3d& v = after.velocity[i];
    if (!inside(before.position[i])) {
      EXPECT_EQ(v[0], 0.0) << "grain " << after.id[i] << " outside the region";
      EXPECT_EQ(v[1], 0.0) << "grain " << after.id[i] << " outside the region";
      EXPECT_EQ(v[2], 0.0) << "grain " << after.id[i] << " outside the region";
      continue;
    }
    EXPECT_SCALAR_EQ(v[2], vz) << "grain " << after.id[i];
    // To the rounding of the stored velocity (float builds).
    EXPECT_LE(std::fabs(v[0]), q.horizontal * (1 + roundoff(2.3e-16)));
    EXPECT_LE(std::fabs(v[1]), q.horizontal * (1 + roundoff(2.3e-16)));
    // The box is the quasi-2D region: no velocity across the gap.
    if (!cylindrical) EXPECT_EQ(v[1], 0.0) << "grain " << after.id[i];
    ux.push_back(v[0] / q.horizontal);
    uy.push_back(v[1] / q.horizontal);
    sxy += ux.back() * uy.back();
  }
  const double n = static_cast<double>(ux.size());
  ASSERT_GT(n, 500) << "too few grains in the region for the statistics below";
  // Uniform in [-0.5 vz, 0.5 vz]: the KS distance of a uniform sample stays below
  // 1.63 / sqrt(n) with probability 99 %.
  EXPECT_LT(ks_uniform(ux), 1.63 / std::sqrt(n)) << "x velocities, n = " << n;
  if (cylindrical) {
    EXPECT_LT(ks_uniform(uy), 1.63 / std::sqrt(n)) << "y velocities, n = " << n;
    // Independent components: the correlation of two independent uniforms has a standard
    // deviation of 1 / sqrt(n); 3.3 of them is the 0.1 % bound.
    EXPECT_LT(std::fabs(sxy / n) / (1.0 / 3.0), 3.3 / std::sqrt(n));
  }
  // The next step draws again (a fresh key per step), not the same kick held.
  eng.advance(1);
  const GrainSnapshot next = eng.snapshot();
  int same = 0, in = 0;
  for (size_t i = 0; i < next.id.size(); ++i)
    if (inside(before.position[i]) && inside(after.position[i])) {
      ++in;
      same += next.velocity[i][0] == after.velocity[i][0];
    }
  EXPECT_GT(in, 0);
  EXPECT_EQ(same, 0) << "of " << in << " grains kept their x velocity";
}

TEST(SiloHooks, PerturbationInABoxSetsSpecVelocitiesAlongItsWidthThereOnly) {
  expect_spec_perturbation(false);
}

TEST(SiloHooks, PerturbationInACylinderSetsSpecVelocitiesThereOnly) {
  expect_spec_perturbation(true);
}

TEST(SiloHooks, DetectionPlaneCountsEachCrossingOnceWithItsStep) {
  // Seven grains fall through the detection plane, three bounce up through it, two reach the
  // re-injection plane. With v = 1 m/s and dt = 1e-5 s a grain 1.055e-3 m away crosses in
  // step 106 (1-based), one 0.555e-3 m away in step 56; no grain crosses twice.
  SystemSpec s = empty_system();
  s.timestep = 1e-5;
  const double det = 0.0, reinject = -0.2;
  std::int64_t id = 1;
  for (int k = 0; k < 7; ++k)
    s.grains.push_back(grain(id++, kD, {(k - 5) * 3 * kD, 0, det + 1.055e-3}, {0, 0, -1}));
  for (int k = 0; k < 3; ++k)
    s.grains.push_back(grain(id++, kD, {(k - 5) * 3 * kD, 0.1, det - 0.555e-3}, {0, 0, 1}));
  s.grains.push_back(grain(100, kD, {0.2, 0.2, reinject + 0.555e-3}, {0, 0, -1}));
  s.grains.push_back(grain(101, kD, {0.2, -0.2, reinject + 1.055e-3}, {0, 0, -1}));
  Engine eng(s);
  eng.enable_silo({det, reinject});
  eng.advance(80);
  SiloCounters c = eng.silo_counters();
  EXPECT_EQ(c.crossings_down, 0);
  EXPECT_EQ(c.crossings_up, 3);
  EXPECT_EQ(c.last_crossing_step, 56);
  std::vector<ParticleId> first = eng.take_reinjected();
  EXPECT_EQ(first, std::vector<ParticleId>{100});
  eng.advance(120);
  c = eng.silo_counters();
  EXPECT_EQ(c.crossings_down, 7);
  EXPECT_EQ(c.crossings_up, 3);
  EXPECT_EQ(c.last_crossing_step, 106);
  EXPECT_EQ(eng.take_reinjected(), std::vector<ParticleId>{101});
  EXPECT_TRUE(eng.take_reinjected().empty()) << "taken twice";
}

// A grain thrown through the re-injection plane fast enough to pass the bottom of the box before
// the protocol's next check (at 980 m/s^2 a squeezed pile throws them at 12-18 m/s) is on its
// way back to the top, not lost: a silo engine goes on and hands it over; without a silo the
// same grain is a grain outside the domain.
TEST(SiloHooks, AGrainPastTheBoxBottomBelowTheReinjectionPlaneIsHandedOverNotLost) {
  SystemSpec s = empty_system();
  s.timestep = 1e-5;
  const double reinject = -0.45;  // 5 cm above the box's bottom, -0.5
  s.grains.push_back(grain(7, kD, {0, 0, reinject + 1e-3}, {0, 0, -20}));
  s.grains.push_back(grain(8, kD, {0.2, 0, 0.2}));
  {
    Engine eng(s);
    eng.enable_silo({-0.3, reinject});
    eng.advance(500);  // 10 cm: 5 cm past the bottom
    EXPECT_LT(eng.snapshot().position[0][2], -0.5 - 0.04);
    EXPECT_EQ(eng.take_reinjected(), std::vector<ParticleId>{7});
  }
  Engine bare(s);
  EXPECT_THROW(bare.advance(500), SimulationError);
}

}  // namespace
}  // namespace silodem
