// Long-run stress test (issue 4): a settled packing held for many steps must not drift. A
// column of quasi-2D-silo grains (d = 0.01 m, rho = 1500, E = 1e8, e = 0.9, mu = 0.5) is
// rained into a closed box and settled, then run for --steps more steps at the automatic step;
// every --every steps the packing fraction of its middle, the mean and top heights, the
// kinetic energy and the fastest grain are printed. A creeping or blowing-up pile shows as a
// trend in the heights or a rising kinetic energy.
//
//   silodem_long_run [--steps 10000000] [--every 1000000] [--grains-per-layer 5] [--layers 12]
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "host/timestep.hpp"
#include "kernels/engine.hpp"
#include "host/accuracy.hpp"

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  long steps = 10000000, every = 1000000;
  int nx = 5, nz = 12;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--steps") steps = std::atol(argv[i + 1]);
    else if (a == "--every") every = std::atol(argv[i + 1]);
    else if (a == "--grains-per-layer") nx = std::atoi(argv[i + 1]);
    else if (a == "--layers") nz = std::atoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  using namespace silodem;
  const double d = 0.01;
  SystemSpec s;
  s.grain_material = {1500, 1e8, 0.3, 0.9, 0.5};
  s.wall_material = s.grain_material;
  s.gravity = {0, 0, -9.81};
  const double side = rain_column(s, d, nx, nz, 1);
  s.skin = 0.2 * d;
  const TimestepReport ts = resolve_timestep(s, 0, false);
  s.timestep = ts.timestep;
  Engine eng(s);
  const long settle = static_cast<long>(4 * std::sqrt(26 * d / 9.81) / s.timestep);
  eng.advance(settle);
  std::printf("{\"grains\": %zu, \"timestep\": %.6g, \"dt_over_rayleigh\": %.4g, \"settle_steps\": %ld}\n",
              s.grains.size(), s.timestep, s.timestep / ts.rayleigh_time, settle);
  const auto t0 = std::chrono::steady_clock::now();
  for (long done = 0; done <= steps; done += every) {
    if (done > 0) eng.advance(every);
    const GrainSnapshot g = eng.snapshot();
    double top = 0, mean = 0, vmax = 0;
    for (size_t q = 0; q < g.id.size(); ++q) {
      top = std::max(top, g.position[q][2]);
      mean += g.position[q][2] / g.id.size();
      const auto& v = g.velocity[q];
      vmax = std::max(vmax, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
    }
    const double phi = middle_packing_fraction(g, d, side);
    const double wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("{\"step\": %ld, \"packing_fraction\": %.6f, \"mean_height\": %.9f, "
                "\"top_height\": %.9f, \"kinetic_energy\": %.4g, \"max_speed\": %.4g, "
                "\"wall_seconds\": %.1f}\n",
                done, phi, mean, top, eng.kinetic_energy(), vmax, wall_s);
    std::fflush(stdout);
  }
  return 0;
}
