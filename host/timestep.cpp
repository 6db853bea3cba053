#include "host/timestep.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/core.h>

#include "host/scene.hpp"

namespace silodem {

namespace {
constexpr double kPi = 3.14159265358979323846;
double hertz_integral() {
  return std::sqrt(kPi) * std::tgamma(1.4) / std::tgamma(0.9);
}
}  // namespace

double hertz_max_overlap(double m_eff, double r_eff, double e_star, double v) {
  // v^0.8 apart: v^2 would overflow first for an absurd speed and lose the contact time.
  return std::pow(15.0 * m_eff / (16.0 * e_star * std::sqrt(r_eff)), 0.4) * std::pow(v, 0.8);
}

double hertz_contact_time(double m_eff, double r_eff, double e_star, double v) {
  return 2.0 * hertz_integral() * std::pow(15.0 * m_eff / (16.0 * e_star * std::sqrt(r_eff)), 0.4) *
         std::pow(v, -0.2);
}

double expected_impact_speed(const SystemSpec& s) {
  // hypot: a speed whose square overflows must still give a (tiny) contact time, not none.
  double v = 0;
  for (const GrainSpec& g : s.grains)
    v = std::max(v, std::hypot(g.velocity[0], g.velocity[1], g.velocity[2]));
  const double gn = std::hypot(s.gravity[0], s.gravity[1], s.gravity[2]);
  if (gn > 0) {
    double h = 0;  // domain extent along gravity
    for (int a = 0; a < 3; ++a)
      h += std::fabs(s.gravity[a] / gn) * (s.domain.max[a] - s.domain.min[a]);
    v = std::max(v, std::sqrt(2.0 * gn * h));
  }
  // A scene at rest with no gravity still needs a scale: 1 mm/s keeps t_c finite.
  return std::max(v, 1e-3);
}

TimestepReport resolve_timestep(const SystemSpec& s, double requested, bool force,
                                const TimestepPolicy& policy) {
  TimestepReport r;
  if (s.grains.empty()) throw std::invalid_argument("the scene has no grains");
  double r_min = std::numeric_limits<double>::max();
  for (const GrainSpec& g : s.grains) r_min = std::min(r_min, 0.5 * g.diameter);
  const Material& gm = s.grain_material;
  const double m = gm.density * 4.0 / 3.0 * kPi * r_min * r_min * r_min;
  r.rayleigh_time = rayleigh_time(r_min, gm);
  r.impact_speed = expected_impact_speed(s);
  const double tc_gg =
      hertz_contact_time(0.5 * m, 0.5 * r_min, effective_youngs_modulus(gm, gm), r.impact_speed);
  const double tc_gw =
      s.walls.empty() ? tc_gg
                      : hertz_contact_time(m, r_min, effective_youngs_modulus(gm, s.wall_material),
                                           r.impact_speed);
  r.hertz_time = std::min(tc_gg, tc_gw);
  r.limit = std::min(policy.max_fraction_rayleigh * r.rayleigh_time,
                     r.hertz_time / policy.min_steps_per_contact);
  if (requested <= 0) {
    r.automatic = true;
    if (policy.recommended_fraction_rayleigh > 0) {
      r.timestep = policy.recommended_fraction_rayleigh * r.rayleigh_time;
      r.source = fmt::format("auto: {:.3g} Rayleigh times, recommended by {}",
                             policy.recommended_fraction_rayleigh, policy.recommendation);
      // Measured on other scenes, possibly at slower impacts: this scene's limit still holds.
      if (r.timestep > r.limit) {
        if (!force)
          throw std::invalid_argument(fmt::format(
              "run.recommendation = '{}' gives {:.3g} Rayleigh times = {:.4g} s, above this "
              "scene's stability limit {:.4g} s (the smaller of {:.3g} x Rayleigh time {:.4g} s "
              "and Hertz contact time {:.4g} s / {:.3g} at impact speed {:.3g} m/s); set "
              "run.force_timestep = true to take it anyway",
              policy.recommendation, policy.recommended_fraction_rayleigh, r.timestep, r.limit,
              policy.max_fraction_rayleigh, r.rayleigh_time, r.hertz_time,
              policy.min_steps_per_contact, r.impact_speed));
        r.forced = true;
        r.source += ", forced above the limit (run.force_timestep)";
      }
      return r;
    }
    const double by_rayleigh = policy.auto_fraction_rayleigh * r.rayleigh_time;
    const double by_contact = r.hertz_time / policy.auto_steps_per_contact;
    r.timestep = std::min(by_rayleigh, by_contact);
    r.source = by_rayleigh <= by_contact
                   ? fmt::format("auto: {:.3g} Rayleigh times (the built-in recommendation)",
                                 policy.auto_fraction_rayleigh)
                   : fmt::format("auto: Hertz contact time / {:.3g} at impact speed {:.3g} m/s",
                                 policy.auto_steps_per_contact, r.impact_speed);
    return r;
  }
  r.timestep = requested;
  r.source = "run.timestep";
  if (requested > r.limit) {
    if (!force)
      throw std::invalid_argument(fmt::format(
          "run.timestep = {:.4g} s is above the stability limit {:.4g} s (the smaller of "
          "{:.3g} x Rayleigh time {:.4g} s and Hertz contact time {:.4g} s / {:.3g} at impact "
          "speed {:.3g} m/s); use a smaller step, \"auto\", or set run.force_timestep = true",
          requested, r.limit, policy.max_fraction_rayleigh, r.rayleigh_time, r.hertz_time,
          policy.min_steps_per_contact, r.impact_speed));
    r.forced = true;
    r.source = "run.timestep, forced above the limit (run.force_timestep)";
  }
  return r;
}

void require_step_count(const std::string& key, double seconds, double timestep) {
  const double steps = seconds / timestep;
  if (!(steps <= 1e15))
    throw std::invalid_argument(
        fmt::format("{} = {:.4g} s is {:.3g} steps of {:.4g} s; at most 1e15 steps are allowed",
                    key, seconds, steps, timestep));
}

TimestepPolicy timestep_policy(const RunSettings& run) {
  TimestepPolicy p;
  p.recommended_fraction_rayleigh = run.recommended_fraction_rayleigh;
  p.recommendation = run.recommendation;
  return p;
}

}  // namespace silodem
