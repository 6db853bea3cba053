// Small builders shared by the engine tests.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <utility>

#include "kernels/engine.hpp"
#include "kernels/system.hpp"

namespace silodem::testing {

constexpr double kPi = 3.14159265358979323846;

inline double mass_of(double d, const Material& m) {
  return m.density * kPi * d * d * d / 6.0;
}

inline double norm(const Vec3d& v) {
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

// A scene with no grains, no walls, no gravity, a 1 m box and one material for everything.
inline SystemSpec empty_system(double restitution = 0.9, double friction = 0.5) {
  SystemSpec s;
  s.domain.min = {-0.5, -0.5, -0.5};
  s.domain.max = {0.5, 0.5, 0.5};
  s.gravity = {0, 0, 0};
  s.grain_material = {1500.0, 1e8, 0.3, restitution, friction};
  s.wall_material = s.grain_material;
  s.skin = 0.001;
  s.timestep = 1e-6;
  return s;
}

inline GrainSpec grain(std::int64_t id, double d, Vec3d x, Vec3d v = {0, 0, 0},
                       Vec3d w = {0, 0, 0}) {
  return grain_spec(id, d, x, v, w);
}

inline WallSpec plane(Vec3d point, Vec3d normal) {
  return plane_wall(point, normal);
}

// A square box open at the top: the floor z = 0 and four side walls at x, y = 0 and `width`,
// in that order (the order of the wall sums).
inline std::vector<WallSpec> open_box(double width) {
  return {plane({0, 0, 0}, {0, 0, 1}), plane({0, 0, 0}, {1, 0, 0}),
          plane({width, 0, 0}, {-1, 0, 0}), plane({0, 0, 0}, {0, 1, 0}),
          plane({0, width, 0}, {0, -1, 0})};
}

// A horizontal floor at `centre` (normal up) with a circular hole of diameter `width`, or a
// slot of that width running along y.
inline WallSpec floor_with_hole(Vec3d centre, HoleShape hole, double width) {
  WallSpec w;
  w.type = WallType::floor_with_hole;
  w.name = "floor";
  w.point = centre;
  w.normal = {0, 0, 1};
  w.hole = hole;
  w.hole_diameter = width;
  w.axis_u = {0, 1, 0};
  return w;
}

// Random non-overlapping grains in [lo, hi]^3 (rejection sampling, fixed seed).
inline std::vector<GrainSpec> random_gas(int n, double d_min, double d_max, Vec3d lo, Vec3d hi,
                                         double speed, unsigned seed,
                                         std::array<bool, 3> periodic = {false, false, false}) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<GrainSpec> out;
  int attempts = 0;
  while (static_cast<int>(out.size()) < n) {
    if (++attempts > 1000000) throw std::runtime_error("random_gas: box too full");
    const double d = d_min + (d_max - d_min) * u(rng);
    Vec3d x;
    for (int a = 0; a < 3; ++a) {
      const double margin = periodic[a] ? 0.0 : 0.5 * d;
      x[a] = lo[a] + margin + (hi[a] - lo[a] - 2 * margin) * u(rng);
    }
    bool ok = true;
    for (const GrainSpec& o : out) {
      double r2 = 0;
      for (int a = 0; a < 3; ++a) {
        double dx = x[a] - o.position[a];
        if (periodic[a]) {
          const double L = hi[a] - lo[a];
          dx -= L * std::nearbyint(dx / L);
        }
        r2 += dx * dx;
      }
      const double c = 0.5 * (d + o.diameter);
      if (r2 < c * c) {
        ok = false;
        break;
      }
    }
    if (!ok) continue;
    Vec3d v{speed * g(rng), speed * g(rng), speed * g(rng)};
    out.push_back(grain(static_cast<std::int64_t>(out.size()) * 7 + 3, d, x, v));
  }
  return out;
}

// Pair springs keyed by (smaller id, larger id).
inline std::map<std::pair<std::int64_t, std::int64_t>, Vec3d> pair_springs(const Engine& e) {
  std::map<std::pair<std::int64_t, std::int64_t>, Vec3d> m;
  for (const ContactRecord& c : e.contacts())
    if (c.id_b >= 0) m[{std::min(c.id_a, c.id_b), std::max(c.id_a, c.id_b)}] = c.tangential_spring;
  return m;
}

// The same grains in the same order with bitwise the same motion (and forces, if asked).
inline ::testing::AssertionResult same_grains(const GrainSnapshot& a, const GrainSnapshot& b,
                                              bool forces = false) {
  if (a.id != b.id) return ::testing::AssertionFailure() << "not the same grains in the same order";
  for (size_t i = 0; i < a.id.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const char* what = a.position[i][k] != b.position[i][k]                   ? "position"
                         : a.velocity[i][k] != b.velocity[i][k]                 ? "velocity"
                         : a.angular_velocity[i][k] != b.angular_velocity[i][k] ? "angular velocity"
                         : forces && a.force[i][k] != b.force[i][k]             ? "force"
                                                                                : nullptr;
      if (what)
        return ::testing::AssertionFailure()
               << what << " of grain " << a.id[i] << ", component " << k << ", differs";
    }
  return ::testing::AssertionSuccess();
}

// The same snapshot with its grains in id order: for comparing runs whose sorts differ.
inline GrainSnapshot by_id(const GrainSnapshot& s) {
  std::vector<size_t> order(s.id.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return s.id[a] < s.id[b]; });
  GrainSnapshot out = s;
  for (size_t k = 0; k < order.size(); ++k) {
    const size_t i = order[k];
    out.id[k] = s.id[i];
    out.radius[k] = s.radius[i];
    out.position[k] = s.position[i];
    out.velocity[k] = s.velocity[i];
    out.angular_velocity[k] = s.angular_velocity[i];
    out.force[k] = s.force[i];
    out.torque[k] = s.torque[i];
    out.replica[k] = s.replica[i];
  }
  return out;
}

// Sets a Kokkos Tools callback for its lifetime and puts back the one before, which it also
// leaves in `chained` so that the new callback can pass calls on (a tool loaded with
// KOKKOS_TOOLS_LIBS keeps getting them), on every path out of a test.
template <class Callback>
class ScopedToolCallback {
 public:
  ScopedToolCallback(Callback mine, Callback current, void (*set)(Callback), Callback& chained)
      : set_(set), previous_(current) {
    chained = current;
    set_(mine);
  }
  ~ScopedToolCallback() { set_(previous_); }
  ScopedToolCallback(const ScopedToolCallback&) = delete;
  ScopedToolCallback& operator=(const ScopedToolCallback&) = delete;

 private:
  void (*set_)(Callback);
  Callback previous_;
};

}  // namespace silodem::testing
