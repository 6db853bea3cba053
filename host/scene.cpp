#include "host/scene.hpp"

#include "kernels/simulation.hpp"
#include "silo/drive_cap.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <unordered_set>
#include <utility>

#include <fmt/core.h>
#include <fmt/format.h>
#include <toml++/toml.h>
#include <nlohmann/json.hpp>

namespace silodem {

namespace fs = std::filesystem;

namespace {

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

std::string describe(const toml::node& n) {
  std::ostringstream o;
  if (n.is_string())
    o << '"' << *n.value<std::string>() << '"';
  else if (n.is_table())
    o << "a table";
  else if (n.is_array())
    o << "an array";
  else
    n.visit([&](auto&& v) { o << v; });
  return o.str();
}

// A view of one TOML table that knows its dotted path and rejects keys it was not told of.
class Section {
 public:
  Section(const toml::table& t, std::string path, const std::vector<std::string>& allowed)
      : t_(t), path_(std::move(path)) {
    for (auto&& [k, v] : t_) {
      const std::string key(k.str());
      bool ok = false;
      for (const auto& a : allowed) ok = ok || a == key;
      if (!ok)
        throw SceneError(fmt::format("unknown key '{}' {}; allowed keys: {}", name(key),
                                     path_.empty() ? "at the top level" : "in [" + path_ + "]",
                                     join(allowed)));
    }
  }

  std::string name(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool has(const std::string& key) const { return t_.contains(key); }
  const toml::node* node(const std::string& key) const { return t_.get(key); }

  double number(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) throw SceneError(fmt::format("missing key '{}' (a number)", name(key)));
    if (auto f = n->as_floating_point()) return f->get();
    if (auto i = n->as_integer()) return static_cast<double>(i->get());
    throw SceneError(fmt::format("{} = {}: must be a number", name(key), describe(*n)));
  }
  double number(const std::string& key, double fallback) const {
    return has(key) ? number(key) : fallback;
  }
  std::int64_t integer(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) throw SceneError(fmt::format("missing key '{}' (an integer)", name(key)));
    if (auto i = n->as_integer()) return i->get();
    throw SceneError(fmt::format("{} = {}: must be an integer", name(key), describe(*n)));
  }
  bool boolean(const std::string& key, bool fallback) const {
    const toml::node* n = t_.get(key);
    if (!n) return fallback;
    if (auto b = n->as_boolean()) return b->get();
    throw SceneError(fmt::format("{} = {}: must be true or false", name(key), describe(*n)));
  }
  std::string string(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) throw SceneError(fmt::format("missing key '{}' (a string)", name(key)));
    if (auto s = n->as_string()) return s->get();
    throw SceneError(fmt::format("{} = {}: must be a string", name(key), describe(*n)));
  }
  std::string string(const std::string& key, const std::string& fallback) const {
    return has(key) ? string(key) : fallback;
  }
  std::string choice(const std::string& key, const std::vector<std::string>& allowed,
                     const std::string& fallback) const {
    const std::string v = string(key, fallback);
    for (const auto& a : allowed)
      if (a == v) return v;
    throw SceneError(
        fmt::format("{} = \"{}\": allowed values are {}", name(key), v, join(allowed)));
  }
  Vec3d vec3(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) throw SceneError(fmt::format("missing key '{}' (an array of 3 numbers)", name(key)));
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3)
      throw SceneError(
          fmt::format("{} = {}: must be an array of 3 numbers", name(key), describe(*n)));
    Vec3d out{};
    for (size_t i = 0; i < 3; ++i) {
      const toml::node& e = *a->get(i);
      if (auto f = e.as_floating_point())
        out[i] = f->get();
      else if (auto in = e.as_integer())
        out[i] = static_cast<double>(in->get());
      else
        throw SceneError(fmt::format("{}[{}] = {}: must be a number", name(key), i, describe(e)));
      if (!std::isfinite(out[i]))
        throw SceneError(fmt::format("{}[{}] = {}: must be finite", name(key), i, out[i]));
    }
    return out;
  }
  Vec3d vec3(const std::string& key, Vec3d fallback) const {
    return has(key) ? vec3(key) : fallback;
  }
  std::array<bool, 3> bool3(const std::string& key, std::array<bool, 3> fallback) const {
    const toml::node* n = t_.get(key);
    if (!n) return fallback;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3)
      throw SceneError(
          fmt::format("{} = {}: must be an array of 3 booleans", name(key), describe(*n)));
    std::array<bool, 3> out{};
    for (size_t i = 0; i < 3; ++i) {
      auto b = a->get(i)->as_boolean();
      if (!b) throw SceneError(fmt::format("{}[{}]: must be true or false", name(key), i));
      out[i] = b->get();
    }
    return out;
  }
  const toml::table* table(const std::string& key) const {
    const toml::node* n = t_.get(key);
    if (!n) return nullptr;
    if (auto t = n->as_table()) return t;
    throw SceneError(fmt::format("{} = {}: must be a table", name(key), describe(*n)));
  }

 private:
  const toml::table& t_;
  std::string path_;
};

void require(bool ok, const std::string& key, double value, const std::string& allowed) {
  if (!ok) throw SceneError(fmt::format("{} = {}: {}", key, value, allowed));
}

// [stability]: the blow-up watch (kernels/engine.cpp, Engine::check_health).
void parse_stability(const Section& top, StabilitySpec& w) {
  const toml::table* t = top.table("stability");
  if (!t) return;
  const Section st(*t, "stability", {"check_every", "max_overlap", "energy_jump"});
  if (st.has("check_every")) {
    const std::int64_t n = st.integer("check_every");
    require(n >= 1 && n <= 1000000, "stability.check_every", static_cast<double>(n),
            "must be an integer in [1, 1e6] (steps between checks)");
    w.check_every = static_cast<long>(n);
  }
  w.max_overlap = st.number("max_overlap", w.max_overlap);
  require(w.max_overlap > 0 && w.max_overlap <= 2, "stability.max_overlap", w.max_overlap,
          "must lie in (0, 2] (fraction of the smaller radius)");
  w.energy_jump = st.number("energy_jump", w.energy_jump);
  require(w.energy_jump > 1 && std::isfinite(w.energy_jump), "stability.energy_jump", w.energy_jump,
          "must be a finite number > 1 (growth factor between checks)");
}

double positive(const Section& s, const std::string& key, double fallback,
                const std::string& unit) {
  const double v = s.number(key, fallback);
  require(v > 0 && std::isfinite(v), s.name(key), v, "must be > 0 (" + unit + ")");
  return v;
}

Material parse_material(const toml::table* t, const std::string& path, Material m) {
  if (!t) return m;
  const Section s(*t, path,
                  {"density", "youngs_modulus", "poisson_ratio", "restitution", "friction"});
  m.density = positive(s, "density", m.density, "kg/m^3");
  m.youngs_modulus = positive(s, "youngs_modulus", m.youngs_modulus, "Pa");
  m.poisson_ratio = s.number("poisson_ratio", m.poisson_ratio);
  require(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5, s.name("poisson_ratio"), m.poisson_ratio,
          "must lie in (-1, 0.5)");
  m.restitution = s.number("restitution", m.restitution);
  require(m.restitution > 0 && m.restitution <= 1, s.name("restitution"), m.restitution,
          "must lie in (0, 1]");
  m.friction = s.number("friction", m.friction);
  require(m.friction >= 0 && std::isfinite(m.friction), s.name("friction"), m.friction,
          "must be >= 0");
  return m;
}

double unit_check(const Section& s, const std::string& key, const Vec3d& v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (!(n > 0))
    throw SceneError(
        fmt::format("{} = [{}, {}, {}]: must be a non-zero vector", s.name(key), v[0], v[1], v[2]));
  return n;
}

WallSpec parse_wall(const toml::table& t, const std::string& path) {
  WallSpec w;
  w.name = path;
  const toml::node* type = t.get("type");
  if (!type || !type->is_string())
    throw SceneError(
        fmt::format("{}.type: missing or not a string; allowed values are plane, "
                    "rectangle, cylinder, floor_with_hole",
                    path));
  const std::string kind = *type->value<std::string>();
  if (kind == "plane") {
    const Section s(t, path, {"type", "point", "normal"});
    w.type = WallType::plane;
    w.point = s.vec3("point");
    w.normal = s.vec3("normal");
    unit_check(s, "normal", w.normal);
  } else if (kind == "rectangle") {
    const Section s(t, path, {"type", "center", "normal", "axis_u", "half_size"});
    w.type = WallType::rectangle;
    w.point = s.vec3("center");
    w.normal = s.vec3("normal");
    unit_check(s, "normal", w.normal);
    w.axis_u = s.vec3("axis_u");
    unit_check(s, "axis_u", w.axis_u);
    const toml::array* hs = s.node("half_size") ? s.node("half_size")->as_array() : nullptr;
    if (!hs || hs->size() != 2)
      throw SceneError(path +
                       ".half_size: must be an array of 2 positive numbers [along axis_u, "
                       "along normal x axis_u] (m)");
    for (size_t i = 0; i < 2; ++i) {
      auto f = hs->get(i)->value<double>();
      if (!f || !(*f > 0))
        throw SceneError(fmt::format("{}.half_size[{}]: must be a number > 0 (m)", path, i));
      (i == 0 ? w.half_u : w.half_v) = *f;
    }
    const double c = std::fabs(w.normal[0] * w.axis_u[0] + w.normal[1] * w.axis_u[1] +
                               w.normal[2] * w.axis_u[2]) /
                     (unit_check(s, "normal", w.normal) * unit_check(s, "axis_u", w.axis_u));
    if (c > 1 - 1e-9) throw SceneError(path + ".axis_u: must not be parallel to the normal");
  } else if (kind == "cylinder") {
    const Section s(t, path, {"type", "point", "axis", "radius"});
    w.type = WallType::cylinder;
    w.point = s.vec3("point");
    w.axis = s.vec3("axis");
    unit_check(s, "axis", w.axis);
    w.radius = positive(s, "radius", 0.0, "m");
  } else if (kind == "floor_with_hole") {
    const Section s(t, path,
                    {"type", "point", "normal", "hole", "hole_diameter", "slot_axis", "open"});
    w.type = WallType::floor_with_hole;
    w.point = s.vec3("point");
    w.normal = s.vec3("normal", {0, 0, 1});
    unit_check(s, "normal", w.normal);
    w.hole = s.choice("hole", {"circle", "slot"}, "circle") == "circle" ? HoleShape::circle
                                                                        : HoleShape::slot;
    w.hole_diameter = positive(s, "hole_diameter", 0.0, "m; circle diameter or slot width");
    w.axis_u = s.vec3("slot_axis", {0, 1, 0});
    if (w.hole == HoleShape::slot) {
      const double c = std::fabs(w.normal[0] * w.axis_u[0] + w.normal[1] * w.axis_u[1] +
                                 w.normal[2] * w.axis_u[2]) /
                       (unit_check(s, "normal", w.normal) * unit_check(s, "slot_axis", w.axis_u));
      if (c > 1e-9)
        throw SceneError(path +
                         ".slot_axis: must lie in the floor plane (normal to "
                         "'normal')");
    }
    w.open = s.boolean("open", true);
  } else {
    throw SceneError(
        fmt::format("{}.type = \"{}\": allowed values are plane, rectangle, cylinder, "
                    "floor_with_hole",
                    path, kind));
  }
  return w;
}

GrainSpec parse_grain(const toml::table& t, const std::string& path) {
  const Section s(t, path, {"id", "diameter", "position", "velocity", "angular_velocity"});
  GrainSpec g;
  g.id = s.integer("id");
  require(g.id >= 0, s.name("id"), static_cast<double>(g.id), "must be >= 0");
  g.diameter = positive(s, "diameter", 0.0, "m");
  g.position = s.vec3("position");
  g.velocity = s.vec3("velocity", {0, 0, 0});
  g.angular_velocity = s.vec3("angular_velocity", {0, 0, 0});
  return g;
}

// Put "a.b.c = value" into the table, creating tables on the way.
void apply_override(toml::table& root, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw SceneError(
        fmt::format("--set {}: expected key=value, e.g. run.duration=0.5", assignment));
  const std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + text);
  } catch (const toml::parse_error&) {
    parsed = toml::table{{"v", text}};  // a bare word: a string
  }
  std::vector<std::string> parts;
  std::stringstream ss(key);
  for (std::string p; std::getline(ss, p, '.');) {
    if (p.empty())
      throw SceneError(fmt::format("--set {}: empty component in key '{}'", assignment, key));
    parts.push_back(p);
  }
  toml::table* t = &root;
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    toml::node* n = t->get(parts[i]);
    if (!n) {
      t->insert(parts[i], toml::table{});
      n = t->get(parts[i]);
    }
    if (!n->is_table())
      throw SceneError(
          fmt::format("--set {}: '{}' is not a table (arrays such as [[grains]] "
                      "cannot be set from the command line)",
                      assignment, parts[i]));
    t = n->as_table();
  }
  t->insert_or_assign(parts.back(), *parsed.get("v"));
}

double parse_timestep(const Section& s) {
  const toml::node* n = s.node("timestep");
  if (!n) return 0;
  if (n->is_string()) {
    const std::string v = *n->value<std::string>();
    if (v == "auto") return 0;
    throw SceneError(
        fmt::format("{} = \"{}\": must be a number > 0 (s) or \"auto\"", s.name("timestep"), v));
  }
  const double dt = s.number("timestep");
  require(dt > 0 && std::isfinite(dt), s.name("timestep"), dt,
          "must be a number > 0 (s) or \"auto\"");
  return dt;
}

// run.recommendation: `silodem accuracy`'s recommended.json for these grains; "auto" then takes
// its step. A file that is missing, malformed or out of range is an error, never ignored.
// run.rebuild_every: 0 (on displacement, the default) or a fixed interval in steps;
// run.list_check_max_interval: the most steps between two looks at the displacement.
void parse_rebuild_every(const Section& run, RunSettings& rs) {
  if (run.has("rebuild_every")) {
    const std::int64_t n = run.integer("rebuild_every");
    require(n >= 0 && n <= 1000000, "run.rebuild_every", static_cast<double>(n),
            "must be 0 (rebuild when a grain has moved half the skin) or a number of steps in "
            "[1, 1e6] (rebuild every N steps, unchecked: contacts that form between builds are "
            "missed)");
    rs.rebuild_every = static_cast<long>(n);
  }
  if (run.has("device_block")) {
    const std::int64_t b = run.integer("device_block");
    require(b == 0 || (b >= 32 && b <= 1024 && b % 32 == 0), "run.device_block",
            static_cast<double>(b),
            "must be 0 (automatic) or a multiple of 32 in [32, 1024] (threads per block of the "
            "pair and gather passes on a GPU)");
    rs.device_block = static_cast<int>(b);
  }
  if (run.has("gather_lanes")) {
    const std::int64_t l = run.integer("gather_lanes");
    require(l == 0 || l == 1 || l == 2 || l == 4 || l == 8 || l == 16 || l == 32,
            "run.gather_lanes", static_cast<double>(l),
            "must be 0 (automatic), 1, 2, 4, 8, 16 or 32 (vector lanes per grain in the gather)");
    require(rs.device_block == 0 || l <= rs.device_block, "run.gather_lanes",
            static_cast<double>(l),
            fmt::format("must not exceed run.device_block = {}", rs.device_block));
    rs.gather_lanes = static_cast<int>(l);
  }
  if (run.has("kick_drift")) {
    const std::string k = run.string("kick_drift");
    const auto f = std::find_if(std::begin(kDriftFusions), std::end(kDriftFusions),
                                [&](DriftFusion d) { return k == drift_fusion_name(d); });
    if (f == std::end(kDriftFusions))
      throw SceneError(fmt::format(
          "run.kick_drift = \"{}\": must be \"auto\", \"fused\" or \"apart\" (a step's gather "
          "and the next step's kick-drift in one pass or two; the same trajectory either way)",
          k));
    rs.drift_fusion = *f;
  }
  if (!run.has("list_check_max_interval")) return;
  const std::int64_t k = run.integer("list_check_max_interval");
  require(k >= 1 && k <= 10000, "run.list_check_max_interval", static_cast<double>(k),
          "must be a number of steps in [1, 10000] (the most steps between two host looks at "
          "the neighbour-list displacement; 1: every step)");
  rs.list_check_max_interval = static_cast<long>(k);
}

void parse_recommendation(const Section& run, const std::string& base_dir, RunSettings& rs) {
  if (!run.has("recommendation")) return;
  fs::path p = run.string("recommendation");
  if (p.is_relative()) p = fs::path(base_dir) / p;
  const std::string key = run.name("recommendation");
  if (rs.timestep > 0)
    throw SceneError(
        fmt::format("{} = '{}' sets the step of timestep = \"auto\", but {} is a "
                    "number; give one or the other",
                    key, p.string(), run.name("timestep")));
  std::ifstream in(p);
  if (!in) throw SceneError(fmt::format("{}: cannot open '{}'", key, p.string()));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw SceneError(fmt::format("{}: '{}' is not JSON: {}", key, p.string(), e.what()));
  }
  auto number = [&](const char* field) {
    if (!j.is_object() || !j.contains(field) || !j[field].is_number())
      throw SceneError(fmt::format("{}: '{}' has no number '{}' (written by silodem accuracy?)",
                                   key, p.string(), field));
    return j[field].get<double>();
  };
  const double dt = number("dt_over_rayleigh"), limit = number("dt_limit_over_rayleigh");
  if (!(dt > 0) || !(dt <= limit))
    throw SceneError(
        fmt::format("{}: dt_over_rayleigh = {} in '{}' must lie in (0, "
                    "dt_limit_over_rayleigh = {}]",
                    key, dt, p.string(), limit));
  if (!j.contains("precision") || !j["precision"].is_string())
    throw SceneError(
        fmt::format("{}: '{}' has no string 'precision' (written by silodem "
                    "accuracy, which records the precision it measured)",
                    key, p.string()));
  if (j["precision"] != Runtime::precision())
    throw SceneError(
        fmt::format("{}: '{}' was measured with precision {}; this build is {} "
                    "(SILODEM_PRECISION): use a recommendation of this build",
                    key, p.string(), j["precision"].dump(), Runtime::precision()));
  rs.recommendation = p.string();
  rs.recommended_fraction_rayleigh = dt;
}

void validate_grains(const Scene& sc, const std::string& where) {
  const auto& g = sc.system.grains;
  if (g.empty())
    throw SceneError("the scene has no grains: give [[grains]] tables or scene.grains_file");
  std::unordered_set<std::int64_t> ids;
  const DomainSpec& d = sc.system.domain;
  for (size_t i = 0; i < g.size(); ++i) {
    if (!ids.insert(g[i].id).second)
      throw SceneError(fmt::format("{}: grain id {} appears more than once", where, g[i].id));
    for (int a = 0; a < 3; ++a) {
      const char ax = "xyz"[a];
      const double x = g[i].position[a];
      if (!(x >= d.min[a] && x <= d.max[a]))
        throw SceneError(
            fmt::format("{}: grain {} has {} = {} m, outside the domain [{}, {}] "
                        "(scene.domain.min/max)",
                        where, g[i].id, ax, x, d.min[a], d.max[a]));
    }
  }
}

// [[name]]: an array of tables, each parsed by parse(table, "name[i]") into one element.
template <class Parse>
auto parse_table_array(const toml::node& node, const char* name, Parse parse) {
  std::vector<decltype(parse(std::declval<const toml::table&>(), std::string()))> out;
  const toml::array* a = node.as_array();
  if (!a) throw SceneError(fmt::format("{0}: must be an array of tables, written [[{0}]]", name));
  for (size_t i = 0; i < a->size(); ++i) {
    const toml::table* t = a->get(i)->as_table();
    if (!t) throw SceneError(fmt::format("{}[{}]: must be a table", name, i));
    out.push_back(parse(*t, fmt::format("{}[{}]", name, i)));
  }
  return out;
}

Scene build_particles_scene(const toml::table& root, const std::string& source,
                            const std::string& base_dir) {
  Scene sc;
  sc.source = source;
  const Section top(root, "",
                    {"scene", "grain_material", "wall_material", "grains", "walls", "run", "output",
                     "stability"});
  const toml::table* scene_t = top.table("scene");
  if (!scene_t) throw SceneError("missing table [scene]");
  const Section scene(*scene_t, "scene", {"kind", "gravity", "domain", "grains_file"});
  sc.kind = scene.choice("kind", {"particles"}, "particles");
  sc.system.gravity = scene.vec3("gravity", {0, 0, -9.81});
  const toml::table* dom_t = scene.table("domain");
  if (!dom_t)
    throw SceneError("missing key scene.domain = {min = [...], max = [...], periodic = [...]}");
  const Section dom(*dom_t, "scene.domain", {"min", "max", "periodic"});
  sc.system.domain.min = dom.vec3("min");
  sc.system.domain.max = dom.vec3("max");
  sc.system.domain.periodic = dom.bool3("periodic", {false, false, false});
  for (int a = 0; a < 3; ++a)
    if (!(sc.system.domain.max[a] > sc.system.domain.min[a]))
      throw SceneError(fmt::format("scene.domain: max[{0}] = {1} must exceed min[{0}] = {2}", a,
                                   sc.system.domain.max[a], sc.system.domain.min[a]));

  sc.system.grain_material =
      parse_material(top.table("grain_material"), "grain_material", Material{});
  sc.system.wall_material = parse_material(top.table("wall_material"), "wall_material",
                                           Material{1500.0, 1e8, 0.3, 0.9, 0.5});

  std::string where = source;
  const toml::node* grains = root.get("grains");
  if (grains && scene.has("grains_file"))
    throw SceneError("give either [[grains]] or scene.grains_file, not both");
  if (scene.has("grains_file")) {
    fs::path p = scene.string("grains_file");
    if (p.is_relative()) p = fs::path(base_dir) / p;
    sc.system.grains = read_grains_csv(p.string());
    where = p.string();
  } else if (grains) {
    sc.system.grains = parse_table_array(*grains, "grains", parse_grain);
  }
  if (const toml::node* walls = root.get("walls"))
    sc.system.walls = parse_table_array(*walls, "walls", parse_wall);

  if (const toml::table* run_t = top.table("run")) {
    const Section run(*run_t, "run",
                      {"duration", "timestep", "force_timestep", "skin", "rebuild_every",
                       "list_check_max_interval", "initial_overlap_tolerance", "recommendation",
                       "device_block", "gather_lanes", "kick_drift"});
    sc.run.duration = positive(run, "duration", 0.0, "simulated seconds");
    sc.run.timestep = parse_timestep(run);
    parse_recommendation(run, base_dir, sc.run);
    sc.run.force_timestep = run.boolean("force_timestep", false);
    sc.run.skin = run.number("skin", sc.run.skin);
    require(sc.run.skin >= 0 && sc.run.skin <= 10, "run.skin", sc.run.skin,
            "must lie in [0, 10] grain diameters");
    parse_rebuild_every(run, sc.run);
    sc.run.initial_overlap_tolerance =
        run.number("initial_overlap_tolerance", sc.run.initial_overlap_tolerance);
    require(sc.run.initial_overlap_tolerance >= 0 && sc.run.initial_overlap_tolerance < 0.5,
            "run.initial_overlap_tolerance", sc.run.initial_overlap_tolerance,
            "must lie in [0, 0.5) (fraction of the smaller diameter)");
  } else {
    throw SceneError("missing table [run] (at least run.duration)");
  }
  if (const toml::table* out_t = top.table("output")) {
    const Section out(*out_t, "output", {"snapshot_every"});
    sc.output.snapshot_every = out.number("snapshot_every", 0.0);
    require(sc.output.snapshot_every >= 0 && std::isfinite(sc.output.snapshot_every),
            "output.snapshot_every", sc.output.snapshot_every,
            "must be >= 0 (simulated seconds; 0 = first and last only)");
  }
  parse_stability(top, sc.system.stability);
  validate_grains(sc, where);
  // Point-contact rim model: a grain wider than a circular hole would touch the whole rim.
  double d_max = 0;
  for (const GrainSpec& g : sc.system.grains) d_max = std::max(d_max, g.diameter);
  for (const WallSpec& w : sc.system.walls)
    if (w.type == WallType::floor_with_hole && w.hole == HoleShape::circle &&
        w.hole_diameter <= d_max)
      throw SceneError(
          fmt::format("{}.hole_diameter = {}: a circular orifice must be wider than the "
                      "largest grain ({} m); the rim is a point contact",
                      w.name, w.hole_diameter, d_max));
  sc.system.overlap_tolerance = sc.run.initial_overlap_tolerance;
  return sc;
}

Scene build_silo_scene(const toml::table& root, const std::string& source,
                       const std::string& base_dir, const std::string& kind) {
  Scene sc;
  sc.source = source;
  sc.kind = kind;
  sc.is_silo = true;
  const bool q2d = kind == "silo_quasi2d";
  const Section top(
      root, "",
      {"scene", "grain_material", "wall_material", "protocol", "run", "output", "stability"});
  const toml::table* scene_t = top.table("scene");
  if (!scene_t) throw SceneError("missing table [scene]");
  std::vector<std::string> keys = {"kind",         "grain_diameter", "orifice_diameter",
                                   "height",       "grain_count",    "gravity",
                                   "outlet_depth", "detector_depth", "fill_bottom"};
  if (q2d) {
    keys.push_back("width");
    keys.push_back("thickness");
  } else {
    keys.push_back("diameter");
  }
  const Section scene(*scene_t, "scene", keys);
  SiloGeometry& g = sc.silo.geometry;
  g.kind = q2d ? SiloKind::quasi2d : SiloKind::cylindrical;
  const double d = positive(scene, "grain_diameter", q2d ? 0.01 : 0.092, "m");
  g.grain_diameter = d;
  g.orifice_diameter = positive(scene, "orifice_diameter", 3 * d, "m");
  if (q2d) {
    g.width = positive(scene, "width", 40.2 * d, "m");
    g.thickness = positive(scene, "thickness", 1.1 * d, "m");
    require(g.thickness >= d, "scene.thickness", g.thickness,
            fmt::format("must be at least one grain diameter ({} m)", d));
  } else {
    g.width = positive(scene, "diameter", 21.7 * d, "m");
  }
  g.height = positive(scene, "height", (q2d ? 65.0 : 65.2) * d, "m");
  const double wide = q2d ? g.width : g.width;
  require(g.orifice_diameter < wide - d, "scene.orifice_diameter", g.orifice_diameter,
          fmt::format("must be narrower than the silo {} ({} m) minus a grain",
                      q2d ? "width" : "diameter", wide));
  if (!q2d)
    require(g.orifice_diameter > d, "scene.orifice_diameter", g.orifice_diameter,
            fmt::format("must exceed the grain diameter ({} m): the rim is a point contact", d));
  require(g.width >= 3 * d, q2d ? "scene.width" : "scene.diameter", g.width,
          "must be at least 3 grain diameters");
  const double grain_count = scene.number("grain_count", q2d ? 2500 : 16000);
  require(grain_count >= 1 && grain_count == std::floor(grain_count), "scene.grain_count",
          grain_count, "must be a whole number >= 1");
  g.gravity = scene.number("gravity", 9.81);
  require(g.gravity > 0 && std::isfinite(g.gravity), "scene.gravity", g.gravity,
          "must be > 0 (m/s^2, along -z): without gravity the silo never discharges nor clogs");
  g.outlet_depth = positive(scene, "outlet_depth", 5 * d, "m below the floor");
  g.detector_depth = positive(scene, "detector_depth", d, "m below the floor");
  require(g.detector_depth < g.outlet_depth, "scene.detector_depth", g.detector_depth,
          fmt::format("must be above the re-injection depth scene.outlet_depth = {} m",
                      g.outlet_depth));
  g.fill_bottom = scene.number("fill_bottom", (q2d ? 30.0 : 42.0) * d);
  require(g.fill_bottom >= 0 && g.fill_bottom < g.height - 2 * d, "scene.fill_bottom",
          g.fill_bottom,
          fmt::format("must lie in [0, height - 2 d) = [0, {}) m", g.height - 2 * d));
  const long capacity = g.capacity();
  require(grain_count <= capacity, "scene.grain_count", grain_count,
          fmt::format("does not fit the silo at random close packing (at most {} grains of {} m in "
                      "this silo); lower it or enlarge the silo",
                      capacity, d));

  Material grain{q2d ? 1500.0 : 2500.0, 1e8, 0.3, 0.9, 0.5};
  sc.system.grain_material = parse_material(top.table("grain_material"), "grain_material", grain);
  sc.system.wall_material = parse_material(top.table("wall_material"), "wall_material",
                                           Material{grain.density, 1e8, 0.3, 0.9, 0.5});

  ProtocolParams& pp = sc.silo.protocol;
  pp.grain_count = static_cast<long>(grain_count);
  pp.t_wait = 10 * std::sqrt(g.orifice_diameter / g.gravity);
  pp.t_relax = std::sqrt(12 * d / g.gravity);
  // 1e-9 J is the reference study's threshold for the quasi-2D silo; a 3D pile of 16 000
  // grains of a kilogram keeps ringing near 1e-3 J for tens of seconds (measured).
  pp.settle_kinetic_energy = q2d ? 1e-9 : 1e-3;
  pp.settle_max_time = q2d ? 20 : 30;
  pp.fill_interval = q2d ? 0.02 : 0.05;
  pp.fill_batch = q2d ? 60 : 400;
  sc.silo.fill_velocity = q2d ? 1.0 : 2.0;
  sc.silo.perturb_width = 20 * d;
  sc.silo.perturb_height = 6 * d;
  if (const toml::table* pt = top.table("protocol")) {
    const Section pr(*pt, "protocol",
                     {"avalanches",
                      "count_first",
                      "t_wait",
                      "t_pert",
                      "t_relax",
                      "seed",
                      "settle_kinetic_energy",
                      "settle_max_time",
                      "settle_timeout",
                      "fill_interval",
                      "fill_batch",
                      "fill_velocity",
                      "fill_max_time",
                      "max_avalanche_time",
                      "perturb_width",
                      "perturb_height",
                      "perturb_velocity",
                      "perturb_drive",
                      "perturb_max_force",
                      "perturb_max_overlap",
                      "check_interval",
                      "early_clog_kinetic_energy",
                      "fill_gravity",
                      "align_steps"});
    if (pr.has("avalanches")) {
      const double a = pr.number("avalanches");
      require(a >= 1 && a <= 1e9 && a == std::floor(a), "protocol.avalanches", a,
              "must be a whole number in [1, 1e9]");
      pp.avalanches = static_cast<long>(a);
    }
    pp.count_first = pr.boolean("count_first", false);
    pp.t_wait = positive(pr, "t_wait", pp.t_wait, "s");
    pp.t_pert = positive(pr, "t_pert", pp.t_pert, "s");
    pp.t_relax = positive(pr, "t_relax", pp.t_relax, "s");
    if (pr.has("seed")) {
      const std::int64_t seed = pr.integer("seed");
      require(seed >= 0, "protocol.seed", static_cast<double>(seed), "must be >= 0");
      sc.silo.seed = static_cast<std::uint64_t>(seed);
    }
    pp.settle_kinetic_energy = positive(pr, "settle_kinetic_energy", pp.settle_kinetic_energy, "J");
    pp.settle_max_time = positive(pr, "settle_max_time", pp.settle_max_time, "s");
    pp.settle_open_at_cap = pr.choice("settle_timeout", {"stop", "open"}, "stop") == "open";
    pp.fill_interval = positive(pr, "fill_interval", pp.fill_interval, "s");
    if (pr.has("fill_batch")) {
      const double b = pr.number("fill_batch");
      require(b >= 1 && b <= 1e9 && b == std::floor(b), "protocol.fill_batch", b,
              "must be a whole number in [1, 1e9] (grains per batch, at most)");
      pp.fill_batch = static_cast<long>(b);
    }
    sc.silo.fill_velocity = pr.number("fill_velocity", sc.silo.fill_velocity);
    require(sc.silo.fill_velocity >= 0 && std::isfinite(sc.silo.fill_velocity),
            "protocol.fill_velocity", sc.silo.fill_velocity,
            "must be a finite speed >= 0 (m/s, downwards)");
    pp.fill_max_time = positive(pr, "fill_max_time", pp.fill_max_time, "s");
    pp.max_avalanche_time = positive(pr, "max_avalanche_time", pp.max_avalanche_time, "s");
    pp.early_clog_kinetic_energy =
        pr.number("early_clog_kinetic_energy", pp.early_clog_kinetic_energy);
    require(pp.early_clog_kinetic_energy >= 0 && std::isfinite(pp.early_clog_kinetic_energy),
            "protocol.early_clog_kinetic_energy", pp.early_clog_kinetic_energy,
            "must be 0 (off: wait t_wait) or a kinetic energy in J > 0 below which the grains "
            "over the orifice count as at rest");
    sc.silo.perturb_width = positive(pr, "perturb_width", sc.silo.perturb_width, "m");
    sc.silo.perturb_height = positive(pr, "perturb_height", sc.silo.perturb_height, "m");
    if (pr.has("perturb_velocity"))
      sc.silo.perturb_velocity = positive(pr, "perturb_velocity", 0.0, "m/s, upwards");
    {
      std::vector<std::string> drives;
      for (PerturbDrive d : kPerturbDrives) drives.push_back(perturb_drive_name(d));
      const std::string drive =
          pr.choice("perturb_drive", drives, perturb_drive_name(sc.silo.perturb_drive));
      for (PerturbDrive d : kPerturbDrives)
        if (drive == perturb_drive_name(d)) sc.silo.perturb_drive = d;
    }
    sc.silo.perturb_max_force = positive(pr, "perturb_max_force", sc.silo.perturb_max_force,
                                         "grain weights: the force_limited drive's cap");
    if (pr.has("perturb_max_overlap")) {
      const double o = pr.number("perturb_max_overlap");
      require(o > 0 && o < 1, "protocol.perturb_max_overlap", o,
              "must lie in (0, 1) radii: the overlap of one grain pressed on another at which "
              "the force_limited drive's pull is capped");
      sc.silo.perturb_max_overlap = o;
    }
    pp.check_interval = positive(pr, "check_interval", pp.check_interval, "s");
    if (pr.has("align_steps")) {
      const double a = pr.number("align_steps");
      require(a >= 1 && a <= 1e6 && a == std::floor(a), "protocol.align_steps", a,
              "must be a whole number of steps in [1, 1e6] (1: the protocol acts at the exact "
              "step)");
      pp.align_steps = static_cast<long>(a);
    }
    pp.fill_gravity = pr.number("fill_gravity", pp.fill_gravity);
    require(pp.fill_gravity >= 0 && pp.fill_gravity <= 1e5, "protocol.fill_gravity",
            pp.fill_gravity,
            "must be 0 (fill under the scene's gravity) or a gravity in m/s^2 in (0, 1e5] for "
            "the fill alone");
  }
  pp.gravity = g.gravity;
  if (sc.silo.perturb_velocity == 0) sc.silo.perturb_velocity = 6 * d / pp.t_pert;
  sc.silo.perturb_pull_cap =
      hertz_force_weights(sc.system.grain_material, d, g.gravity, sc.silo.perturb_max_overlap);
  require(sc.silo.perturb_width >= g.orifice_diameter, "protocol.perturb_width",
          sc.silo.perturb_width,
          fmt::format("the perturbation region must contain the orifice: at least "
                      "scene.orifice_diameter = {} m",
                      g.orifice_diameter));
  require(sc.silo.perturb_height >= d, "protocol.perturb_height", sc.silo.perturb_height,
          fmt::format("must be at least one grain diameter ({} m) to reach the arch", d));

  if (const toml::table* run_t = top.table("run")) {
    const Section run(
        *run_t, "run",
        // No initial_overlap_tolerance: a silo's grains are placed by its fill, clear of
        // each other and of the walls.
        {"timestep", "force_timestep", "skin", "rebuild_every", "list_check_max_interval",
         "recommendation", "device_block", "gather_lanes", "kick_drift"});
    sc.run.timestep = parse_timestep(run);
    parse_recommendation(run, base_dir, sc.run);
    sc.run.force_timestep = run.boolean("force_timestep", false);
    sc.run.skin = run.number("skin", sc.run.skin);
    require(sc.run.skin >= 0 && sc.run.skin <= 10, "run.skin", sc.run.skin,
            "must lie in [0, 10] grain diameters");
    parse_rebuild_every(run, sc.run);
  }
  if (const toml::table* out_t = top.table("output")) {
    const Section out(*out_t, "output", {"snapshot_at_clog"});
    sc.silo.snapshot_at_clog = out.boolean("snapshot_at_clog", false);
  }
  sc.system = [&] {
    SystemSpec sys = silo_system(g, sc.system.grain_material, sc.system.wall_material);
    return sys;
  }();
  parse_stability(top, sc.system.stability);
  return sc;
}

}  // namespace

namespace {

void flatten_toml(const toml::table& t, const std::string& prefix,
                  std::map<std::string, std::string>& out) {
  for (const auto& [key, node] : t) {
    const std::string name =
        prefix.empty() ? std::string(key.str()) : prefix + "." + std::string(key.str());
    if (const toml::table* sub = node.as_table()) {
      flatten_toml(*sub, name, out);
    } else {
      std::ostringstream o;
      node.visit([&](const auto& v) { o << v; });
      out[name] = o.str();
    }
  }
}

}  // namespace

std::vector<std::string> differing_scene_keys(const std::string& toml_a,
                                              const std::string& toml_b) {
  std::map<std::string, std::string> a, b;
  try {
    flatten_toml(toml::parse(toml_a), "", a);
    flatten_toml(toml::parse(toml_b), "", b);
  } catch (const toml::parse_error&) {
    return {"(the whole file: it is not valid TOML)"};
  }
  std::vector<std::string> keys;
  for (const auto& [k, v] : a)
    if (const auto it = b.find(k); it == b.end() || it->second != v) keys.push_back(k);
  for (const auto& [k, v] : b)
    if (a.find(k) == a.end()) keys.push_back(k);
  std::sort(keys.begin(), keys.end());
  return keys;
}

std::vector<GrainSpec> read_grains_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw SceneError(fmt::format("scene.grains_file: cannot open '{}'", path));
  std::string line;
  if (!std::getline(in, line)) throw SceneError(fmt::format("{}: empty file", path));
  auto trim = [](std::string s) {
    while (!s.empty() && (s.back() == '\r' || s.back() == ' ')) s.pop_back();
    while (!s.empty() && s.front() == ' ') s.erase(s.begin());
    return s;
  };
  // Velocities and spins may be left out together: such grains start at rest, as a [[grains]]
  // table without them does.
  const std::string full = "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz";
  const std::string at_rest = "id,diameter,x,y,z";
  std::string header;
  for (char c : trim(line))
    if (c != ' ') header += c;
  if (header != full && header != at_rest)
    throw SceneError(fmt::format("{}: header is '{}', expected '{}' or '{}' (grains at rest)", path,
                                 trim(line), full, at_rest));
  const size_t columns = header == full ? 11 : 5;
  std::vector<GrainSpec> out;
  long lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (trim(line).empty()) continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(trim(c));
    if (cells.size() != columns)
      throw SceneError(fmt::format("{}:{}: {} columns, expected {} ({})", path, lineno,
                                   cells.size(), columns, header));
    double v[11] = {};
    for (size_t k = 0; k < columns; ++k) {
      try {
        size_t used = 0;
        v[k] = std::stod(cells[k], &used);
        if (used != cells[k].size()) throw std::invalid_argument("trailing");
      } catch (const std::exception&) {
        static const char* const column[11] = {"id", "diameter", "x",  "y",  "z", "vx",
                                               "vy", "vz",       "wx", "wy", "wz"};
        throw SceneError(fmt::format("{}:{}: column '{}' = '{}' is not a number", path, lineno,
                                     column[k], cells[k]));
      }
      if (!std::isfinite(v[k]))
        throw SceneError(fmt::format("{}:{}: column {} is not finite", path, lineno, k + 1));
    }
    GrainSpec g;
    g.id = static_cast<std::int64_t>(v[0]);
    if (static_cast<double>(g.id) != v[0] || g.id < 0)
      throw SceneError(
          fmt::format("{}:{}: id = {} must be a non-negative integer", path, lineno, cells[0]));
    g.diameter = v[1];
    if (!(g.diameter > 0))
      throw SceneError(fmt::format("{}:{}: diameter = {} must be > 0 (m)", path, lineno, cells[1]));
    g.position = {v[2], v[3], v[4]};
    g.velocity = {v[5], v[6], v[7]};
    g.angular_velocity = {v[8], v[9], v[10]};
    out.push_back(g);
  }
  return out;
}

Scene parse_scene(const std::string& text, const std::string& source, const std::string& base_dir,
                  const std::vector<std::string>& overrides) {
  toml::table root;
  try {
    root = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw SceneError(fmt::format("{}:{}:{}: {}", source, e.source().begin.line,
                                 e.source().begin.column, e.description()));
  }
  for (const std::string& o : overrides) apply_override(root, o);
  const toml::table* scene = root["scene"].as_table();
  std::string kind = "particles";
  if (scene && scene->contains("kind")) {
    auto k = (*scene)["kind"].value<std::string>();
    if (!k)
      throw SceneError(
          "scene.kind: must be a string; allowed values are particles, silo_quasi2d, silo3d");
    kind = *k;
  }
  Scene sc;
  if (kind == "particles") {
    sc = build_particles_scene(root, source, base_dir);
  } else if (kind == "silo_quasi2d" || kind == "silo3d") {
    sc = build_silo_scene(root, source, base_dir, kind);
  } else {
    throw SceneError(fmt::format(
        "scene.kind = \"{}\": allowed values are particles, silo_quasi2d, silo3d", kind));
  }
  // The record (and a resumed run) must find the recommendation and the grains from anywhere.
  if (!sc.run.recommendation.empty())
    if (toml::table* run = root["run"].as_table())
      run->insert_or_assign("recommendation",
                            fs::absolute(sc.run.recommendation).lexically_normal().string());
  if (toml::table* scene_table = root["scene"].as_table())
    if (auto file = (*scene_table)["grains_file"].value<std::string>()) {
      fs::path p = *file;
      if (p.is_relative()) p = fs::path(base_dir) / p;
      scene_table->insert_or_assign("grains_file", fs::absolute(p).lexically_normal().string());
    }
  std::ostringstream o;
  o << root;
  sc.resolved_toml = o.str();
  return sc;
}

Scene load_scene(const std::string& path, const std::vector<std::string>& overrides) {
  std::ifstream in(path);
  if (!in) throw SceneError(fmt::format("cannot open scene file '{}'", path));
  std::stringstream ss;
  ss << in.rdbuf();
  const fs::path base = fs::absolute(path).parent_path();
  return parse_scene(ss.str(), path, base.string(), overrides);
}

}  // namespace silodem
