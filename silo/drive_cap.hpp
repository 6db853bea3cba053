// The cap on the force-limited perturbation drive's pull: the Hertz force, in grain weights, at
// which one grain pressed on another of its kind overlaps by a given fraction of its radius.
// The pull is the lesser of it and kappa (SiloSpec::perturb_pull).
//
// Why a cap: a pull of kappa weights is the same dimensionless drive at every gravity, but the
// overlap it causes grows as (kappa Pi3)^(2/3). On the quasi-2D reference silo (drive_table,
// docs/perturbation-drive.md) kappa >= 100 is needed at 9.81 m/s^2 to lift the pile as SPEC §4's
// drive does, while at 980 m/s^2 kappa = 30 already loads a contact to 0.3 r. Capping the pull
// at a fixed single-contact overlap keeps both: it does not act at low Pi3 and bounds the
// squeeze at high Pi3.
#pragma once

#include <cmath>

#include "kernels/system.hpp"

namespace silodem {

// The Hertz normal force (SPEC §2: F = 4/3 E* sqrt(R*) delta^(3/2)) between two grains of
// material m and diameter d overlapping by overlap_r of their radius, over one grain's weight
// at gravity g.
inline double hertz_force_weights(const Material& m, double d, double g, double overlap_r) {
  const double r = 0.5 * d;
  const double e_star = effective_youngs_modulus(m, m);
  const double delta = overlap_r * r;
  const double force = (4.0 / 3.0) * e_star * std::sqrt(0.5 * r) * delta * std::sqrt(delta);
  const double weight = m.density * (3.14159265358979323846 / 6.0) * d * d * d * g;
  return force / weight;
}

}  // namespace silodem
