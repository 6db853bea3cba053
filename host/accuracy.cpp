#include "host/accuracy.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "host/output.hpp"
#include "host/protocol.hpp"
#include "host/scene.hpp"
#include "host/shipped_files.hpp"
#include "host/silo_device.hpp"
#include "host/timestep.hpp"
#include "kernels/simulation.hpp"

namespace silodem {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
constexpr double kPi = 3.14159265358979323846;

double mass(const AccuracyScene& sc) {
  const double d = sc.grain_diameter;
  return sc.grain.density * kPi * d * d * d / 6.0;
}

SystemSpec base_system(const AccuracyScene& sc, const AccuracySetting& st, double tr) {
  SystemSpec s;
  const double d = sc.grain_diameter;
  s.domain.min = {-20 * d, -20 * d, -20 * d};
  s.domain.max = {20 * d, 20 * d, 20 * d};
  s.gravity = {0, 0, -sc.gravity};
  s.grain_material = sc.grain;
  s.wall_material = sc.wall;
  s.timestep = st.dt_over_rayleigh * tr;
  s.skin = st.skin * d;
  s.rebuild_every = st.rebuild_every;
  return s;
}

GrainSpec grain(std::int64_t id, double d, Vec3d x, Vec3d v = {0, 0, 0}) {
  return grain_spec(id, d, x, v);
}

// Speed of a grain falling the scene's height: the impacts the silo produces.
double impact_speed(const AccuracyScene& sc) {
  return std::sqrt(2 * sc.gravity * sc.height);
}

struct Impact {
  double restitution, duration;
};

// Head on at relative speed v, grain-grain or grain-wall, no gravity.
Impact head_on(const AccuracyScene& sc, const AccuracySetting& st, double tr, bool wall, double v) {
  SystemSpec s = base_system(sc, st, tr);
  s.gravity = {0, 0, 0};
  const double d = sc.grain_diameter, gap = 1e-3 * d;
  if (wall) {
    s.grains = {grain(1, d, {0, 0, 0.5 * d + gap}, {0, 0, -v})};
    s.walls = {plane_wall({0, 0, 0}, {0, 0, 1})};
  } else {
    s.grains = {grain(1, d, {0, 0, -0.5 * d - 0.5 * gap}, {0, 0, 0.5 * v}),
                grain(2, d, {0, 0, 0.5 * d + 0.5 * gap}, {0, 0, -0.5 * v})};
  }
  Simulation sim(s);
  // Contact starts and ends where the gap, linear between two steps, crosses zero: the
  // duration is not quantised to the step.
  double t_in = -1, last_sep = gap, last_t = 0;
  const long cap = static_cast<long>(1e7);
  for (long k = 0; k < cap; ++k) {
    sim.advance(1);
    const GrainSnapshot g = sim.snapshot();
    const double sep =
        wall ? g.position[0][2] - 0.5 * d : std::fabs(g.position[1][2] - g.position[0][2]) - d;
    const double t = sim.time();
    const double crossing = last_t + (t - last_t) * last_sep / (last_sep - sep);
    if (sep < 0 && t_in < 0) {
      t_in = crossing;
    } else if (sep >= 0 && t_in >= 0) {
      const double out = wall ? g.velocity[0][2] : std::fabs(g.velocity[1][2] - g.velocity[0][2]);
      return {out / v, crossing - t_in};
    }
    last_sep = sep;
    last_t = t;
  }
  throw std::runtime_error("accuracy: the impact never ended");
}

// A sphere launched sliding without spin on a floor: it ends rolling at 5/7 of its speed.
double rolling(const AccuracyScene& sc, const AccuracySetting& st, double tr) {
  SystemSpec s = base_system(sc, st, tr);
  const double d = sc.grain_diameter, v0 = 1.0;
  s.domain.min = {-d, -d, -d};
  s.domain.max = {200 * d, d, 2 * d};
  const double mu = std::min(sc.grain.friction, sc.wall.friction);
  const double t_roll = 2 * v0 / (7 * mu * sc.gravity);
  s.domain.max[0] = std::max(s.domain.max[0], 2 * v0 * 3 * t_roll);
  s.grains = {grain(1, d, {0, 0, 0.5 * d}, {v0, 0, 0})};
  s.walls = {plane_wall({0, 0, 0}, {0, 0, 1})};
  Simulation sim(s);
  sim.advance(static_cast<long>(std::ceil(3 * t_roll / s.timestep)));
  return sim.snapshot().velocity[0][0] / v0;
}

// A grain resting across a slot narrower than itself: its height against the Hertz force
// balance on the two rim edges, 2 F(delta) z / L = m g, L = sqrt((D/2)^2 + z^2), delta = r - L.
struct RimRest {
  double height, expected, overlap;
};
RimRest rim_rest(const AccuracyScene& sc, const AccuracySetting& st, double tr) {
  const double d = sc.grain_diameter, r = 0.5 * d, D = 0.6 * d;
  const double m = mass(sc), es = effective_youngs_modulus(sc.grain, sc.wall);
  auto excess = [&](double z) {
    const double L = std::sqrt(0.25 * D * D + z * z), delta = r - L;
    const double f = delta > 0 ? (4.0 / 3.0) * es * std::sqrt(r * delta) * delta : 0;
    return 2 * f * z / L - m * sc.gravity;
  };
  double lo = 0.2 * r, hi = std::sqrt(r * r - 0.25 * D * D);  // excess > 0 at lo, < 0 at hi
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    (excess(mid) > 0 ? lo : hi) = mid;
  }
  const double z_star = 0.5 * (lo + hi);
  const double delta_star = r - std::sqrt(0.25 * D * D + z_star * z_star);

  SystemSpec s = base_system(sc, st, tr);
  // Without friction the resting height is unique; with it, the springs hold the grain wherever
  // it came to rest.
  s.grain_material.friction = 0;
  s.wall_material.friction = 0;
  WallSpec f;
  f.type = WallType::floor_with_hole;
  f.name = "floor";
  f.point = {0, 0, 0};
  f.normal = {0, 0, 1};
  f.hole = HoleShape::slot;
  f.hole_diameter = D;
  f.axis_u = {0, 1, 0};
  s.walls = {f};
  s.grains = {grain(1, d, {0, 0, z_star + 0.5 * delta_star})};
  Simulation sim(s);
  // About 500 contact periods: the bounce of the drop has died out by then.
  const double period = 2 * kPi * std::sqrt(m / (2 * es * std::sqrt(r * delta_star)));
  sim.advance(static_cast<long>(std::ceil(500 * period / s.timestep)));
  return {sim.snapshot().position[0][2], z_star, delta_star};
}

// A column of grains rained into a closed box: the packing fraction of its middle and the share
// of its weight that the floor carries (the rest hangs on the side walls, Janssen).
struct Column {
  double packing_fraction, floor_load;
};
Column column(const AccuracyScene& sc, const AccuracySetting& st, double tr, double settle_s,
              unsigned seed = 12345) {
  SystemSpec s = base_system(sc, st, tr);
  const double d = sc.grain_diameter;
  const double side = rain_column(s, d, 5, 12, seed);
  Simulation sim(s);
  sim.advance(static_cast<long>(std::ceil(settle_s / s.timestep)));
  const GrainSnapshot g = sim.snapshot();
  const double phi = middle_packing_fraction(g, d, side);
  double floor_force = 0;
  for (const ContactRecord& c : sim.contacts())
    if (c.id_b < 0 && c.wall == 0) floor_force += c.normal_force[2];
  const double weight = g.id.size() * mass(sc) * sc.gravity;
  return {phi, floor_force / weight};
}

// A quasi-2D silo half the reference width (20.2 d, 600 grains, 55 d high) with the scene's
// grains, gravity and walls, at one setting. The pile only has to be at rest enough for its
// first opening (that avalanche is not counted), so it settles to 1e-4 m g d per grain rather
// than the reference study's 1e-9 J.
Scene small_silo(const AccuracyScene& sc, double orifice, const AccuracySetting& st, double tr,
                 unsigned seed, long avalanches) {
  const double d = sc.grain_diameter;
  const long grains = 600;
  auto material = [](const Material& m) {
    return fmt::format(
        "density = {:.17g}\nyoungs_modulus = {:.17g}\npoisson_ratio = {:.17g}\n"
        "restitution = {:.17g}\nfriction = {:.17g}\n",
        m.density, m.youngs_modulus, m.poisson_ratio, m.restitution, m.friction);
  };
  const std::string toml = fmt::format(
      "[scene]\nkind = \"silo_quasi2d\"\ngrain_diameter = {d:.17g}\norifice_diameter = {D:.17g}\n"
      "width = {w:.17g}\nthickness = {t:.17g}\nheight = {h:.17g}\ngrain_count = {n}\n"
      "gravity = {g:.17g}\nfill_bottom = {fb:.17g}\n"
      "[grain_material]\n{gm}[wall_material]\n{wm}"
      "[protocol]\navalanches = {a}\nseed = {seed}\nsettle_kinetic_energy = {ke:.17g}\n"
      "settle_max_time = 20\nmax_avalanche_time = 20\n"
      "[run]\ntimestep = {dt:.17g}\nforce_timestep = true\nskin = {skin:.17g}\n"
      "rebuild_every = {every}\n",
      fmt::arg("d", d), fmt::arg("D", orifice), fmt::arg("w", 20.2 * d), fmt::arg("t", 1.1 * d),
      fmt::arg("h", 55 * d), fmt::arg("n", grains), fmt::arg("g", sc.gravity),
      fmt::arg("fb", 32 * d), fmt::arg("gm", material(sc.grain)), fmt::arg("wm", material(sc.wall)),
      fmt::arg("a", avalanches), fmt::arg("seed", seed),
      fmt::arg("ke", 1e-4 * grains * mass(sc) * sc.gravity * d),
      fmt::arg("dt", st.dt_over_rayleigh * tr), fmt::arg("skin", st.skin),
      fmt::arg("every", st.rebuild_every));
  return parse_scene(toml, "the accuracy harness's small quasi-2D silo", ".");
}

// A measured mean with its standard error.
struct Estimate {
  double value = NAN, stderr_ = NAN;
};

// Discharge rate (grains/s) of the small silo with an 8 d slot, too wide to clog: fill, settle,
// open, 0.2 s for the flow to establish, then `windows` windows of 0.1 s; the standard error is
// that of the windows' mean.
Estimate discharge_rate(const AccuracyScene& sc, const AccuracySetting& st, double tr,
                        unsigned seed, int windows) {
  const Scene scene = small_silo(sc, 8 * sc.grain_diameter, st, tr, seed, 1);
  SiloSession run(scene);
  SiloDevice& dev = run.dev;
  while (run.proto.state() != ProtocolState::flow) run.proto.advance();
  const double dt = run.sim.timestep();
  const long window = std::lround(0.1 / dt);
  auto run_window = [&] {
    const SiloCounters a = dev.counters();
    for (long done = 0; done < window;) {
      const long n = std::min(window - done, std::max(1L, window / 10));
      dev.advance(n);
      dev.reinject();
      done += n;
    }
    const SiloCounters b = dev.counters();
    return static_cast<double>((b.crossings_down - b.crossings_up) -
                               (a.crossings_down - a.crossings_up)) /
           (window * dt);
  };
  run_window();
  run_window();
  std::vector<double> rates;
  for (int k = 0; k < windows; ++k) rates.push_back(run_window());
  const SampleStatistics r = sample_statistics(rates);
  return {r.mean, r.stderr_};
}

// Mean avalanche size <s> of the small silo with the scene's slot, from the full protocol
// (clog, perturb, relax), over `avalanches` counted avalanches.
struct AvalancheCase {
  Estimate mean;
  double std = NAN;  // of the sizes: the statistical error of 200 avalanches is std / sqrt(200)
};
AvalancheCase mean_avalanche(const AccuracyScene& sc, const AccuracySetting& st, double tr,
                             long avalanches) {
  const double orifice = sc.orifice_diameter > 0 ? sc.orifice_diameter : 3 * sc.grain_diameter;
  const Scene scene = small_silo(sc, orifice, st, tr, 1, avalanches);
  SiloSession run(scene);
  while (run.proto.advance()) {
  }
  // A flow that never clogs ends the protocol without a throw: a failed case like the others.
  if (run.proto.counted() < avalanches)
    throw ProtocolError("the <s> case stopped early: " + run.proto.stop_reason());
  const AvalancheStatistics s = statistics(run.proto.avalanches());
  return {{s.mean, s.stderr_}, s.std};
}

}  // namespace

double rain_column(SystemSpec& s, double d, int nx, int nz, unsigned seed) {
  const double side = nx * 1.2 * d, pitch = side / nx;
  s.domain.min = {-d, -d, -d};
  s.domain.max = {side + d, side + d, (nz + 4) * pitch};
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.04 * d, 0.04 * d);
  std::int64_t id = 1;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < nx; ++j)
      for (int i = 0; i < nx; ++i)
        s.grains.push_back(
            grain_spec(id++, d,
                       {(i + 0.5) * pitch + jitter(rng), (j + 0.5) * pitch + jitter(rng),
                        (k + 0.5) * pitch + 0.5 * d + jitter(rng)}));
  s.walls = {plane_wall({0, 0, 0}, {0, 0, 1}), plane_wall({0, 0, 0}, {1, 0, 0}),
             plane_wall({side, 0, 0}, {-1, 0, 0}), plane_wall({0, 0, 0}, {0, 1, 0}),
             plane_wall({0, side, 0}, {0, -1, 0})};
  return side;
}

double middle_packing_fraction(const GrainSnapshot& g, double d, double side) {
  double top = 0;
  for (const Vec3d& x : g.position) top = std::max(top, x[2]);
  const double z0 = 2 * d, z1 = top - 2 * d;
  int inside = 0;
  for (const Vec3d& x : g.position) inside += (x[2] >= z0 && x[2] < z1) ? 1 : 0;
  return inside * (kPi * d * d * d / 6.0) / (side * side * (z1 - z0));
}

double accuracy_tolerance(const std::string& name) {
  static const std::map<std::string, double> tol = {{"restitution_grain_grain", 0.01},
                                                    {"restitution_grain_wall", 0.01},
                                                    {"contact_time_grain_grain", 0.02},
                                                    {"rolling_5_7", 0.01},
                                                    {"rim_rest", 0.05}};
  const auto it = tol.find(name);
  return it == tol.end() ? 0 : it->second;
}

AccuracyReport run_accuracy(const AccuracyScene& sc, const AccuracyOptions& o) {
  AccuracyReport rep;
  rep.rayleigh_time = rayleigh_time(0.5 * sc.grain_diameter, sc.grain);
  const double tr = rep.rayleigh_time;
  const std::vector<double> dts = o.quick ? std::vector<double>{0.05, 0.1, 0.2, 0.35}
                                          : std::vector<double>{0.02, 0.05, 0.1, 0.2, 0.35, 0.5};
  const std::vector<double> skins =
      o.quick ? std::vector<double>{0.2} : std::vector<double>{0.1, 0.2, 0.4};
  // Settling time of the column: its fall time, several times over.
  const double settle_s = 4 * std::sqrt(26 * sc.grain_diameter / sc.gravity);
  const double v = impact_speed(sc);

  // Reference: the finest step with the middle skin.
  std::map<std::string, double> ref;
  auto timed = [&](const std::function<void()>& f) {
    const auto t0 = Clock::now();
    f();
    return std::chrono::duration<double>(Clock::now() - t0).count();
  };
  struct Measured {
    AccuracySetting st;
    std::map<std::string, std::pair<double, double>> value_and_seconds;
    std::map<std::string, bool> blew_up;
    std::map<std::string, double> value_stderr;  // the silo cases
  };
  // The <s> case is the dearest by far (a clog, t_wait, t_pert and t_relax per avalanche): it
  // runs on fewer steps, the finest of them its reference.
  const std::vector<double> avalanche_dts =
      o.quick ? std::vector<double>{0.1, 0.2} : std::vector<double>{0.05, 0.1, 0.2, 0.35};
  const long avalanches = o.avalanches > 0 ? o.avalanches : (o.quick ? 8 : 40);
  double avalanche_std = NAN;
  const int rate_windows = o.quick ? 10 : 30;  // of 0.1 s of flow
  // One case at one setting: its value and wall time, or a blow-up (infinite error), or a
  // silo that never settles or clogs there (no value, and a note saying so).
  auto measure = [&](Measured& m, const std::string& name, const std::function<double()>& f) {
    double value = std::numeric_limits<double>::quiet_NaN();
    bool blew = false;
    const double secs = timed([&] {
      try {
        value = f();
      } catch (const BlowUpError&) {
        blew = true;
      } catch (const ProtocolError& e) {
        rep.notes.push_back(
            fmt::format("{} at dt = {} t_R: {}", name, m.st.dt_over_rayleigh, e.what()));
      }
    });
    m.value_and_seconds[name] = {value, secs};
    m.blew_up[name] = blew;
  };
  // The column gives two cases from one run: packing fraction and floor load.
  auto measure_column = [&](Measured& m) {
    Column col{NAN, NAN};
    measure(m, "packing_fraction", [&] {
      col = column(sc, m.st, tr, settle_s);
      return col.packing_fraction;
    });
    m.value_and_seconds["floor_load"] = {col.floor_load,
                                         m.value_and_seconds["packing_fraction"].second};
    m.blew_up["floor_load"] = m.blew_up["packing_fraction"];
    return col;
  };
  std::vector<Measured> all;
  for (double dt : dts)
    for (double skin : skins) {
      Measured m;
      m.st = {dt, Runtime::precision(), skin};
      // Micro cases do not depend on the skin (one or two grains): run them once per step.
      if (skin == skins[skins.size() / 2]) {
        Impact gg{NAN, NAN};
        measure(m, "restitution_grain_grain", [&] {
          gg = head_on(sc, m.st, tr, false, v);
          return gg.restitution;
        });
        m.value_and_seconds["contact_time_grain_grain"] = {
            gg.duration, m.value_and_seconds["restitution_grain_grain"].second};
        m.blew_up["contact_time_grain_grain"] = m.blew_up["restitution_grain_grain"];
        measure(m, "restitution_grain_wall",
                [&] { return head_on(sc, m.st, tr, true, v).restitution; });
        measure(m, "rolling_5_7", [&] { return rolling(sc, m.st, tr); });
        RimRest rim{NAN, NAN, NAN};
        measure(m, "rim_rest", [&] {
          rim = rim_rest(sc, m.st, tr);
          return (rim.height - rim.expected) / rim.overlap;
        });
        measure(m, "discharge_rate", [&] {
          const Estimate e = discharge_rate(sc, m.st, tr, 1, rate_windows);
          m.value_stderr["discharge_rate"] = e.stderr_;
          return e.value;
        });
        if (std::find(avalanche_dts.begin(), avalanche_dts.end(), dt) != avalanche_dts.end())
          measure(m, "mean_avalanche", [&] {
            const AvalancheCase a = mean_avalanche(sc, m.st, tr, avalanches);
            m.value_stderr["mean_avalanche"] = a.mean.stderr_;
            if (dt == avalanche_dts.front()) avalanche_std = a.std;
            return a.mean.value;
          });
        if (o.verbose)
          std::fprintf(stderr, "  dt = %.3g t_R: discharge %.1f +- %.1f grains/s%s\n", dt,
                       m.value_and_seconds["discharge_rate"].first,
                       m.value_stderr["discharge_rate"],
                       m.value_and_seconds.count("mean_avalanche")
                           ? fmt::format(", <s> = {:.3g} +- {:.2g} ({} avalanches, {:.0f} s)",
                                         m.value_and_seconds["mean_avalanche"].first,
                                         m.value_stderr["mean_avalanche"], avalanches,
                                         m.value_and_seconds["mean_avalanche"].second)
                                 .c_str()
                           : "");
      }
      const Column col = measure_column(m);
      if (o.verbose)
        std::fprintf(stderr, "  dt = %.3g t_R, skin %.2g d: column %.1f s, phi %.4f, floor %.4f\n",
                     dt, skin, m.value_and_seconds["packing_fraction"].second, col.packing_fraction,
                     col.floor_load);
      all.push_back(m);
    }
  // Rebuild policy: fixed intervals against the displacement trigger, at 0.1 t_R and the middle
  // skin, on the cases with many moving grains (the column's fall, the discharge).
  const std::vector<long> intervals =
      o.quick ? std::vector<long>{20, 200} : std::vector<long>{10, 50, 200, 1000};
  for (long every : intervals) {
    Measured m;
    m.st = {0.1, Runtime::precision(), skins[skins.size() / 2], every};
    const Column col = measure_column(m);
    measure(m, "discharge_rate", [&] {
      const Estimate e = discharge_rate(sc, m.st, tr, 1, rate_windows);
      m.value_stderr["discharge_rate"] = e.stderr_;
      return e.value;
    });
    if (o.verbose)
      std::fprintf(stderr,
                   "  rebuild every %ld steps (0.1 t_R): column %.1f s, phi %.4f, floor %.4f; "
                   "discharge %.1f +- %.1f grains/s (%.1f s)\n",
                   every, m.value_and_seconds["packing_fraction"].second, col.packing_fraction,
                   col.floor_load, m.value_and_seconds["discharge_rate"].first,
                   m.value_stderr["discharge_rate"], m.value_and_seconds["discharge_rate"].second);
    all.push_back(m);
  }
  for (const auto& [name, vs] : all.front().value_and_seconds) ref[name] = vs.first;
  // The middle skin ran the micro cases at the finest step.
  std::map<std::string, double> ref_stderr;
  for (const Measured& m : all)
    if (m.st.dt_over_rayleigh == dts.front() || (m.st.dt_over_rayleigh == avalanche_dts.front() &&
                                                 m.value_and_seconds.count("mean_avalanche")))
      for (const auto& [name, vs] : m.value_and_seconds)
        if (!std::isnan(vs.first) &&
            (name == "mean_avalanche" ? m.st.dt_over_rayleigh == avalanche_dts.front()
                                      : m.st.dt_over_rayleigh == dts.front())) {
          ref[name] = vs.first;
          if (m.value_stderr.count(name)) ref_stderr[name] = m.value_stderr.at(name);
        }

  const double e_gg = sc.grain.restitution, e_gw = sc.wall.restitution;
  for (const Measured& m : all)
    for (const auto& [name, vs] : m.value_and_seconds) {
      AccuracyRow r;
      r.name = name;
      r.setting = m.st;
      r.value = vs.first;
      r.wall_seconds = vs.second;
      r.blew_up = m.blew_up.at(name);
      r.macro = name == "packing_fraction" || name == "floor_load" || name == "discharge_rate" ||
                name == "mean_avalanche";
      if (name == "restitution_grain_grain") {
        r.error = std::fabs(vs.first - e_gg) / e_gg;
        r.error_kind = "relative_to_analytic";
      } else if (name == "restitution_grain_wall") {
        // Grain-wall damping takes the wall's restitution in this engine (SPEC: all e alike).
        r.error = std::fabs(vs.first - e_gw) / e_gw;
        r.error_kind = "relative_to_analytic";
      } else if (name == "rolling_5_7") {
        r.error = std::fabs(vs.first - 5.0 / 7.0) / (5.0 / 7.0);
        r.error_kind = "relative_to_analytic";
      } else if (name == "rim_rest") {
        r.error = std::fabs(vs.first);  // height error over the analytic overlap
        r.error_kind = "relative_to_analytic_overlap";
      } else if (name == "packing_fraction") {
        r.error = std::fabs(vs.first - ref[name]);
        r.error_kind = "absolute_to_finest";
      } else {
        r.error = std::fabs(vs.first - ref[name]) / std::fabs(ref[name]);
        r.error_kind = "relative_to_finest";
        // Both sides of the difference are estimates (the reference itself is 0 +- its own).
        if (m.value_stderr.count(name)) {
          const double a = m.value_stderr.at(name), b = ref_stderr[name];
          r.error_stderr =
              (vs.first == ref[name] ? a : std::sqrt(a * a + b * b)) / std::fabs(ref[name]);
        }
      }
      if (r.blew_up || std::isnan(vs.first)) {
        r.error = std::numeric_limits<double>::infinity();
        r.error_stderr = 0;
      }
      rep.rows.push_back(r);
    }

  // Stability scan: the column and a head-on impact at the fall speed, at steps up to three
  // Rayleigh times; the limit is the largest step before the first blow-up. (Ten times the
  // fall speed would drive the grains of the reference scene 0.4 radii deep: beyond the
  // contact model at any step, which the blow-up watch reports as such.)
  rep.dt_limit_over_rayleigh = 0;
  for (double dt : {0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0}) {
    const AccuracySetting st{dt, Runtime::precision(), 0.2};
    if (dt < dts.back()) continue;  // the grid itself ran up to its largest step
    bool ok = true;
    try {
      column(sc, st, tr, 0.25 * settle_s);
      const Impact fast = head_on(sc, st, tr, false, v);
      ok = std::isfinite(fast.restitution) && fast.restitution < 1.5;
    } catch (const BlowUpError&) {
      ok = false;
    }
    if (o.verbose)
      std::fprintf(stderr, "  stability: dt = %.3g t_R %s\n", dt, ok ? "ran clean" : "blew up");
    if (!ok) break;
    rep.dt_limit_over_rayleigh = dt;
  }

  // The macro cases' statistical error: the column at the reference setting, other seeds.
  {
    const AccuracySetting st{dts.front(), Runtime::precision(), skins[skins.size() / 2]};
    std::vector<double> phi{ref["packing_fraction"]}, load{ref["floor_load"]};
    for (unsigned seed : {7u, 8u, 9u}) {
      const Column c = column(sc, st, tr, settle_s, seed);
      phi.push_back(c.packing_fraction);
      load.push_back(c.floor_load / ref["floor_load"]);  // relative, as its error is
    }
    load[0] = 1.0;
    auto spread = [](const std::vector<double>& x) { return sample_statistics(x).std; };
    rep.seed_spread["packing_fraction"] = spread(phi);
    rep.seed_spread["floor_load"] = spread(load);
    std::vector<double> rate{1.0};
    for (unsigned seed : {2u, 3u})
      rate.push_back(discharge_rate(sc, st, tr, seed, rate_windows).value / ref["discharge_rate"]);
    rep.seed_spread["discharge_rate"] = spread(rate);
    if (o.verbose)
      std::fprintf(stderr,
                   "  seed-to-seed spread at the reference: phi %.4f, floor load %.4f, discharge "
                   "rate %.4f\n",
                   rep.seed_spread["packing_fraction"], rep.seed_spread["floor_load"],
                   rep.seed_spread["discharge_rate"]);
  }
  for (const AccuracyRow& r : rep.rows)
    rep.tolerance[r.name] = r.macro ? 2 * rep.seed_spread[r.name] : accuracy_tolerance(r.name);
  // <s>: what a sweep point of 200 avalanches resolves, relative.
  rep.tolerance["mean_avalanche"] = avalanche_std / std::sqrt(200.0) / ref["mean_avalanche"];

  // Recommendation: the largest step (cost goes as 1/dt) at which every case is within its
  // tolerance, then the skin with the cheapest column there.
  std::map<double, bool> step_ok;
  for (const AccuracyRow& r : rep.rows) {
    if (r.setting.rebuild_every != 0) continue;  // the policy rows: reported, not recommended
    auto [it, fresh] = step_ok.insert({r.setting.dt_over_rayleigh, true});
    // The silo cases are estimates: <s> from tens of avalanches cannot resolve the 200-avalanche
    // error, nor a second of flow the seed spread of the discharge rate. A step passes when it is
    // within the tolerance or within two standard errors of its difference from the reference.
    const bool within = r.error <= rep.tolerance[r.name] || r.error <= 2 * r.error_stderr;
    it->second = it->second && within;
  }
  double best_dt = dts.front();
  for (const auto& [dt, ok] : step_ok)
    if (ok) best_dt = std::max(best_dt, dt);
  double best_seconds = std::numeric_limits<double>::infinity();
  rep.recommended = {best_dt, Runtime::precision(), skins[skins.size() / 2]};
  for (const AccuracyRow& r : rep.rows)
    if (r.name == "packing_fraction" && r.setting.dt_over_rayleigh == best_dt &&
        r.setting.rebuild_every == 0 && r.wall_seconds < best_seconds) {
      best_seconds = r.wall_seconds;
      rep.recommended = r.setting;
    }
  // What the fixed intervals cost and save against the displacement trigger at 0.1 t_R.
  {
    std::map<long, std::pair<bool, double>> policy;  // interval: all within, seconds
    for (const AccuracyRow& r : rep.rows) {
      if (r.setting.dt_over_rayleigh != 0.1 || r.setting.skin != skins[skins.size() / 2] ||
          (r.name != "packing_fraction" && r.name != "discharge_rate" && r.name != "floor_load"))
        continue;
      auto& [ok, secs] = policy.insert({r.setting.rebuild_every, {true, 0.0}}).first->second;
      ok = ok && (r.error <= rep.tolerance[r.name] || r.error <= 2 * r.error_stderr);
      if (r.name != "floor_load") secs += r.wall_seconds;  // it shares the column's time
    }
    std::string line =
        "rebuild policy at 0.1 t_R (column + discharge wall seconds, all within "
        "tolerance?):";
    for (const auto& [every, v] : policy)
      line +=
          fmt::format(" {} {:.3g} s {};",
                      every == 0 ? std::string("on displacement") : fmt::format("every {}", every),
                      v.second, v.first ? "yes" : "NO");
    rep.notes.push_back(line);
  }
  rep.notes.insert(
      rep.notes.begin(),
      {"recommended: the largest dt/t_R of the grid at which every case is within its tolerance "
       "(micro cases: fixed; column and discharge rate: twice their seed-to-seed spread; <s>: the "
       "statistical error of 200 avalanches; the silo cases also pass within two standard errors "
       "of their measured difference, which is what they resolve), then the skin with "
       "the cheapest column at that step",
       fmt::format("precision: this build's ({}); the reference is the finest step of this build, "
                   "so a float build is measured against its own finest step: compare builds "
                   "with perf/accuracy/precision.sh",
                   Runtime::precision()),
       fmt::format("silo cases on a quasi-2D silo of 600 grains, 20.2 d wide: discharge rate with "
                   "an 8 d slot over {} s of flow; <s> with a {:.3g} d slot over {} avalanches per "
                   "step, which resolves it to 2 standard errors, not to the 200-avalanche error",
                   0.1 * rate_windows,
                   (sc.orifice_diameter > 0 ? sc.orifice_diameter : 3 * sc.grain_diameter) /
                       sc.grain_diameter,
                   avalanches)});
  return rep;
}

void write_accuracy(const std::string& dir, const AccuracyReport& rep) {
  fs::create_directories(dir);
  std::string csv =
      "case,dt_over_rayleigh,precision,skin,rebuild_every,wall_seconds,value,error,error_stderr,"
      "error_kind,tolerance,macro\n";
  for (const AccuracyRow& r : rep.rows)
    csv += fmt::format("{},{},{},{},{},{:.6g},{:.10g},{:.6g},{:.6g},{},{},{}\n", r.name,
                       r.setting.dt_over_rayleigh, r.setting.precision, r.setting.skin,
                       r.setting.rebuild_every, r.wall_seconds, r.value, r.error, r.error_stderr,
                       r.error_kind, rep.tolerance.at(r.name), r.macro ? 1 : 0);
  write_text_atomically((fs::path(dir) / "accuracy.csv").string(), csv);
  nlohmann::json j{{"dt_over_rayleigh", rep.recommended.dt_over_rayleigh},
                   {"precision", rep.recommended.precision},
                   {"skin", rep.recommended.skin},
                   {"rebuild_every", rep.recommended.rebuild_every},
                   {"dt_limit_over_rayleigh", rep.dt_limit_over_rayleigh},
                   {"rayleigh_time", rep.rayleigh_time},
                   {"tolerance", rep.tolerance},
                   {"seed_spread", rep.seed_spread},
                   {"notes", rep.notes}};
  write_json_atomically((fs::path(dir) / "recommended.json").string(), j);
}

}  // namespace silodem

namespace silodem {
extern const char* const kDefaultSceneToml;

int run_accuracy_command(const std::string& scene_path, const std::vector<std::string>& overrides,
                         const std::string& out_dir, bool quick, bool quiet) {
  const Scene scene =
      scene_path.empty()
          ? parse_scene(kDefaultSceneToml, "silo/scenes/quasi2d.toml (built in)", ".", overrides)
          : load_scene(scene_path, overrides);
  AccuracyScene a;
  a.grain = scene.system.grain_material;
  a.wall = scene.system.wall_material;
  if (scene.is_silo) {
    a.grain_diameter = scene.silo.geometry.grain_diameter;
    a.gravity = scene.silo.geometry.gravity;
    a.height = scene.silo.geometry.height;
    if (scene.silo.geometry.kind == SiloKind::quasi2d)
      a.orifice_diameter = scene.silo.geometry.orifice_diameter;
  } else {
    a.grain_diameter = 0;
    for (const GrainSpec& g : scene.system.grains)
      a.grain_diameter = std::max(a.grain_diameter, g.diameter);
    const Vec3d& g = scene.system.gravity;
    a.gravity = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (!(a.gravity > 0))
      throw std::invalid_argument(
          "scene.gravity: the accuracy cases need gravity (they rest "
          "and roll under it); this scene has none");
    a.height = scene.system.domain.max[2] - scene.system.domain.min[2];
  }
  if (!quiet)
    std::fprintf(stderr,
                 "silodem accuracy: d = %.4g m, E = %.3g Pa, rho = %.4g kg/m^3, g = %.4g m/s^2 "
                 "(%s)%s\n",
                 a.grain_diameter, a.grain.youngs_modulus, a.grain.density, a.gravity,
                 scene.source.c_str(), quick ? ", quick" : "");
  AccuracyOptions o;
  o.quick = quick;
  o.verbose = !quiet;
  const AccuracyReport rep = run_accuracy(a, o);
  write_accuracy(out_dir, rep);
  const ScriptResult plotted = run_shipped_script("plots/plot_accuracy.py", {out_dir});
  if (!quiet)
    std::fprintf(
        stderr,
        "silodem accuracy: recommended dt = %.3g t_R (%.4g s), skin %.2g d; stable up to "
        "%.3g t_R; %s/accuracy.csv, recommended.json%s\n",
        rep.recommended.dt_over_rayleigh, rep.recommended.dt_over_rayleigh * rep.rayleigh_time,
        rep.recommended.skin, rep.dt_limit_over_rayleigh, out_dir.c_str(),
        plotted.ok ? ", accuracy.png"
                   : (" (no plot: " + plotted.error + "; run " + plotted.command + ")").c_str());
  return 0;
}

}  // namespace silodem
