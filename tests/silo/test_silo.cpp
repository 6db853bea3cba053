// Silo scenes on the real engine (through the Kokkos-free facade): geometry, filling,
// re-injection.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <string>

#include <fmt/format.h>

#include "host/protocol.hpp"
#include "host/scene.hpp"
#include "host/silo_device.hpp"

namespace silodem {
namespace {

// A tiny quasi-2D silo that flows (D/d = 5) and runs fast (g = 98, short perturbation).
const char* kTiny = R"(
[scene]
kind = "silo_quasi2d"
grain_diameter = 0.01
orifice_diameter = 0.05
width = 0.12
height = 0.3
grain_count = 200
gravity = 98.1
fill_bottom = 0.15
[protocol]
avalanches = 3
t_pert = 0.1
settle_kinetic_energy = 1e-6
fill_interval = 0.005
[run]
timestep = 1e-5
)";

TEST(SiloScene, DefaultsFollowTheSpec) {
  const Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  ASSERT_TRUE(sc.is_silo);
  const double d = 0.01, g = 98.1;
  EXPECT_NEAR(sc.silo.protocol.t_wait, 10 * std::sqrt(0.05 / g), 1e-12);
  EXPECT_NEAR(sc.silo.protocol.t_relax, std::sqrt(12 * d / g), 1e-12);
  EXPECT_NEAR(sc.silo.perturb_velocity, 6 * d / 0.1, 1e-12);
  EXPECT_NEAR(sc.silo.perturb_width, 20 * d, 1e-12);
  EXPECT_NEAR(sc.silo.perturb_height, 6 * d, 1e-12);
  EXPECT_NEAR(sc.silo.geometry.thickness, 1.1 * d, 1e-12);
  // SPEC §3's quasi-2D silo and §2's materials when a scene gives nothing but its kind.
  const Scene s2 = parse_scene("[scene]\nkind = \"silo_quasi2d\"\n", "2d.toml", ".");
  const SiloGeometry& q = s2.silo.geometry;
  EXPECT_DOUBLE_EQ(q.grain_diameter, 0.01);
  EXPECT_NEAR(q.width, 40.2 * 0.01, 1e-12);
  EXPECT_NEAR(q.height, 65.0 * 0.01, 1e-12);
  EXPECT_NEAR(q.thickness, 1.1 * 0.01, 1e-12);
  EXPECT_EQ(s2.silo.protocol.grain_count, 2500);
  EXPECT_DOUBLE_EQ(s2.silo.protocol.settle_kinetic_energy, 1e-9);
  const Material& gm = s2.system.grain_material;
  const Material& wm = s2.system.wall_material;
  EXPECT_DOUBLE_EQ(gm.density, 1500);
  EXPECT_DOUBLE_EQ(gm.youngs_modulus, 1e8);
  EXPECT_DOUBLE_EQ(gm.poisson_ratio, 0.3);
  EXPECT_DOUBLE_EQ(gm.restitution, 0.9);
  EXPECT_DOUBLE_EQ(gm.friction, 0.5);
  EXPECT_DOUBLE_EQ(wm.youngs_modulus, 1e8);
  EXPECT_DOUBLE_EQ(wm.poisson_ratio, 0.3);
  EXPECT_DOUBLE_EQ(wm.restitution, 0.9);
  EXPECT_DOUBLE_EQ(wm.friction, 0.5);
  const Scene s3 = parse_scene("[scene]\nkind = \"silo3d\"\n", "3d.toml", ".");
  EXPECT_NEAR(s3.silo.geometry.width, 21.7 * 0.092, 1e-12);
  EXPECT_NEAR(s3.silo.geometry.height, 65.2 * 0.092, 1e-12);
  EXPECT_EQ(s3.silo.protocol.grain_count, 16000);
  EXPECT_DOUBLE_EQ(s3.system.grain_material.density, 2500);
  EXPECT_DOUBLE_EQ(s3.silo.geometry.grain_diameter, 0.092);
  EXPECT_DOUBLE_EQ(s3.system.wall_material.youngs_modulus, 1e8);
}

std::string error_of(const std::string& text) {
  try {
    parse_scene(text, "bad.toml", ".");
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

TEST(SiloScene, BadInputIsRefusedBeforeAnythingRuns) {
  const std::string base = kTiny;
  auto with = [&](const std::string& from, const std::string& to) {
    std::string t = base;
    t.replace(t.find(from), from.size(), to);
    return error_of(t);
  };
  EXPECT_NE(
      with("orifice_diameter = 0.05", "orifice_diameter = 0.2").find("scene.orifice_diameter"),
      std::string::npos);
  EXPECT_NE(with("grain_count = 200", "grain_count = 5000").find("random close packing"),
            std::string::npos);
  EXPECT_NE(with("gravity = 98.1", "gravity = 0").find("scene.gravity"), std::string::npos);
  EXPECT_NE(with("avalanches = 3", "avalanches = 0").find("protocol.avalanches"),
            std::string::npos);
  EXPECT_NE(with("t_pert = 0.1", "t_pert = 0.1\nperturb_width = 0.03").find("contain the orifice"),
            std::string::npos);
  EXPECT_NE(with("t_pert = 0.1", "t_pert = 0.1\nt_wiat = 1").find("unknown key 'protocol.t_wiat'"),
            std::string::npos);
  EXPECT_NE(with("height = 0.3", "height = 0.3\nduration = 1").find("unknown key 'scene.duration'"),
            std::string::npos);
  const std::string timeout = with("t_pert = 0.1", "t_pert = 0.1\nsettle_timeout = \"wait\"");
  EXPECT_NE(timeout.find("protocol.settle_timeout = \"wait\": allowed values are"),
            std::string::npos)
      << timeout;
  EXPECT_NE(timeout.find("open"), std::string::npos) << timeout;
  EXPECT_FALSE(parse_scene(base, "tiny.toml", ".").silo.protocol.settle_open_at_cap);
  {
    std::string t = base;
    t.replace(t.find("t_pert = 0.1"), 12, "t_pert = 0.1\nsettle_timeout = \"open\"");
    EXPECT_TRUE(parse_scene(t, "tiny.toml", ".").silo.protocol.settle_open_at_cap);
  }
  for (const char* a : {"align_steps = 0", "align_steps = 2.5", "align_steps = 2e6"})
    EXPECT_NE(with("t_pert = 0.1", std::string("t_pert = 0.1\n") + a).find("protocol.align_steps"),
              std::string::npos)
        << a;
}

// A grid coarser than a tenth of the shortest wait would change the protocol, not round it:
// refused once the time step is known, with the largest grid that would do.
TEST(SiloScene, AnAlignmentGridAsLongAsAWaitIsRefused) {
  Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  const ProtocolParams& pp = sc.silo.protocol;
  const double shortest = std::min({pp.t_wait, pp.t_pert, pp.t_relax});
  const double dt = prepare_silo(sc).timestep.timestep;
  const long most = static_cast<long>(0.1 * shortest / dt);
  ASSERT_GT(most, 2);
  sc.silo.protocol.align_steps = most;
  EXPECT_NO_THROW(prepare_silo(sc));
  sc.silo.protocol.align_steps = most + 2;
  try {
    prepare_silo(sc);
    ADD_FAILURE() << "a grid of " << most + 2 << " steps was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("protocol.align_steps"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(std::to_string(most) + " steps"), std::string::npos)
        << e.what();
  }
}

TEST(SiloScene, PerturbDriveKeysTakeTheirValuesAndRefuseOthers) {
  const Scene plain = parse_scene(kTiny, "tiny.toml", ".");
  EXPECT_EQ(plain.silo.perturb_drive, PerturbDrive::kinematic);
  EXPECT_EQ(plain.silo.perturb_max_force, 100);
  const Scene limited =
      parse_scene(kTiny, "tiny.toml", ".",
                  {"protocol.perturb_drive=\"force_limited\"", "protocol.perturb_max_force=30"});
  EXPECT_EQ(limited.silo.perturb_drive, PerturbDrive::force_limited);
  EXPECT_EQ(limited.silo.perturb_max_force, 30);
  auto refused = [](const std::string& set) {
    try {
      parse_scene(kTiny, "tiny.toml", ".", {set});
    } catch (const SceneError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string drive = refused("protocol.perturb_drive=\"piston\"");
  EXPECT_NE(drive.find("protocol.perturb_drive = \"piston\": allowed values are kinematic, "
                       "force_limited"),
            std::string::npos)
      << drive;
  EXPECT_NE(
      refused("protocol.perturb_drive=3").find("protocol.perturb_drive = 3: must be a string"),
      std::string::npos);
  for (const char* bad : {"0", "-1", "nan", "inf", "\"strong\""}) {
    const std::string e = refused(std::string("protocol.perturb_max_force=") + bad);
    EXPECT_NE(e.find("protocol.perturb_max_force = "), std::string::npos) << bad << ": " << e;
    if (bad[0] != '"') EXPECT_NE(e.find("must be > 0"), std::string::npos) << bad << ": " << e;
  }
  for (const char* bad : {"0", "-0.1", "1", "2", "nan", "inf"}) {
    const std::string e = refused(std::string("protocol.perturb_max_overlap=") + bad);
    EXPECT_NE(e.find("protocol.perturb_max_overlap = "), std::string::npos) << bad << ": " << e;
    EXPECT_NE(e.find("must lie in (0, 1) radii"), std::string::npos) << bad << ": " << e;
  }
  EXPECT_NE(refused("protocol.perturb_max_overlap=\"small\"").find("protocol.perturb_max_overlap"),
            std::string::npos);
}

// The cap on the force-limited pull: the Hertz force (F = 4/3 E* sqrt(R*) delta^(3/2), R* = r/2,
// E* = E / (2 (1 - nu^2))) of a pair overlapping by perturb_max_overlap, in weights at the
// scene's gravity; so it goes as overlap^(3/2) / g, and the pull is the lesser of it and kappa.
TEST(SiloScene, ForceLimitedPullIsCappedAtTheHertzForceOfItsOverlap) {
  const Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  EXPECT_EQ(sc.silo.perturb_max_overlap, 0.06);
  const Material& m = sc.system.grain_material;
  const double d = sc.silo.geometry.grain_diameter, r = 0.5 * d, g = sc.silo.geometry.gravity;
  const double e_star = m.youngs_modulus / (2 * (1 - m.poisson_ratio * m.poisson_ratio));
  const double weight = m.density * M_PI / 6 * d * d * d * g;
  const double hertz = 4.0 / 3.0 * e_star * std::sqrt(r / 2) * std::pow(0.06 * r, 1.5) / weight;
  EXPECT_NEAR(sc.silo.perturb_pull_cap, hertz, 1e-12 * hertz);
  EXPECT_EQ(sc.silo.perturb_pull(), std::min(100.0, hertz));
  const Scene tight = parse_scene(kTiny, "tiny.toml", ".",
                                  {"protocol.perturb_max_overlap=0.015", "scene.gravity=392.4"});
  // A quarter of the overlap (1/8 of the force) at four times the gravity: 1/32 of the weights.
  EXPECT_NEAR(tight.silo.perturb_pull_cap, hertz / 32, 1e-12 * hertz);
  EXPECT_EQ(tight.silo.perturb_pull(), tight.silo.perturb_pull_cap);
  EXPECT_LT(tight.silo.perturb_pull(), tight.silo.perturb_max_force);
}

// The record of one perturbation through the protocol's device (SiloDevice), on grains that
// nothing touches in a region 20 d high: they rise vz t_pert = 6 d (SPEC §4), less, with the
// force-limited drive, what they lag while it brings them from rest to vz (vz^2 / (2 (kappa -
// 1) g)); no contact, so no overlap and no force.
void expect_free_rise(const std::string& drive, const std::string& max_overlap = "0.05") {
  const Scene sc =
      parse_scene(kTiny, "tiny.toml", ".",
                  {"protocol.perturb_height=0.2", "protocol.perturb_drive=\"" + drive + "\"",
                   "protocol.perturb_max_overlap=" + max_overlap});
  const SiloGeometry& g = sc.silo.geometry;
  const double d = g.grain_diameter;
  PreparedSilo prep = prepare_silo(sc);
  for (int k = 0; k < 3; ++k) {
    GrainSpec grain;
    grain.id = 5 + k;
    grain.diameter = d;
    grain.position = {(k - 1) * 4 * d, 0, 0.02 + 0.01 * k};
    prep.system.grains.push_back(grain);
  }
  Simulation sim(prep.system);
  sim.enable_silo(silo_planes(g));
  SiloDevice dev(sim, sc.silo);
  EXPECT_FALSE(dev.perturbation_record().measured);
  const double dt = sim.timestep(), t_pert = sc.silo.protocol.t_pert;
  const long steps = std::lround(t_pert / dt);
  ASSERT_NEAR(steps * dt, t_pert, 1e-12);
  dev.set_perturbation(true);
  sim.advance(steps);
  dev.set_perturbation(false);
  const PerturbationRecord r = dev.perturbation_record();
  ASSERT_TRUE(r.measured);
  EXPECT_EQ(r.max_overlap_r, 0);
  EXPECT_EQ(r.max_force_weights, 0);
  const double vz = sc.silo.perturb_velocity;
  ASSERT_NEAR(vz * t_pert, 6 * d, 1e-15);
  if (drive == "kinematic") {
    EXPECT_NEAR(r.mean_rise_m, 6 * d, 1e-12) << drive;
  } else {
    // The lag of the ramp, to one step at vz (its discrete start and end).
    const double lag = vz * vz / (2 * (sc.silo.perturb_pull() - 1) * g.gravity);
    EXPECT_NEAR(r.mean_rise_m, 6 * d - lag, vz * dt) << drive;
  }
}

TEST(SiloRun, APerturbationLiftsFreeGrainsSixDiameters) {
  expect_free_rise("kinematic");
  expect_free_rise("force_limited");
  // The cap at 0.005 r pulls with 5.9 weights, not kappa = 100: a lag of 0.37 mm, not 0.02.
  expect_free_rise("force_limited", "0.005");
}

TEST(SiloGeometry, InsertionSpotsDoNotOverlap) {
  const Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  std::mt19937_64 rng(3);
  const auto spots = insertion_spots(sc.silo.geometry, {}, 60, rng);
  EXPECT_EQ(spots.size(), 60u);
  for (size_t a = 0; a < spots.size(); ++a) {
    EXPECT_TRUE(sc.silo.geometry.inside(spots[a][0], spots[a][1]));
    EXPECT_GE(spots[a][2], sc.silo.geometry.fill_bottom);
    for (size_t b = a + 1; b < spots.size(); ++b) {
      const double dx = spots[a][0] - spots[b][0], dy = spots[a][1] - spots[b][1],
                   dz = spots[a][2] - spots[b][2];
      EXPECT_GE(std::sqrt(dx * dx + dy * dy + dz * dz), 0.01);
    }
  }
}

// Runs the tiny silo through fill, settle and discharge and checks, after every chunk, that
// no grain is lost and that no re-injected grain lands on another.
// SPEC §4: a grain that leaves the bottom re-enters at the top at the same horizontal
// position; only when that spot is taken does it go lower, and only when the column there is
// full does it move sideways, always clear of the grains at the top.
TEST(SiloGeometry, ReinjectionKeepsTheHorizontalPositionWhenItCan) {
  const Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  const SiloGeometry& g = sc.silo.geometry;
  const double d = g.grain_diameter, z0 = reinjection_height(g);
  const double x = 0.017, y = 0.0003;
  Vec3d spot;
  ASSERT_TRUE(reinjection_spot(g, x, y, {}, spot));
  EXPECT_EQ(spot[0], x);
  EXPECT_EQ(spot[1], y);
  EXPECT_EQ(spot[2], z0);
  // One grain in the way: the same x, y, a quarter diameter at a time lower until clear of it
  // by 1.02 d (the fifth quarter).
  ASSERT_TRUE(reinjection_spot(g, x, y, {{x, y, z0}}, spot));
  EXPECT_EQ(spot[0], x);
  EXPECT_EQ(spot[1], y);
  EXPECT_NEAR(spot[2], z0 - 1.25 * d, 1e-12);
  // The column below it full down to 3 d: sideways (along x in the thin gap), clear of all.
  std::vector<Vec3d> column;
  for (int k = 0; k <= 12; ++k) column.push_back({x, y, z0 - 0.25 * d * k});
  ASSERT_TRUE(reinjection_spot(g, x, y, column, spot));
  EXPECT_NE(spot[0], x);
  EXPECT_EQ(spot[1], y);
  EXPECT_TRUE(g.inside(spot[0], spot[1]));
  for (const Vec3d& c : column)
    EXPECT_GE(std::hypot(spot[0] - c[0], spot[1] - c[1], spot[2] - c[2]), 1.02 * d - 1e-12);
  // A grain off the footprint (the outlet jet spreads) comes back just inside the side wall.
  ASSERT_TRUE(reinjection_spot(g, 0.5 * g.width + 0.02, y, {}, spot));
  EXPECT_NEAR(spot[0], 0.5 * g.width - 0.51 * d, 1e-12);
  EXPECT_EQ(spot[2], z0);
}

// protocol.fill_gravity holds in both geometries: the grains rain in under it, not under the
// scene's 200 m/s^2, so none is ever faster than a fall from the lid under it (v0^2 + 2 g H);
// without it the first batch passes that within the fill. Sampled at every insertion (10 ms):
// the bound is checked where the grains were seen, and under 200 m/s^2 the first batch is
// faster than it by the third sample. After the fill the scene's gravity is back (the
// protocol's own test, on a scripted device, checks when).
TEST(SiloRun, FillGravityHoldsInBothGeometries) {
  for (const char* kind : {"silo_quasi2d", "silo3d"}) {
    const bool q2d = std::string(kind) == "silo_quasi2d";
    const std::string scene =
        std::string("[scene]\nkind = \"") + kind +
        "\"\ngrain_diameter = 0.01\norifice_diameter = 0.02\n" +
        (q2d ? "width = 0.12\n" : "diameter = 0.08\n") +
        "height = 0.3\ngrain_count = 60\ngravity = 200\nfill_bottom = 0.15\n"
        "[protocol]\nfill_batch = 5\nfill_interval = 0.01\nfill_velocity = 0.5\n"
        "settle_kinetic_energy = 1e-6\n[run]\ntimestep = 1e-5\n";
    for (const double fill_g : {10.0, 0.0}) {
      SCOPED_TRACE(fmt::format("{}, fill_gravity = {}", kind, fill_g));
      const Scene sc =
          parse_scene(scene, "fill.toml", ".", {fmt::format("protocol.fill_gravity={}", fill_g)});
      EXPECT_EQ(sc.silo.protocol.fill_gravity, fill_g);
      SiloSession run(sc);
      const double bound = std::sqrt(0.5 * 0.5 + 2 * 10.0 * 0.3);
      double fastest = 0;
      while (run.proto.advance() && run.proto.state() == ProtocolState::fill)
        for (const Vec3d& v : run.sim.snapshot().velocity)
          fastest = std::max(fastest, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
      EXPECT_EQ(run.sim.grain_count(), 60);
      if (fill_g > 0)
        EXPECT_LE(fastest, bound);
      else
        EXPECT_GT(fastest, 2 * bound);
    }
  }
}

TEST(SiloRun, ReinjectionConservesGrainsWithoutOverlap) {
  const Scene sc = parse_scene(kTiny, "tiny.toml", ".");
  SiloSession run(sc);
  Simulation& sim = run.sim;
  SiloDevice& dev = run.dev;
  Protocol& proto = run.proto;
  const double d = sc.silo.geometry.grain_diameter;
  long last_reinjected = 0;
  int chunks = 0;
  while (proto.advance() && ++chunks < 200000) {
    if (proto.state() == ProtocolState::fill) continue;
    ASSERT_EQ(sim.grain_count(), 200);
    if (dev.reinjected() != last_reinjected) {
      last_reinjected = dev.reinjected();
      // The grains just re-injected sit at the top, where they were put, on nobody.
      const GrainSnapshot s = sim.snapshot();
      for (const GrainMove& m : dev.last_moves()) {
        EXPECT_GT(m.position[2], sc.silo.geometry.height - 4 * d);
        for (size_t b = 0; b < s.id.size(); ++b) {
          if (s.id[b] == m.id) {
            // Exactly where it was put, to the rounding of the device scalar (float builds).
            const double ulp = Runtime::precision() == "float" ? 6e-8 : 0.0;
            for (int k = 0; k < 3; ++k)
              ASSERT_NEAR(s.position[b][k], m.position[k], ulp * std::fabs(m.position[k]));
            continue;
          }
          double r2 = 0;
          for (int k = 0; k < 3; ++k) r2 += std::pow(m.position[k] - s.position[b][k], 2);
          ASSERT_GE(std::sqrt(r2), d) << "grains " << m.id << ", " << s.id[b];
        }
      }
      std::set<std::int64_t> ids(s.id.begin(), s.id.end());
      ASSERT_EQ(ids.size(), 200u);
    }
    if (dev.reinjected() > 100) break;
  }
  EXPECT_GT(dev.reinjected(), 100) << "the silo did not discharge";
  for (const Vec3d& x : sim.snapshot().position) {
    EXPECT_GT(x[2], -sc.silo.geometry.outlet_depth - 10 * d);
    EXPECT_LT(x[2], sc.silo.geometry.height);
  }
}

TEST(SiloRun, ReferencePileSettlesButForGrainsSpinningOnTwoContacts) {
  // The reference quasi-2D silo's pile must come to rest before the orifice opens. Sliding
  // and damping dissipate at every contact, with one exception the law allows: a grain
  // spinning about the line through its two contacts slides at neither, and Hertz-Mindlin has
  // no twisting resistance, so it spins on. Whether the settling pile leaves such grains
  // depends on round-off: at seeds 1-10 the whole pile went below 1e-9 J within 4 s of
  // settling at five and not within 20 s at three (at seed 7, with the energy in four such
  // grains; perf/RESULTS.md, "The default scene's settle over ten seeds"). So the test asks
  // it of the packing: after the fill and at most 8 s of settling, either the whole pile is
  // below the reference 1e-9 J, or at least 90 % of what is left sits in grains with at most
  // two contacts (walls counted; measured: 98-99.99 %, in three or four grains), and no grain
  // is still falling or rolling (the whole pile below 1e-5 J, the energy of one grain at
  // 0.16 m/s; the fill ends near 0.1 J). Damping or friction that failed would leave the
  // energy in the packing itself.
  const Scene sc = load_scene(std::string(SILODEM_SOURCE_DIR) + "/silo/scenes/quasi2d.toml",
                              {"protocol.settle_max_time=8", "protocol.settle_timeout=\"open\""});
  SiloSession run(sc);
  ProtocolState last = ProtocolState::fill;
  while (run.proto.state() == ProtocolState::fill || run.proto.state() == ProtocolState::settle) {
    last = run.proto.state();
    ASSERT_TRUE(run.proto.advance()) << "the protocol stopped in " << state_name(last);
  }
  ASSERT_EQ(run.proto.state(), ProtocolState::flow);
  EXPECT_LT(run.sim.time(), 8.0 + 2.0) << "fill and settle took too long";
  // The state at the opening: the orifice is open, nothing has moved since.
  const GrainSnapshot g = run.sim.snapshot();
  std::map<std::int64_t, int> contacts;
  for (const ContactRecord& c : run.sim.contacts()) {
    ++contacts[c.id_a];
    if (c.id_b >= 0) ++contacts[c.id_b];
  }
  const double rho = sc.system.grain_material.density;
  double packing = 0, all = 0;
  int loose = 0;
  for (size_t i = 0; i < g.id.size(); ++i) {
    const double r = g.radius[i], m = rho * 4.0 / 3.0 * M_PI * r * r * r;
    auto sq = [](const Vec3d& a) { return a[0] * a[0] + a[1] * a[1] + a[2] * a[2]; };
    const double e =
        0.5 * m * sq(g.velocity[i]) + 0.5 * 0.4 * m * r * r * sq(g.angular_velocity[i]);
    all += e;
    if (contacts[g.id[i]] >= 3)
      packing += e;
    else
      ++loose;
  }
  EXPECT_TRUE(all < 1e-9 || packing < 0.1 * all)
      << "grains with three or more contacts hold " << packing << " J of " << all << " J; " << loose
      << " grains have fewer contacts; " << run.proto.unsettled();
  EXPECT_LT(all, 1e-5) << run.proto.unsettled();
}

}  // namespace
}  // namespace silodem
