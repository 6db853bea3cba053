// Scene files: what parses, and that bad input is refused with the key named.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "host/scene.hpp"
#include "host/silo_device.hpp"
#include "kernels/simulation.hpp"

namespace silodem {
namespace {

namespace fs = std::filesystem;

const char* kGood = R"(
[scene]
kind = "particles"
gravity = [0, 0, -9.81]
domain = {min = [-0.1, -0.1, -0.1], max = [0.1, 0.1, 0.3], periodic = [false, false, true]}

[grain_material]
density = 2500
youngs_modulus = 1e7
poisson_ratio = 0.25
restitution = 0.6
friction = 0.4

[wall_material]
youngs_modulus = 1e8

[[grains]]
id = 4
diameter = 0.01
position = [0, 0, 0.05]
velocity = [1, 0, 0]

[[grains]]
id = 9
diameter = 0.012
position = [0.03, 0, 0.05]

[[walls]]
type = "plane"
point = [0, 0, -0.1]
normal = [0, 0, 1]

[[walls]]
type = "rectangle"
center = [0, 0, 0]
normal = [0, 0, 1]
axis_u = [1, 0, 0]
half_size = [0.05, 0.02]

[[walls]]
type = "cylinder"
point = [0, 0, 0]
axis = [0, 0, 1]
radius = 0.09

[[walls]]
type = "floor_with_hole"
point = [0, 0, 0.0]
hole = "slot"
hole_diameter = 0.02
slot_axis = [0, 1, 0]

[run]
duration = 0.1
timestep = 1e-6
skin = 0.2

[output]
snapshot_every = 0.01
)";

Scene parse(const std::string& text, const std::vector<std::string>& sets = {}) {
  return parse_scene(text, "test.toml", ".", sets);
}

// The error message of parsing `text`, or "" when it parses.
std::string error_of(const std::string& text, const std::vector<std::string>& sets = {}) {
  try {
    parse(text, sets);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return s.replace(p, from.size(), to);
}

TEST(Scene, GoodSceneParses) {
  const Scene sc = parse(kGood);
  EXPECT_EQ(sc.kind, "particles");
  ASSERT_EQ(sc.system.grains.size(), 2u);
  EXPECT_EQ(sc.system.grains[1].id, 9);
  EXPECT_DOUBLE_EQ(sc.system.grains[0].velocity[0], 1.0);
  EXPECT_DOUBLE_EQ(sc.system.grain_material.density, 2500);
  EXPECT_DOUBLE_EQ(sc.system.grain_material.restitution, 0.6);
  EXPECT_DOUBLE_EQ(sc.system.wall_material.poisson_ratio, 0.3);  // default kept
  ASSERT_EQ(sc.system.walls.size(), 4u);
  EXPECT_EQ(sc.system.walls[3].type, WallType::floor_with_hole);
  EXPECT_EQ(sc.system.walls[3].hole, HoleShape::slot);
  EXPECT_TRUE(sc.system.domain.periodic[2]);
  EXPECT_DOUBLE_EQ(sc.run.timestep, 1e-6);
  EXPECT_DOUBLE_EQ(sc.run.skin, 0.2);
  EXPECT_DOUBLE_EQ(sc.output.snapshot_every, 0.01);
}

TEST(Scene, OverridesFromTheCommandLine) {
  const Scene sc = parse(kGood, {"run.duration=0.5", "grain_material.friction=0",
                                 "run.timestep=auto", "scene.gravity=[0, 0, -1.3]"});
  EXPECT_DOUBLE_EQ(sc.run.duration, 0.5);
  EXPECT_DOUBLE_EQ(sc.system.grain_material.friction, 0.0);
  EXPECT_DOUBLE_EQ(sc.run.timestep, 0.0);  // auto
  EXPECT_DOUBLE_EQ(sc.system.gravity[2], -1.3);
  EXPECT_EQ(sc.run.rebuild_every, 0);  // on displacement unless asked
  EXPECT_EQ(parse(kGood, {"run.rebuild_every=50"}).run.rebuild_every, 50);
  EXPECT_EQ(sc.run.list_check_max_interval, 50);
  EXPECT_EQ(parse(kGood, {"run.list_check_max_interval=1"}).run.list_check_max_interval, 1);
  EXPECT_EQ(sc.run.device_block, 0);
  EXPECT_EQ(sc.run.gather_lanes, 0);
  const Scene shaped = parse(kGood, {"run.device_block=64", "run.gather_lanes=8"});
  EXPECT_EQ(shaped.run.device_block, 64);
  EXPECT_EQ(shaped.run.gather_lanes, 8);
  EXPECT_EQ(sc.run.drift_fusion, DriftFusion::automatic);
  EXPECT_EQ(parse(kGood, {"run.kick_drift=apart"}).run.drift_fusion, DriftFusion::apart);
  EXPECT_EQ(parse(kGood, {"run.kick_drift=fused"}).run.drift_fusion, DriftFusion::fused);
  EXPECT_NE(sc.resolved_toml.find("0.5"), std::string::npos);
  EXPECT_NE(error_of(kGood, {"run.durration=1"}).find("run.durration"), std::string::npos);
  EXPECT_NE(error_of(kGood, {"noequals"}).find("key=value"), std::string::npos);
}

struct BadCase {
  std::string from, to, must_mention;
};

void PrintTo(const BadCase& c, std::ostream* os) {
  *os << c.must_mention;
}

class BadScene : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadScene, IsRefusedWithTheKeyNamed) {
  const BadCase c = GetParam();
  const std::string msg = error_of(replace(kGood, c.from, c.to));
  ASSERT_FALSE(msg.empty()) << "accepted: " << c.to;
  EXPECT_NE(msg.find(c.must_mention), std::string::npos) << msg;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BadScene,
    ::testing::Values(
        BadCase{"skin = 0.2", "skn = 0.2", "unknown key 'run.skn'"},
        BadCase{"skin = 0.2", "skin = \"wide\"", "run.skin"},
        BadCase{"skin = 0.2", "skin = 0.2\nrebuild_every = -3", "run.rebuild_every = -3"},
        BadCase{"skin = 0.2", "skin = 0.2\nrebuild_every = 2.5", "must be an integer"},
        BadCase{"skin = 0.2", "skin = 0.2\nlist_check_max_interval = 0",
                "run.list_check_max_interval = 0"},
        BadCase{"skin = 0.2", "skin = 0.2\ngather_lanes = 3", "run.gather_lanes = 3"},
        BadCase{"skin = 0.2", "skin = 0.2\ndevice_block = 100", "run.device_block = 100"},
        BadCase{"skin = 0.2", "skin = 0.2\nkick_drift = \"split\"", "run.kick_drift = \"split\""},
        BadCase{"skin = 0.2", "skin = 0.2\ndevice_block = 32\ngather_lanes = 64",
                "run.gather_lanes = 64"},
        BadCase{"diameter = 0.012", "diameter = -0.012", "grains[1].diameter"},
        BadCase{"restitution = 0.6", "restitution = 1.5", "(0, 1]"},
        BadCase{"restitution = 0.6", "restitution = 0", "grain_material.restitution"},
        BadCase{"poisson_ratio = 0.25", "poisson_ratio = 0.7", "grain_material.poisson_ratio"},
        BadCase{"friction = 0.4", "friction = -1", "grain_material.friction"},
        BadCase{"density = 2500", "density = 0", "grain_material.density"},
        BadCase{"position = [0.03, 0, 0.05]", "position = [0.5, 0, 0.05]", "grain 9"},
        BadCase{"position = [0.03, 0, 0.05]", "position = [0.03, 0]", "grains[1].position"},
        BadCase{"id = 9", "id = 4", "appears more than once"},
        BadCase{"timestep = 1e-6", "timestep = \"fast\"", "\"auto\""},
        BadCase{"duration = 0.1", "duration = -1", "run.duration"},
        BadCase{"type = \"cylinder\"", "type = \"sphere\"", "walls[2].type"},
        BadCase{"radius = 0.09", "radius = 0", "walls[2].radius"},
        BadCase{"hole = \"slot\"", "hole = \"square\"", "walls[3].hole"},
        BadCase{"slot_axis = [0, 1, 0]", "slot_axis = [0, 0, 1]", "walls[3].slot_axis"},
        BadCase{"normal = [0, 0, 1]\n\n[[walls]]\ntype = \"rectangle\"",
                "normal = [0, 0, 0]\n\n[[walls]]\ntype = \"rectangle\"", "walls[0].normal"},
        BadCase{"snapshot_every = 0.01", "snapshot_every = -2", "output.snapshot_every"},
        BadCase{"kind = \"particles\"", "kind = \"sandpile\"", "scene.kind"},
        BadCase{"max = [0.1, 0.1, 0.3]", "max = [0.1, -0.2, 0.3]", "scene.domain"},
        BadCase{"[output]", "[outptu]", "unknown key 'outptu'"}),
    [](const auto& info) { return "case" + std::to_string(info.index); });

TEST(Scene, CircularHoleNarrowerThanAGrainIsRefused) {
  std::string t = replace(kGood, "hole = \"slot\"", "hole = \"circle\"");
  t = replace(t, "hole_diameter = 0.02", "hole_diameter = 0.011");
  EXPECT_NE(error_of(t).find("walls[3].hole_diameter"), std::string::npos);
}

TEST(Scene, GrainsFromCsvRelativeToTheSceneFile) {
  const fs::path dir = fs::temp_directory_path() / "silodem_scene_csv";
  fs::create_directories(dir);
  {
    std::ofstream c(dir / "grains.csv");
    c << "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n"
      << "1,0.01,0,0,0.05,0,0,0,0,0,0\n"
      << "2,0.01,0.02,0,0.05,0,0,-1,0,0,3\n";
  }
  std::string t = kGood;
  const auto a = t.find("[[grains]]");
  const auto b = t.find("[[walls]]");
  t.erase(a, b - a);
  t = replace(t, "kind = \"particles\"", "kind = \"particles\"\ngrains_file = \"grains.csv\"");
  {
    std::ofstream s(dir / "scene.toml");
    s << t;
  }
  const Scene sc = load_scene((dir / "scene.toml").string());
  ASSERT_EQ(sc.system.grains.size(), 2u);
  EXPECT_DOUBLE_EQ(sc.system.grains[1].velocity[2], -1.0);
  EXPECT_DOUBLE_EQ(sc.system.grains[1].angular_velocity[2], 3.0);
  // Positions alone: the grains start at rest.
  {
    std::ofstream c(dir / "grains.csv");
    c << "id,diameter,x,y,z\n1,0.01,0,0,0.05\n2,0.012,0.02,0,0.05\n";
  }
  const Scene rest = load_scene((dir / "scene.toml").string());
  ASSERT_EQ(rest.system.grains.size(), 2u);
  EXPECT_DOUBLE_EQ(rest.system.grains[1].diameter, 0.012);
  EXPECT_DOUBLE_EQ(rest.system.grains[1].position[0], 0.02);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(rest.system.grains[1].velocity[k], 0.0);
    EXPECT_EQ(rest.system.grains[1].angular_velocity[k], 0.0);
  }
  for (const char* bad :
       {"id,diameter,x,y\n1,0.01,0,0\n", "id,diameter,x,y,z\n1,0.01,0,0,0.05,0,0,0,0,0,0\n"}) {
    {
      std::ofstream c(dir / "grains.csv");
      c << bad;
    }
    try {
      load_scene((dir / "scene.toml").string());
      FAIL() << bad;
    } catch (const SceneError& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("header") != std::string::npos ||
                  what.find(":2: 11 columns, expected 5") != std::string::npos)
          << what;
    }
  }
  {
    std::ofstream c(dir / "grains.csv");
    c << "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n1,-0.01,0,0,0.05,0,0,0,0,0,0\n";
  }
  try {
    load_scene((dir / "scene.toml").string());
    FAIL();
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("diameter"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find(":2"), std::string::npos);  // the line
  }
  fs::remove_all(dir);
}

// run.recommendation: "auto" takes the step `silodem accuracy` measured for these grains; a
// file it cannot trust is refused with the key named.
TEST(Scene, AutoStepFromARecommendation) {
  const fs::path dir = fs::temp_directory_path() / "silodem_scene_recommendation";
  fs::create_directories(dir);
  auto write = [&](const std::string& json) { std::ofstream(dir / "recommended.json") << json; };
  const std::string silo =
      "[scene]\nkind = \"silo_quasi2d\"\n[run]\ntimestep = \"auto\"\n"
      "recommendation = \"recommended.json\"\n";
  std::ofstream(dir / "silo.toml") << silo;
  const std::string mine = Runtime::precision();
  const std::string other = mine == "double" ? "float" : "double";
  write(R"({"dt_over_rayleigh": 0.15, "dt_limit_over_rayleigh": 1.0, "precision": ")" + mine +
        "\"}");
  const Scene sc = load_scene((dir / "silo.toml").string());
  EXPECT_DOUBLE_EQ(sc.run.recommended_fraction_rayleigh, 0.15);
  const TimestepReport r = prepare_silo(sc).timestep;
  // Independent of the engine's helper: t_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766).
  const double g = 1e8 / (2 * 1.3);
  const double t_r = 3.14159265358979 * 0.005 * std::sqrt(1500 / g) / (0.1631 * 0.3 + 0.8766);
  EXPECT_NEAR(r.timestep, 0.15 * t_r, 1e-9 * t_r);
  EXPECT_TRUE(r.automatic);
  EXPECT_NE(r.source.find("recommended.json"), std::string::npos);
  // The record holds the absolute path, so a resumed run finds it from its own directory.
  EXPECT_NE(sc.resolved_toml.find((dir / "recommended.json").string()), std::string::npos);

  auto refused = [&](const std::string& json, const std::string& scene, const char* what) {
    write(json);
    std::ofstream(dir / "silo.toml") << scene;
    try {
      load_scene((dir / "silo.toml").string());
      ADD_FAILURE() << "accepted: " << json;
    } catch (const SceneError& e) {
      EXPECT_NE(std::string(e.what()).find("run.recommendation"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refused(R"({"dt_over_rayleigh": 1.5, "dt_limit_over_rayleigh": 1.0})", silo,
          "dt_limit_over_rayleigh");
  refused(R"({"dt_limit_over_rayleigh": 1.0})", silo, "dt_over_rayleigh");
  refused("not json", silo, "not JSON");
  refused(
      R"({"dt_over_rayleigh": 0.1, "dt_limit_over_rayleigh": 1.0, "precision": ")" + other + "\"}",
      silo, "precision");
  refused(R"({"dt_over_rayleigh": 0.1, "dt_limit_over_rayleigh": 1.0})", silo, "precision");
  refused(
      R"({"dt_over_rayleigh": 0.1, "dt_limit_over_rayleigh": 1.0, "precision": ")" + mine + "\"}",
      replace(silo, "timestep = \"auto\"", "timestep = 1e-5"), "run.timestep");
  // A recommendation above the scene's own limit (0.2 t_R) is refused unless forced.
  write(R"({"dt_over_rayleigh": 0.5, "dt_limit_over_rayleigh": 1.0, "precision": ")" + mine +
        "\"}");
  std::ofstream(dir / "silo.toml") << silo;
  try {
    prepare_silo(load_scene((dir / "silo.toml").string()));
    ADD_FAILURE() << "a recommended step of 0.5 t_R was taken without run.force_timestep";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("run.force_timestep"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("run.recommendation"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "silo.toml") << silo << "force_timestep = true\n";
  const TimestepReport forced = prepare_silo(load_scene((dir / "silo.toml").string())).timestep;
  EXPECT_NEAR(forced.timestep, 0.5 * t_r, 1e-9 * t_r);
  EXPECT_TRUE(forced.forced);
  fs::remove(dir / "recommended.json");
  std::ofstream(dir / "silo.toml") << silo;
  EXPECT_THROW(load_scene((dir / "silo.toml").string()), SceneError);
  fs::remove_all(dir);
}

TEST(Scene, SyntaxErrorsGiveTheLine) {
  const std::string msg = error_of("[scene]\nkind = \n");
  EXPECT_NE(msg.find("test.toml:2"), std::string::npos) << msg;
}

// The fastest impact of a silo is a free fall through its domain: under protocol.fill_gravity
// when the fill runs under a stronger gravity than the scene's, so that the Hertz limit and the
// "auto" step are those of the fill's impacts. Over the same height, v scales as sqrt(g).
TEST(Silo, FastestImpactIsTheFallUnderTheStrongerOfTheTwoGravities) {
  const std::string scene =
      "[scene]\nkind = \"silo_quasi2d\"\ngravity = 9.81\n[run]\ntimestep = \"auto\"\n";
  auto impact = [&](const std::vector<std::string>& set) {
    return prepare_silo(parse_scene(scene, "test", ".", set)).timestep;
  };
  const TimestepReport plain = impact({});
  const TimestepReport strong_fill = impact({"protocol.fill_gravity=980"});
  const TimestepReport weak_fill = impact({"protocol.fill_gravity=1"});
  EXPECT_NEAR(strong_fill.impact_speed / plain.impact_speed, std::sqrt(980 / 9.81), 1e-12);
  EXPECT_EQ(weak_fill.impact_speed, plain.impact_speed);  // the scene's 9.81 is the stronger
  EXPECT_LT(strong_fill.hertz_time, plain.hertz_time);
}

}  // namespace
}  // namespace silodem
