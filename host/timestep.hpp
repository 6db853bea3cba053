// Time scales of a contact problem and the time-step policy (SPEC §2).
#pragma once

#include <string>

#include "kernels/system.hpp"

namespace silodem {

// rayleigh_time(radius, material) is in kernels/system.hpp.

// Duration of an elastic Hertz impact at relative normal speed v:
// t_c = 2 I (delta_max / v), delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5),
// I = int_0^1 dx / sqrt(1 - x^(5/2)) = sqrt(pi) Gamma(7/5) / Gamma(9/10) ~ 1.4716
// (i.e. t_c ~ 2.868 (m*^2 / (R* E*^2 v))^(1/5)).
double hertz_contact_time(double m_eff, double r_eff, double e_star, double v);

// Largest Hertz overlap of that impact, delta_max above.
double hertz_max_overlap(double m_eff, double r_eff, double e_star, double v);

struct TimestepPolicy {
  // A step is refused above max_fraction_rayleigh * t_R or above t_c / min_steps_per_contact:
  // restitution leaves its 1 % band between 0.2 and 0.35 t_R (perf/RESULTS.md, accuracy),
  // 12 to 6.9 steps per contact; every impact measured broke below 2.3 steps per contact
  // (perf/RESULTS.md, stability sweep, "per Hertz contact time").
  double max_fraction_rayleigh = 0.2;
  double min_steps_per_contact = 10.0;
  // "auto" takes the smaller of these: the step `silodem accuracy` recommends for the
  // reference grains (perf/RESULTS.md), and enough steps per impact for faster scenes.
  double auto_fraction_rayleigh = 0.1;
  double auto_steps_per_contact = 20.0;
  // > 0: "auto" takes exactly this fraction, measured by `silodem accuracy` for these grains
  // (run.recommendation), instead of the two above.
  double recommended_fraction_rayleigh = 0;
  std::string recommendation;  // where it came from, for the summary
};

struct TimestepReport {
  double timestep = 0;
  double rayleigh_time = 0;  // smallest grain
  double hertz_time = 0;     // shortest of grain-grain and grain-wall, fastest impact
  double impact_speed = 0;   // the fastest expected impact used for hertz_time
  double limit = 0;          // largest step accepted without force_timestep
  bool automatic = false;
  bool forced = false;
  std::string source;  // how the step was chosen, for summary.json
};

// The fastest expected impact: the largest initial grain speed, or free fall over the
// domain's extent along gravity, whichever is larger.
double expected_impact_speed(const SystemSpec& s);

// Resolve the step: requested <= 0 means "auto". Throws std::invalid_argument naming
// run.timestep when a step above the limit is asked for without force.
TimestepReport resolve_timestep(const SystemSpec& s, double requested, bool force,
                                const TimestepPolicy& policy = {});

// A simulated time as a number of steps must fit the step counter with room to spare: throws
// std::invalid_argument naming `key` above 1e15 steps.
void require_step_count(const std::string& key, double seconds, double timestep);

// The policy a scene's [run] table asks for (run.recommendation).
struct RunSettings;
TimestepPolicy timestep_policy(const RunSettings& run);

}  // namespace silodem
