// Benchmark: particle-steps per second of a gravity-settled packing (3D-silo grains: d = 0.092
// m, rho = 2500, E = 1e8, dt = 1e-4 s as in the LIGGGHTS 3D deck). Grains start on a loose,
// strongly jittered cubic lattice (spacing 1.2 d) over a floor, periodic in x and y, and
// collapse under gravity into a random packing before timing starts.
//
//   silodem_bench_packing [--grains N] [--settle-steps S] [--steps T] [--skin F] [--repeat R]
//                         [--profile] [--friction MU] [--replicas K] [--orifice X]
//                         [--flow-steps F] [--silo-hooks] [--side-walls [--periodic 0|1]]
//                         [--fused | --unfused]
//
// --friction: of grains and walls (default 0.5); 0 selects the frictionless kernels (no
// tangential springs at all), a tiny value (1e-12) runs the frictional kernels on a scene
// with no friction to speak of, which is what a kernel without the compile-time variant does.
// --replicas: K copies of the packing as one ensemble (kernels/engine.hpp), N grains each.
// --orifice: a discharging silo. The floor gets a circular orifice of X grain diameters at the
// centre of the footprint, closed while the packing settles, then opened; grains fall 20 d
// onto a bin floor below. The timed repeats start after --flow-steps more steps (default
// 3000, 0.3 s), when the flow out of the orifice has set in.
// --silo-hooks: the drift's silo variant (crossing counts, re-injection list, perturbation
// test), with a detection plane 1 d below the floor and the re-injection plane below the
// domain: the discharge counts its crossings, nothing else changes.
// --side-walls: four plane walls around the footprint instead of periodic sides, with a
// margin of 2 d to the domain's edges; --periodic 1 keeps x and y periodic all the same (no
// pair is ever closer than 5 d across the edge), so the minimum-image pair kernel runs on the
// same physics as the plain one (--periodic 0, the default with side walls).
// --fused, --unfused: a step's gather and the next step's kick-drift in one pass or two
// (run.kick_drift "fused", "apart"; default "auto", SystemSpec::drift_fusion): the same
// trajectory, for what the fusion gains.
//
// Prints one line per repeat and a JSON line with the median, for perf/RESULTS.md.
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "kernels/engine.hpp"
#include "kernels/kernel_timer.hpp"

namespace {

struct Options {
  long grains = 16000;
  long settle_steps = 15000;
  long steps = 2000;
  double skin = 0.2;  // diameters
  int repeat = 3;
  bool profile = false;  // time per kernel (fenced), after the timed repeats
  double friction = 0.5;
  int replicas = 1;
  double orifice = 0;  // grain diameters; 0: a plain floor
  long flow_steps = 3000;
  bool silo_hooks = false;
  bool side_walls = false;
  int periodic = -1;  // x and y; -1: periodic unless there are side walls
  silodem::DriftFusion fusion = silodem::DriftFusion::automatic;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "missing value after %s\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--grains")
      o.grains = std::atol(next());
    else if (a == "--settle-steps")
      o.settle_steps = std::atol(next());
    else if (a == "--steps")
      o.steps = std::atol(next());
    else if (a == "--skin")
      o.skin = std::atof(next());
    else if (a == "--repeat")
      o.repeat = std::atoi(next());
    else if (a == "--profile")
      o.profile = true;
    else if (a == "--friction")
      o.friction = std::atof(next());
    else if (a == "--replicas")
      o.replicas = std::max(1, std::atoi(next()));
    else if (a == "--orifice")
      o.orifice = std::atof(next());
    else if (a == "--flow-steps")
      o.flow_steps = std::atol(next());
    else if (a == "--silo-hooks")
      o.silo_hooks = true;
    else if (a == "--side-walls")
      o.side_walls = true;
    else if (a == "--periodic")
      o.periodic = std::atoi(next());
    else if (a == "--unfused")
      o.fusion = silodem::DriftFusion::apart;
    else if (a == "--fused")
      o.fusion = silodem::DriftFusion::fused;
    else {
      std::fprintf(stderr, "unknown option %s\n", a.c_str());
      std::exit(2);
    }
  }
  if (o.periodic != -1 && (!o.side_walls || (o.periodic != 0 && o.periodic != 1))) {
    std::fprintf(stderr, "--periodic takes 0 or 1, with --side-walls (got %d)\n", o.periodic);
    std::exit(2);
  }
  if (o.periodic == -1) o.periodic = o.side_walls ? 0 : 1;
  if (o.orifice < 0 || o.flow_steps < 0) {
    std::fprintf(stderr, "--orifice and --flow-steps must be at least 0 (got %g, %ld)\n", o.orifice,
                 o.flow_steps);
    std::exit(2);
  }
  return o;
}

constexpr double kBinDepth = 20;  // grain diameters from the silo floor down to the bin floor

silodem::SystemSpec packing(const Options& o) {
  using namespace silodem;
  const double d = 0.092, s = 1.2 * d;
  // Footprint n x n, height twice the width: a silo-like column.
  const long n = std::max(3L, static_cast<long>(std::lround(std::cbrt(o.grains / 2.0))));
  const long layers = (o.grains + n * n - 1) / (n * n);
  SystemSpec sys;
  sys.grain_material = {2500.0, 1e8, 0.3, 0.9, o.friction};
  sys.wall_material = sys.grain_material;
  sys.gravity = {0, 0, -9.81};
  sys.drift_fusion = o.fusion;
  // The hole test is not a minimum image: the orifice must stay a grain clear of the
  // footprint's periodic edges.
  if (o.orifice > 0 && o.orifice * d > n * s - 2 * d) {
    std::fprintf(stderr,
                 "--orifice %g: the footprint of %ld grains is %.3g d wide, so at most %.3g\n",
                 o.orifice, o.grains, n * s / d, n * s / d - 2);
    std::exit(2);
  }
  const double bin = o.orifice > 0 ? kBinDepth * d : 0;
  const double margin = o.side_walls ? 2 * d : 0;
  sys.domain.min = {-margin, -margin, o.orifice > 0 ? -bin - 2 * d : 0};
  sys.domain.max = {n * s + margin, n * s + margin, (layers + 4) * s};
  sys.domain.periodic = {o.periodic == 1, o.periodic == 1, false};
  sys.timestep = 1e-4;
  sys.skin = o.skin * d;
  // The packing's floor, or with an orifice the bin's floor under the silo's.
  WallSpec floor;
  floor.type = WallType::plane;
  floor.name = o.orifice > 0 ? "bin_floor" : "floor";
  floor.point = {0, 0, o.orifice > 0 ? -bin : 0};
  floor.normal = {0, 0, 1};
  sys.walls = {floor};
  if (o.orifice > 0) {
    WallSpec silo_floor;
    silo_floor.type = WallType::floor_with_hole;
    silo_floor.name = "silo_floor";
    silo_floor.point = {0.5 * n * s, 0.5 * n * s, 0};
    silo_floor.normal = {0, 0, 1};
    silo_floor.hole = HoleShape::circle;
    silo_floor.hole_diameter = o.orifice * d;
    silo_floor.open = false;
    sys.walls.insert(sys.walls.begin(), silo_floor);
  }
  if (o.side_walls) {
    auto side = [&](const char* name, Vec3d point, Vec3d normal) {
      WallSpec w;
      w.type = WallType::plane;
      w.name = name;
      w.point = point;
      w.normal = normal;
      sys.walls.push_back(w);
    };
    side("x_low", {0, 0, 0}, {1, 0, 0});
    side("x_high", {n * s, 0, 0}, {-1, 0, 0});
    side("y_low", {0, 0, 0}, {0, 1, 0});
    side("y_high", {0, n * s, 0}, {0, -1, 0});
  }
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> jitter(-0.095 * d, 0.095 * d);
  for (long k = 0; k < o.grains; ++k) {
    const long ix = k % n, iy = (k / n) % n, iz = k / (n * n);
    GrainSpec g;
    g.id = k;
    g.diameter = d;
    g.position = {(ix + 0.5) * s + jitter(rng), (iy + 0.5) * s + jitter(rng),
                  (iz + 0.5) * s + jitter(rng)};
    sys.grains.push_back(g);
  }
  return sys;
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  const Options o = parse(argc, argv);
  silodem::Engine eng(std::vector<silodem::SystemSpec>(o.replicas, packing(o)));
  const long grains = o.grains * o.replicas;
  if (o.silo_hooks)
    for (int r = 0; r < o.replicas; ++r)
      eng.enable_silo(r, {-0.092, -(kBinDepth + 10) * 0.092});  // the domain ends at -22 d
  eng.advance(o.settle_steps);
  if (o.orifice > 0) {
    for (int r = 0; r < o.replicas; ++r) eng.set_orifice_open(r, true);
    eng.advance(o.flow_steps);
  }
  Kokkos::fence();
  const auto contacts = eng.contacts();
  long pair_contacts = 0;
  for (const auto& c : contacts) pair_contacts += c.id_b >= 0;
  std::vector<double> rates;
  for (int r = 0; r < o.repeat; ++r) {
    const long rebuilds0 = eng.rebuild_count();
    const auto t0 = std::chrono::steady_clock::now();
    eng.advance(o.steps);
    Kokkos::fence();
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double rate = static_cast<double>(grains) * o.steps / sec;
    rates.push_back(rate);
    std::printf(
        "repeat %d: %ld grains x %ld steps in %.3f s = %.4g particle-steps/s (%.4g ms/step, "
        "%ld rebuilds)",
        r, grains, o.steps, sec, rate, 1e3 * sec / o.steps, eng.rebuild_count() - rebuilds0);
    if (o.orifice > 0) {
      long below = 0, moving = 0;
      for (int k = 0; k < o.replicas; ++k) {
        const auto m = eng.motion(k);
        for (size_t i = 0; i < m.position.size(); ++i) {
          const auto& v = m.velocity[i];
          below += m.position[i][2] < 0;
          moving += v[0] * v[0] + v[1] * v[1] + v[2] * v[2] > 0.01;
        }
      }
      std::printf(", %ld grains through the orifice, %ld moving faster than 0.1 m/s", below,
                  moving);
    }
    if (o.silo_hooks) {
      long long down = 0;
      for (int k = 0; k < o.replicas; ++k) down += eng.silo_counters(k).crossings_down;
      std::printf(", %lld crossings of the detection plane", down);
    }
    std::printf("\n");
  }
  if (o.profile) {
    silodem::perf::KernelTimer::enable();
    eng.advance(o.steps);
    std::printf("time per kernel over %ld more steps (fenced), per step:\n", o.steps);
    silodem::perf::KernelTimer::report(stdout, o.steps * 1e-6, "us");
  }
  std::sort(rates.begin(), rates.end());
  const double median = rates[rates.size() / 2];
  std::printf(
      "{\"benchmark\": \"packing\", \"backend\": \"%s\", \"concurrency\": %d, \"grains\": %ld, "
      "\"steps\": %ld, \"skin_d\": %.3g, \"contacts_per_grain\": %.3f, \"list_pairs_per_grain\": "
      "%.3f, \"friction\": %.3g, \"replicas\": %d, \"median_particle_steps_per_second\": %.5g, "
      "\"max_particle_steps_per_second\": %.5g, \"orifice_d\": %.3g, \"silo_hooks\": %d, "
      "\"side_walls\": %d, \"periodic\": %d, \"fused\": %d}\n",
      silodem::ExecSpace::name(), silodem::ExecSpace().concurrency(), grains, o.steps, o.skin,
      2.0 * pair_contacts / grains, static_cast<double>(eng.neighbor_list().pairs) / grains,
      o.friction, o.replicas, median, rates.back(), o.orifice, o.silo_hooks ? 1 : 0,
      o.side_walls ? 1 : 0, o.periodic, eng.fuse_now() ? 1 : 0);
  return 0;
}
