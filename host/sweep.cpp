#include "sweep.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <toml++/toml.h>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#if defined(SILODEM_HAVE_MPI)
#include <mpi.h>
#endif

#include "host/csv_table.hpp"
#include "host/h5_id.hpp"
#include "host/output.hpp"
#include "host/protocol.hpp"
#include "host/run.hpp"
#include "host/scene.hpp"
#include "host/silo_device.hpp"
#include "host/silo_run.hpp"
#include "kernels/simulation.hpp"

namespace fs = std::filesystem;

namespace silodem {

namespace {

// A double NaN: nlohmann::json::value takes its type from the default (NAN is a float).
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct SweepError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// A TOML value as the literal `--set` takes.
std::string literal(const toml::node& n, const std::string& where) {
  if (auto i = n.as_integer()) return std::to_string(i->get());
  if (auto f = n.as_floating_point()) return fmt::format("{}", f->get());
  if (auto b = n.as_boolean()) return b->get() ? "true" : "false";
  if (auto str = n.as_string()) {
    std::ostringstream o;
    o << toml::value<std::string>(str->get());
    return o.str();
  }
  if (auto arr = n.as_array()) {
    std::ostringstream o;
    o << *arr;
    return o.str();
  }
  throw SweepError(fmt::format("{}: must be a number, boolean, string or array", where));
}

void flatten(const toml::table& t, const std::string& prefix, std::vector<std::string>& out) {
  for (const auto& [k, v] : t) {
    const std::string key =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table())
      flatten(*sub, key, out);
    else
      out.push_back(key + "=" + literal(v, "sweep.set." + key));
  }
}

void only_keys(const toml::table& t, const std::string& where,
               const std::set<std::string>& allowed) {
  for (const auto& [k, v] : t)
    if (!allowed.count(std::string(k.str()))) {
      std::string list;
      for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw SweepError(fmt::format("unknown key '{}.{}' (allowed: {})", where, k.str(), list));
    }
}

double number(const toml::table& t, const std::string& key, const std::string& where) {
  const toml::node* n = t.get(key);
  if (!n) throw SweepError(fmt::format("{}: missing key '{}'", where, key));
  if (auto f = n->as_floating_point()) return f->get();
  if (auto i = n->as_integer()) return static_cast<double>(i->get());
  throw SweepError(fmt::format("{}.{}: must be a number", where, key));
}

// axis.replicas: one whole number in [1, 999] per value of the axis, or absent.
std::vector<int> axis_replicas(const toml::table& t, const std::string& where, const SweepAxis& a) {
  const toml::node* n = t.get("replicas");
  if (!n) return {};
  const toml::array* arr = n->as_array();
  const std::string what = fmt::format(
      "{}.replicas ({}): must be an array of {} integers in [1, 999], the replicas of the points "
      "at each value",
      where, a.key, a.values.size());
  if (!arr) throw SweepError(what);
  if (arr->size() != a.values.size())
    throw SweepError(fmt::format("{}; it has {}", what, arr->size()));
  std::vector<int> out;
  for (size_t i = 0; i < arr->size(); ++i) {
    const auto* v = arr->get(i)->as_integer();
    if (!v || v->get() < 1 || v->get() > 999)
      throw SweepError(fmt::format("{}; [{}] is {}", what, i, literal(*arr->get(i), what)));
    out.push_back(static_cast<int>(v->get()));
  }
  return out;
}

// An [[axis]] over several keys: keys = ["scene.gravity", ...] and values = [[...], ...], one
// value per key in each entry.
std::vector<SweepAxis> parse_axis_of_keys(const toml::table& t, const std::string& where) {
  if (t.contains("key"))
    throw SweepError(fmt::format("{}: give either key = \"...\" or keys = [...], not both", where));
  if (t.contains("from") || t.contains("to") || t.contains("count") || t.contains("spacing"))
    throw SweepError(fmt::format(
        "{}: an axis over several keys takes values = [[...], ...] (one value per key in each "
        "entry), not a range",
        where));
  const toml::array* k = t["keys"].as_array();
  if (!k || k->size() < 2)
    throw SweepError(fmt::format(
        "{}.keys: must be an array of two or more scene keys (one key: key = \"...\")", where));
  std::vector<SweepAxis> axes;
  for (size_t i = 0; i < k->size(); ++i) {
    auto key = k->get(i)->value<std::string>();
    if (!key || key->empty())
      throw SweepError(
          fmt::format("{}.keys[{}]: must be a scene key such as \"scene.gravity\"", where, i));
    for (const SweepAxis& a : axes)
      if (a.key == *key)
        throw SweepError(fmt::format("{}.keys names {} twice: keep one", where, *key));
    SweepAxis a;
    a.key = *key;
    a.where = where;
    axes.push_back(a);
  }
  std::string names;
  for (const SweepAxis& a : axes) names += (names.empty() ? "" : ", ") + a.key;
  const toml::array* v = t["values"].as_array();
  if (!v || v->empty())
    throw SweepError(fmt::format("{}.values ({}): must be a non-empty array of [{}] entries", where,
                                 names, names));
  for (size_t j = 0; j < v->size(); ++j) {
    const toml::array* row = v->get(j)->as_array();
    if (!row || row->size() != axes.size())
      throw SweepError(
          fmt::format("{}.values[{}]: must be an array of {} values, one for each of {}; it is {}",
                      where, j, axes.size(), names, literal(*v->get(j), where)));
    for (size_t i = 0; i < axes.size(); ++i)
      axes[i].values.push_back(
          literal(*row->get(i), fmt::format("{}.values[{}][{}] ({})", where, j, i, axes[i].key)));
  }
  axes.front().replicas = axis_replicas(t, where, axes.front());
  return axes;
}

std::vector<SweepAxis> parse_axis(const toml::table& t, const std::string& where) {
  only_keys(t, where, {"key", "keys", "values", "from", "to", "count", "spacing", "replicas"});
  if (t.contains("keys")) return parse_axis_of_keys(t, where);
  SweepAxis a;
  a.where = where;
  auto key = t["key"].value<std::string>();
  if (!key || key->empty())
    throw SweepError(fmt::format(
        "{}.key: must be a scene key such as \"scene.orifice_diameter\" (or keys = [...] for "
        "several keys that move together)",
        where));
  a.key = *key;
  const bool list = t.contains("values"), range = t.contains("from") || t.contains("to");
  if (list == range)
    throw SweepError(
        fmt::format("{} ({}): give either values = [...] or a range from, to, count [, spacing]",
                    where, a.key));
  if (list) {
    const toml::array* v = t["values"].as_array();
    if (!v || v->empty())
      throw SweepError(fmt::format("{}.values ({}): must be a non-empty array", where, a.key));
    for (size_t i = 0; i < v->size(); ++i)
      a.values.push_back(literal(*v->get(i), fmt::format("{}.values[{}]", where, i)));
    a.replicas = axis_replicas(t, where, a);
    return {a};
  }
  const double from = number(t, "from", where), to = number(t, "to", where);
  const toml::node* c = t.get("count");
  if (!c || !c->as_integer() || c->as_integer()->get() < 1 || c->as_integer()->get() > 10000)
    throw SweepError(fmt::format("{}.count ({}): must be an integer in [1, 10000]", where, a.key));
  const long count = c->as_integer()->get();
  const std::string spacing = t["spacing"].value_or(std::string("linear"));
  if (spacing != "linear" && spacing != "log")
    throw SweepError(fmt::format("{}.spacing = \"{}\" ({}): allowed values are linear, log", where,
                                 spacing, a.key));
  if (spacing == "log" && !(from > 0 && to > 0))
    throw SweepError(fmt::format("{} ({}): a log range needs from and to > 0", where, a.key));
  for (long i = 0; i < count; ++i) {
    const double f = count == 1 ? 0.0 : static_cast<double>(i) / (count - 1);
    const double v = spacing == "log" ? from * std::pow(to / from, f) : from + (to - from) * f;
    a.values.push_back(fmt::format("{}", i == count - 1 ? to : v));
  }
  a.replicas = axis_replicas(t, where, a);
  return {a};
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw SweepError(fmt::format("cannot open '{}'", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

size_t SweepPlan::run_count() const {
  size_t n = 0;
  for (const Point& p : points) n += static_cast<size_t>(p.replicas);
  return n;
}

long SweepPlan::avalanches_of(size_t point, int replica) const {
  if (avalanches_per_point <= 0) return 0;
  const long n = points.at(point).replicas;
  return avalanches_per_point / n + (replica < avalanches_per_point % n ? 1 : 0);
}

std::vector<std::string> SweepPlan::run_overrides(size_t point, int replica) const {
  std::vector<std::string> o = points.at(point).overrides;
  o.push_back(
      fmt::format("protocol.seed={}", base_seed + 1000 * static_cast<long>(point) + replica));
  if (const long a = avalanches_of(point, replica))
    o.push_back(fmt::format("protocol.avalanches={}", a));
  return o;
}

namespace {

fs::path replica_dir(const std::string& out, size_t point, int replica) {
  return fs::path(out) / "points" / fmt::format("p{:04d}", point) / fmt::format("r{}", replica);
}

// The axis that gives the replicas per value, if any (load_sweep allows one at most).
const SweepAxis* replica_axis(const SweepPlan& plan) {
  for (const SweepAxis& a : plan.axes)
    if (!a.replicas.empty()) return &a;
  return nullptr;
}

nlohmann::json plan_record(const SweepPlan& plan) {
  nlohmann::json pts = nlohmann::json::array();
  for (const auto& p : plan.points) pts.push_back(p.overrides);
  nlohmann::json r = {{"base", plan.base_path},
                      {"replicas", plan.replicas},
                      {"seed", plan.base_seed},
                      {"points", pts}};
  // Only where used, so that the record of a sweep without them reads as it always did.
  if (plan.avalanches_per_point > 0) r["avalanches_per_point"] = plan.avalanches_per_point;
  if (replica_axis(plan)) {
    nlohmann::json reps = nlohmann::json::array();
    for (const auto& p : plan.points) reps.push_back(p.replicas);
    r["point_replicas"] = reps;
  }
  return r;
}

// "6 points x 2 replicas = 12 runs", or with replicas per point "6 points, 2-16 replicas each
// (axis scene.orifice_diameter) = 50 runs".
std::string run_summary(const SweepPlan& plan) {
  const SweepAxis* by = replica_axis(plan);
  if (!by)
    return fmt::format("{} points x {} replicas = {} runs", plan.points.size(), plan.replicas,
                       plan.run_count());
  int lo = plan.points.front().replicas, hi = lo;
  for (const auto& p : plan.points) {
    lo = std::min(lo, p.replicas);
    hi = std::max(hi, p.replicas);
  }
  return fmt::format("{} points, {}-{} replicas each (by {}) = {} runs", plan.points.size(), lo, hi,
                     by->key, plan.run_count());
}

volatile std::sig_atomic_t g_sweep_signal = 0;
void on_sweep_signal(int s) {
  g_sweep_signal = s;
}

enum class ReplicaState { fresh, resumable, finished, failed };

// "blew up at its step N (cause)", from the run's blowup.json.
std::string blow_up_summary(const fs::path& dir) {
  const nlohmann::json b = read_json_file((dir / "blowup.json").string());
  return fmt::format("blew up at its step {} ({})", b.value("step", -1L),
                     b.value("cause", std::string("?")));
}

ReplicaState state_of(const fs::path& dir) {
  if (fs::exists(dir / "summary.json")) return ReplicaState::finished;
  if (fs::exists(dir / "blowup.json")) return ReplicaState::failed;
  if (fs::exists(dir / "checkpoint.h5")) return ReplicaState::resumable;
  return ReplicaState::fresh;
}

std::vector<Avalanche> read_avalanches(const fs::path& csv) {
  const NumericTable t =
      read_numeric_csv(csv.string(), {"size", "duration", "flow_rate", "counted"},
                       {"size", "duration", "flow_rate"});
  std::vector<Avalanche> out;
  for (size_t i = 0; i < t.rows(); ++i) {
    Avalanche a;
    a.index = static_cast<long>(i);
    a.size = static_cast<long>(t.column.at("size")[i]);
    a.duration = t.column.at("duration")[i];
    a.flow_rate = t.column.at("flow_rate")[i];
    a.counted = t.text.at("counted")[i] == "true";
    out.push_back(a);
  }
  return out;
}

void h5_strings(hid_t g, const std::string& name, const std::vector<std::string>& v) {
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose, "string type of dataset " + name);
  H5Tset_size(type, H5T_VARIABLE);
  std::vector<const char*> p;
  for (const std::string& s : v) p.push_back(s.c_str());
  write_h5_dataset(g, name, type, p.data(), p.size());
  type.close();
}

}  // namespace

SweepPlan load_sweep(const std::string& path, const std::vector<std::string>& extra) {
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw SweepError(fmt::format("{}:{}:{}: {}", path, e.source().begin.line,
                                 e.source().begin.column, e.description()));
  }
  only_keys(root, "(top level)", {"sweep", "axis"});
  const toml::table* sw = root["sweep"].as_table();
  if (!sw) throw SweepError("missing table [sweep] (with base = \"SCENE.toml\")");
  only_keys(*sw, "sweep", {"base", "replicas", "seed", "set", "avalanches_per_point"});
  SweepPlan plan;
  plan.source = fs::absolute(path).string();
  auto base = (*sw)["base"].value<std::string>();
  if (!base) throw SweepError("sweep.base: must be the path of a silo scene file");
  fs::path bp = *base;
  if (bp.is_relative()) bp = fs::path(path).parent_path() / bp;
  plan.base_path = fs::absolute(bp).lexically_normal().string();
  if (const toml::node* r = sw->get("replicas")) {
    if (!r->as_integer() || r->as_integer()->get() < 1 || r->as_integer()->get() > 999)
      throw SweepError("sweep.replicas: must be an integer in [1, 999]");
    plan.replicas = static_cast<int>(r->as_integer()->get());
  }
  if (const toml::node* n = sw->get("avalanches_per_point")) {
    if (!n->as_integer() || n->as_integer()->get() < 1 || n->as_integer()->get() > 10000000)
      throw SweepError(
          "sweep.avalanches_per_point: must be an integer in [1, 1e7], the counted avalanches of "
          "each point, shared by its replicas");
    plan.avalanches_per_point = n->as_integer()->get();
  }
  if (const toml::table* set = (*sw)["set"].as_table()) flatten(*set, "", plan.fixed);
  plan.fixed.insert(plan.fixed.end(), extra.begin(), extra.end());
  if (const toml::node* a = root.get("axis")) {
    const toml::array* arr = a->as_array();
    if (!arr || !arr->is_array_of_tables()) throw SweepError("axis: must be [[axis]] tables");
    for (size_t i = 0; i < arr->size(); ++i)
      for (SweepAxis& ax : parse_axis(*arr->get(i)->as_table(), fmt::format("axis[{}]", i)))
        plan.axes.push_back(std::move(ax));
  }
  // One source per key: a later override would silently win over the one the reader sees.
  // Each run's seed is the sweep's (sweep.seed + 1000 point + replica), set last.
  for (const std::string& f : plan.fixed)
    if (f.substr(0, f.find('=')) == "protocol.seed")
      throw SweepError(fmt::format(
          "'{}' ([sweep.set] or --set): a sweep gives each run its own seed, sweep.seed + 1000 "
          "x point + replica; set sweep.seed instead",
          f));
  for (size_t i = 0; i < plan.axes.size(); ++i) {
    const SweepAxis& ax = plan.axes[i];
    if (ax.key == "protocol.seed")
      throw SweepError(
          fmt::format("{} sweeps protocol.seed: a sweep gives each run its own seed, sweep.seed + "
                      "1000 x point + replica; use replicas for more seeds of a point",
                      ax.where));
    for (size_t j = 0; j < i; ++j)
      if (plan.axes[j].key == ax.key)
        throw SweepError(
            fmt::format("{} and {} both sweep {}: keep one", plan.axes[j].where, ax.where, ax.key));
    for (const std::string& f : plan.fixed)
      if (f.substr(0, f.find('=')) == ax.key)
        throw SweepError(
            fmt::format("{} is fixed by '{}' ([sweep.set] or --set) and swept by {}: keep one",
                        ax.key, f, ax.where));
  }
  int replicas_axis_index = -1;
  for (size_t i = 0; i < plan.axes.size(); ++i) {
    if (plan.axes[i].replicas.empty()) continue;
    if (replicas_axis_index >= 0)
      throw SweepError(
          fmt::format("{}.replicas ({}): only one axis may give replicas per value; {} ({}) does",
                      plan.axes[i].where, plan.axes[i].key, plan.axes[replicas_axis_index].where,
                      plan.axes[replicas_axis_index].key));
    replicas_axis_index = static_cast<int>(i);
  }
  if (replicas_axis_index >= 0 && sw->contains("replicas"))
    throw SweepError(fmt::format(
        "sweep.replicas and {}.replicas ({}) both give the replicas of a point: keep one",
        plan.axes[replicas_axis_index].where, plan.axes[replicas_axis_index].key));
  if (plan.avalanches_per_point > 0) {
    // Two sources for one number would leave the reader to guess which one counts.
    auto sets_avalanches = [](const std::string& o) {
      return o.rfind("protocol.avalanches=", 0) == 0;
    };
    for (const std::string& f : plan.fixed)
      if (sets_avalanches(f))
        throw SweepError(fmt::format(
            "sweep.avalanches_per_point and {} ([sweep.set] or --set) both set the avalanches: "
            "keep one",
            f));
    for (const SweepAxis& a : plan.axes)
      if (a.key == "protocol.avalanches")
        throw SweepError(
            "sweep.avalanches_per_point and an axis over protocol.avalanches both set the "
            "avalanches: keep one");
  }
  const std::string base_text = read_file(plan.base_path);
  const std::string base_dir = fs::path(plan.base_path).parent_path().string();
  const Scene base_scene = parse_scene(base_text, plan.base_path, base_dir, plan.fixed);
  if (!base_scene.is_silo)
    throw SweepError(
        fmt::format("sweep.base = '{}': a sweep needs a silo scene (kind = "
                    "\"silo_quasi2d\" or \"silo3d\"), not \"{}\"",
                    plan.base_path, base_scene.kind));
  plan.dim = base_scene.kind == "silo3d" ? 3 : 2;
  plan.base_seed = static_cast<long>(base_scene.silo.seed);
  if (const toml::node* s = sw->get("seed")) {
    if (!s->as_integer() || s->as_integer()->get() < 0)
      throw SweepError("sweep.seed: must be an integer >= 0");
    plan.base_seed = s->as_integer()->get();
  }
  // The Cartesian product of the [[axis]] tables, the last fastest; the keys of one table
  // (consecutive in plan.axes, same `where`) share its index.
  std::vector<size_t> first_of_table;  // plan.axes index of each table's first key
  for (size_t a = 0; a < plan.axes.size(); ++a)
    if (a == 0 || plan.axes[a].where != plan.axes[a - 1].where) first_of_table.push_back(a);
  std::vector<size_t> table_of(plan.axes.size());
  for (size_t t = 0; t < first_of_table.size(); ++t)
    for (size_t a = first_of_table[t];
         a < (t + 1 < first_of_table.size() ? first_of_table[t + 1] : plan.axes.size()); ++a)
      table_of[a] = t;
  std::vector<size_t> idx(first_of_table.size(), 0);
  while (true) {
    SweepPlan::Point p;
    p.overrides = plan.fixed;
    for (size_t a = 0; a < plan.axes.size(); ++a) {
      p.values.push_back(plan.axes[a].values[idx[table_of[a]]]);
      p.overrides.push_back(plan.axes[a].key + "=" + p.values.back());
    }
    p.replicas = replicas_axis_index >= 0
                     ? plan.axes[replicas_axis_index].replicas[idx[table_of[replicas_axis_index]]]
                     : plan.replicas;
    plan.points.push_back(p);
    size_t t = idx.size();
    while (t > 0 && ++idx[t - 1] == plan.axes[first_of_table[t - 1]].values.size()) idx[--t] = 0;
    if (t == 0) break;
  }
  for (size_t k = 0; k < plan.points.size(); ++k) {
    std::string desc;
    for (size_t a = 0; a < plan.axes.size(); ++a)
      desc += fmt::format("{}{}={}", a ? ", " : "", plan.axes[a].key, plan.points[k].values[a]);
    if (plan.avalanches_per_point > 0 && plan.avalanches_per_point < plan.points[k].replicas)
      throw SweepError(fmt::format(
          "point {} ({}): sweep.avalanches_per_point = {} is fewer than its {} replicas, which "
          "would leave some replicas without an avalanche to count",
          k, desc, plan.avalanches_per_point, plan.points[k].replicas));
    try {
      // The checks that need the time step too (its limit, align_steps, step counts), so a
      // bad point stops the sweep before any run starts rather than inside its child run.
      const Scene sc = parse_scene(base_text, plan.base_path, base_dir, plan.run_overrides(k, 0));
      prepare_silo(sc);
      SweepPlan::Point& p = plan.points[k];
      const SiloGroups groups = silo_groups(sc);
      // Without avalanches_per_point every replica runs the scene's protocol.avalanches (the
      // replicas differ only in their seeds).
      p.avalanches_target = plan.avalanches_per_point > 0
                                ? plan.avalanches_per_point
                                : p.replicas * sc.silo.protocol.avalanches;
      p.pi2 = groups.pi2;
      p.pi3 = groups.pi3;
      p.settle_kinetic_energy = sc.silo.protocol.settle_kinetic_energy;
      p.settle_per_weight = p.settle_kinetic_energy / groups.weight_energy;
    } catch (const std::invalid_argument& e) {
      throw SweepError(fmt::format("point {} ({}): {}", k, desc, e.what()));
    }
  }
  return plan;
}

SweepRanks::SweepRanks(int& argc, char**& argv, bool join) {
  if (!join) return;
#if defined(SILODEM_HAVE_MPI)
  // Only under a launcher: a plain `silodem sweep` must not need one.
  if (getenv("OMPI_COMM_WORLD_SIZE") || getenv("PMI_SIZE") || getenv("PMIX_RANK")) {
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
    mpi_ = true;
  }
#else
  (void)argc;
  (void)argv;
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
    if (const char* n = getenv(v))
      if (std::atoi(n) > 1) launched_without_mpi_ = std::atoi(n);
#endif
}

SweepRanks::~SweepRanks() {
#if defined(SILODEM_HAVE_MPI)
  if (mpi_) MPI_Finalize();
#endif
}

void SweepRanks::barrier() const {
#if defined(SILODEM_HAVE_MPI)
  if (mpi_) MPI_Barrier(MPI_COMM_WORLD);
#endif
}

int SweepRanks::max(int v) const {
#if defined(SILODEM_HAVE_MPI)
  if (mpi_) {
    int out = v;
    MPI_Allreduce(&v, &out, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    return out;
  }
#endif
  return v;
}

std::string describe_sweep(const SweepPlan& plan) {
  std::string s = fmt::format("sweep {}: base {}, {}; seeds {} + 1000 point + replica\n",
                              plan.source, plan.base_path, run_summary(plan), plan.base_seed);
  if (plan.avalanches_per_point > 0)
    s += fmt::format("  every point: {} counted avalanches, shared by its replicas\n",
                     plan.avalanches_per_point);
  for (const std::string& f : plan.fixed) s += "  every point: " + f + "\n";
  for (size_t k = 0; k < plan.points.size(); ++k) {
    s += fmt::format("  point {}:", k);
    for (size_t a = 0; a < plan.axes.size(); ++a)
      s += fmt::format(" {}={}", plan.axes[a].key, plan.points[k].values[a]);
    if (replica_axis(plan) || plan.avalanches_per_point > 0) {
      s += fmt::format(" ({} replica{}", plan.points[k].replicas,
                       plan.points[k].replicas == 1 ? "" : "s");
      if (plan.avalanches_per_point > 0) {
        const long a0 = plan.avalanches_of(k, 0),
                   a1 = plan.avalanches_of(k, plan.points[k].replicas - 1);
        s += a0 == a1 ? fmt::format(" of {} avalanches", a0)
                      : fmt::format(" of {}-{} avalanches", a1, a0);
      }
      s += ")";
    }
    // What the settle threshold means at this point's gravity: over N m g d.
    s += fmt::format("\n    settle below {:.3g} J = {:.3g} N m g d\n",
                     plan.points[k].settle_kinetic_energy, plan.points[k].settle_per_weight);
  }
  return s;
}

void write_sweep_tables(const SweepPlan& plan, const std::string& out) {
  std::vector<std::string> header = {"point"};
  for (const SweepAxis& a : plan.axes) header.push_back(a.key);
  // avalanches_target and n_avalanches_failed came later (issue 33), beside n_avalanches; the
  // other columns keep their names and meanings.
  const std::vector<std::string> stats = {"replicas_done",
                                          "replicas_failed",
                                          "replicas_unsettled",
                                          "dim",
                                          "pi2",
                                          "pi3",
                                          "mean_avalanche",
                                          "stderr_avalanche",
                                          "n_avalanches",
                                          "avalanches_target",
                                          "n_avalanches_failed",
                                          "mean_flow_rate",
                                          "wall_seconds",
                                          "simulated_seconds",
                                          "longest_replica_seconds",
                                          "complete"};
  header.insert(header.end(), stats.begin(), stats.end());
  header.push_back("backend");
  std::map<std::string, std::vector<double>> num;
  // An axis whose values are not all numbers (true, 'open') goes into sweep.h5 as the text
  // points.csv has, not as NaN.
  std::map<std::string, std::vector<std::string>> text;
  for (const SweepAxis& a : plan.axes)
    for (const std::string& v : a.values) {
      double x = 0;
      if (!parse_number(v, x)) {
        text[a.key];
        break;
      }
    }
  std::vector<std::string> backend;
  std::string csv;
  for (size_t i = 0; i < header.size(); ++i) csv += (i ? "," : "") + header[i];
  csv += "\n";
  for (size_t k = 0; k < plan.points.size(); ++k) {
    std::vector<Avalanche> all;
    // What the point cost in simulated time, over its replicas and for the longest of them:
    // how to share its avalanches next time (axis replicas).
    double wall = 0, pi2 = plan.points[k].pi2, pi3 = plan.points[k].pi3, simulated = 0, longest = 0;
    int done = 0, failed = 0, unsettled = 0;
    long counted_by_failed = 0;
    bool complete = true;
    std::string be;
    for (int r = 0; r < plan.points[k].replicas; ++r) {
      const fs::path d = replica_dir(out, k, r);
      const ReplicaState state = state_of(d);
      if (state != ReplicaState::finished) {
        const bool blew_up = state == ReplicaState::failed;
        const bool failed_here = blew_up || fs::exists(d / "failed.json");
        failed += failed_here;
        complete = false;
        // What it counted stays in the point: a replica that blew up or failed keeps the
        // avalanches before its stop, an interrupted one those of its last checkpoint. Pooling
        // only the replicas that survived would select the point's avalanches by outcome.
        if (!fs::exists(d / "avalanches.csv")) continue;
        const auto a = read_avalanches(d / "avalanches.csv");
        const long listed =
            std::count_if(a.begin(), a.end(), [](const Avalanche& v) { return v.counted; });
        if (blew_up) {
          const nlohmann::json b = read_json_file((d / "blowup.json").string());
          if (b.contains("avalanches_counted") && b["avalanches_counted"].get<long>() != listed)
            throw SweepError(fmt::format(
                "{}: {} counted avalanches, but its blowup.json says {} were counted before the "
                "blow-up: the run's files do not match; rerun that replica (remove {})",
                (d / "avalanches.csv").string(), listed, b["avalanches_counted"].get<long>(),
                d.string()));
        }
        if (failed_here) counted_by_failed += listed;
        all.insert(all.end(), a.begin(), a.end());
        continue;
      }
      const nlohmann::json s = read_json_file((d / "summary.json").string());
      ++done;
      unsettled += s.contains("unsettled");
      complete = complete && s.value("complete", false);
      wall += s.value("wall_seconds", 0.0);
      const double own = s.value("simulated_time", 0.0);
      simulated += own;
      longest = std::max(longest, own);
      pi2 = s.value("pi2", kNaN);
      pi3 = s.value("pi3", kNaN);
      be = s.value("backend", "");
      const auto a = read_avalanches(d / "avalanches.csv");
      // The two files of one run must tell the same story: a list cut short (or replaced)
      // would change the point's <s> without a trace.
      const long listed =
          std::count_if(a.begin(), a.end(), [](const Avalanche& v) { return v.counted; });
      if (s.contains("n_avalanches") && s["n_avalanches"].get<long>() != listed)
        throw SweepError(fmt::format(
            "{}: {} counted avalanches, but its summary.json says {}: the run's files do not "
            "match; rerun that point (remove {})",
            (d / "avalanches.csv").string(), listed, s["n_avalanches"].get<long>(), d.string()));
      all.insert(all.end(), a.begin(), a.end());
    }
    const AvalancheStatistics st = statistics(all);
    // Short of its target: fewer counted avalanches than asked, whatever its replicas say.
    complete = complete && st.n >= plan.points[k].avalanches_target;
    const bool any = done > 0 || st.n > 0;
    const std::map<std::string, double> row = {
        {"point", static_cast<double>(k)},
        {"replicas_done", static_cast<double>(done)},
        {"replicas_failed", static_cast<double>(failed)},
        {"replicas_unsettled", static_cast<double>(unsettled)},
        {"dim", static_cast<double>(plan.dim)},
        {"pi2", pi2},
        {"pi3", pi3},
        {"mean_avalanche", any ? st.mean : NAN},
        {"stderr_avalanche", any ? st.stderr_ : NAN},
        {"n_avalanches", static_cast<double>(st.n)},
        {"avalanches_target", static_cast<double>(plan.points[k].avalanches_target)},
        {"n_avalanches_failed", static_cast<double>(counted_by_failed)},
        {"mean_flow_rate", any ? st.mean_flow_rate : NAN},
        {"wall_seconds", wall},
        {"simulated_seconds", simulated},
        {"longest_replica_seconds", longest},
        {"complete", complete ? 1.0 : 0.0}};
    csv += fmt::format("{}", k);
    for (size_t a = 0; a < plan.axes.size(); ++a) {
      const std::string& value = plan.points[k].values[a];
      csv += "," + value;
      if (text.count(plan.axes[a].key)) {
        text[plan.axes[a].key].push_back(value);
        continue;
      }
      double v = NAN;
      parse_number(value, v);
      num[plan.axes[a].key].push_back(v);
    }
    for (const std::string& c : stats) {
      const double v = row.at(c);
      csv += std::isnan(v) ? ",nan" : fmt::format(",{:.17g}", v);
      num[c].push_back(v);
    }
    csv += "," + be + "\n";
    num["point"].push_back(static_cast<double>(k));
    backend.push_back(be);
  }
  write_text_atomically((fs::path(out) / "points.csv").string(), csv);
  const std::string h5 = (fs::path(out) / "sweep.h5").string(), tmp = h5 + ".tmp";
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  try {
    H5Id f(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
           "sweep.h5: creating " + tmp);
    H5Id g(H5Gcreate2(f, "points", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
           "sweep.h5: /points");
    for (const auto& [name, v] : num)
      write_h5_dataset(g, name, H5T_NATIVE_DOUBLE, v.data(), v.size());
    for (const auto& [name, v] : text) h5_strings(g, name, v);
    h5_strings(g, "backend", backend);
    g.close();
    f.close();
  } catch (const std::runtime_error& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::runtime_error(
        fmt::format("writing {}: {}{}", tmp, e.what(), write_failure_hint(tmp)));
  }
  fs::rename(tmp, h5);
}

int run_sweep(const SweepPlan& plan, const SweepOptions& o, const SweepRanks* ranks) {
  if (ranks && ranks->launched_without_mpi())
    throw SweepError(fmt::format(
        "started by an MPI launcher with {} ranks, but this silodem was built without MPI "
        "(SILODEM_MPI=OFF or no MPI found by CMake): every rank would run every point. "
        "Rebuild with MPI (Debian: libopenmpi-dev), or run without mpirun",
        ranks->launched_without_mpi()));
  const int rank = ranks ? ranks->rank() : 0, nranks = ranks ? ranks->size() : 1;
  auto barrier = [&] {
    if (ranks) ranks->barrier();
  };
  const std::string who = nranks > 1 ? fmt::format("rank {}/{}: ", rank, nranks) : "";
  fs::create_directories(o.out_dir);
  const fs::path record = fs::path(o.out_dir) / "plan.json";
  const nlohmann::json mine = plan_record(plan);
  // Every rank checks before any writes, so that all agree.
  const bool existed = fs::exists(record);
  if (existed && read_json_file(record.string()) != mine)
    throw SweepError(fmt::format(
        "{} holds another sweep (its plan.json differs from this one in base, replicas, seed "
        "or points): give another --out, or remove it to start over",
        o.out_dir));
  barrier();
  if (!existed && rank == 0) write_json_atomically(record.string(), mine);
  const std::string base_text = read_file(plan.base_path);
  const std::string base_dir = fs::path(plan.base_path).parent_path().string();
  struct Job {
    size_t point;
    int replica;
    ReplicaState state;
  };
  std::vector<Job> todo, failed_before;
  std::vector<std::string> stopped_before;  // finished in an earlier session, but short
  size_t finished_before = 0, mine_total = 0, run_index = 0;
  for (size_t k = 0; k < plan.points.size(); ++k)
    for (int r = 0; r < plan.points[k].replicas; ++r) {
      if (static_cast<int>(run_index++ % nranks) != rank) continue;
      ++mine_total;
      const fs::path d = replica_dir(o.out_dir, k, r);
      const ReplicaState s = state_of(d);
      if (s == ReplicaState::finished || s == ReplicaState::failed) {
        ++finished_before;
        // Not run again (it would blow up the same way), and not forgotten either.
        if (s == ReplicaState::failed) failed_before.push_back({k, r, s});
        // A run that stopped early (complete = false) still makes the sweep's status 3.
        if (s == ReplicaState::finished) {
          const nlohmann::json sm = read_json_file((d / "summary.json").string());
          if (!sm.value("complete", true))
            stopped_before.push_back(
                fmt::format("point {} replica {}: stopped early in an earlier session: {}", k, r,
                            sm.value("stop_reason", std::string("?"))));
        }
        continue;
      }
      if (s == ReplicaState::fresh) {
        fs::create_directories(d);
        const Scene sc = parse_scene(base_text, plan.base_path, base_dir, plan.run_overrides(k, r));
        write_text_atomically((d / "scene.toml").string(), sc.resolved_toml);
      }
      todo.push_back({k, r, s});
    }
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int threads = o.threads_per_job > 0 ? o.threads_per_job : std::max(1, cores / o.jobs);
  if (!o.quiet)
    std::fprintf(stderr,
                 "silodem sweep: %s%s, %zu of them here: %zu already done, %zu to run, %d at a "
                 "time with %d threads each; outputs in %s\n",
                 who.c_str(), run_summary(plan).c_str(), mine_total, finished_before, todo.size(),
                 o.jobs, threads, o.out_dir.c_str());
  // More threads than cores changes no result, only how long each run takes.
  if (!o.quiet && Runtime::backend() == "OpenMP" && o.jobs * threads > cores)
    std::fprintf(stderr,
                 "silodem sweep: warning: %d runs at a time with %d threads each want %d cores; "
                 "this machine has %d, so the runs will take turns on them (results are the "
                 "same, timings slower). Lower --jobs or --threads to fit.\n",
                 o.jobs, threads, o.jobs * threads, cores);
  std::signal(SIGINT, on_sweep_signal);
  std::signal(SIGTERM, on_sweep_signal);
  // What one child process runs: one run, or (--ensemble) up to that many runs, fresh or
  // resumable, as one ensemble.
  std::vector<std::vector<Job>> tasks;
  for (const Job& j : todo) {
    if (o.ensemble > 0 && !tasks.empty() && static_cast<int>(tasks.back().size()) < o.ensemble)
      tasks.back().push_back(j);
    else
      tasks.push_back({j});
  }
  std::map<pid_t, std::vector<Job>> running;
  std::vector<std::string> failures;
  for (const Job& j : failed_before) {
    const fs::path d = replica_dir(o.out_dir, j.point, j.replica);
    failures.push_back(
        fmt::format("point {} replica {}: {} in an earlier session, not rerun; remove {} to run "
                    "it again",
                    j.point, j.replica, blow_up_summary(d), (d / "blowup.json").string()));
  }
  bool stopped_early = !stopped_before.empty();
  if (!o.quiet)
    for (const std::string& m : stopped_before) std::fprintf(stderr, "  %s\n", m.c_str());
  size_t next = 0, done_now = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto last_progress = t0;
  bool forwarded = false;  // SIGTERM sent on to the running children
  const pid_t parent = getpid();
  // One line on a running ensemble, from the progress.json it keeps beside its first member.
  auto report_ensemble = [&](const std::vector<Job>& task) {
    const fs::path f =
        replica_dir(o.out_dir, task.front().point, task.front().replica) / "progress.json";
    if (!fs::exists(f)) return;
    nlohmann::json p;
    try {
      p = read_json_file(f.string());
    } catch (const std::exception&) {
      return;  // being replaced: the next report reads it
    }
    const long counted = p.value("avalanches", 0L), target = p.value("avalanches_target", 0L);
    const double w = p.value("wall_seconds", 0.0);
    const double eta = counted > 0 ? w / counted * (target - counted) : kNaN;
    std::fprintf(stderr,
                 "  %sensemble of %zu runs (points %zu-%zu): %ld done, %ld blown up, avalanches "
                 "%ld/%ld, %.3g particle-steps/s, %s so far, ETA by avalanches %s; members: %s\n",
                 who.c_str(), task.size(), task.front().point, task.back().point,
                 p.value("replicas_done", 0L), p.value("replicas_blown_up", 0L), counted, target,
                 p.value("particle_steps_per_second", 0.0), format_duration(w).c_str(),
                 format_duration(eta).c_str(),
                 describe_states(p.value("states", nlohmann::json::object())).c_str());
  };
  auto start = [&](const std::vector<Job>& task) {
    const Job& j = task.front();
    const fs::path d = replica_dir(o.out_dir, j.point, j.replica);
    // Run again: an earlier session's failure no longer describes it.
    for (const Job& m : task)
      fs::remove(replica_dir(o.out_dir, m.point, m.replica) / "failed.json");
    std::vector<std::string> args = {o.self};
    if (o.ensemble > 0) {
      args.push_back("ensemble");
      for (const Job& m : task) args.push_back(replica_dir(o.out_dir, m.point, m.replica).string());
    } else if (j.state == ReplicaState::resumable) {
      args.insert(args.end(), {"resume", d.string()});
    } else {
      args.insert(args.end(), {"run", (d / "scene.toml").string(), "--out", d.string()});
    }
    args.insert(args.end(),
                {"--quiet", "--checkpoint-every", fmt::format("{}", o.checkpoint_every)});
    const std::string log = (d / "run.log").string();
    const std::string nthreads = std::to_string(threads);
    // Everything the child needs is made here: between fork and exec the child of a
    // multithreaded parent may only make async-signal-safe calls (no malloc, no setenv).
    std::vector<std::string> env;
    bool bind_given = false;
    for (char** e = environ; *e != nullptr; ++e) {
      const std::string v = *e;
      if (v.rfind("OMP_NUM_THREADS=", 0) == 0) continue;
      bind_given = bind_given || v.rfind("OMP_PROC_BIND=", 0) == 0;
      env.push_back(v);
    }
    env.push_back("OMP_NUM_THREADS=" + nthreads);
    if (!bind_given) env.push_back("OMP_PROC_BIND=false");
    std::vector<char*> envp, argv;
    for (std::string& v : env) envp.push_back(v.data());
    envp.push_back(nullptr);
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    // Until execv the child runs the sweep's own signal handler, which only sets a flag in
    // its copy: a SIGTERM forwarded in that window would be lost and the run go on to its
    // end. So the signals wait, blocked, until the child has its default handlers back.
    sigset_t stop_signals, before;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGINT);
    sigaddset(&stop_signals, SIGTERM);
    sigprocmask(SIG_BLOCK, &stop_signals, &before);
    const pid_t pid = fork();
    if (pid != 0) sigprocmask(SIG_SETMASK, &before, nullptr);
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      std::signal(SIGINT, SIG_DFL);
      std::signal(SIGTERM, SIG_DFL);
      if (g_sweep_signal != 0) _exit(128 + g_sweep_signal);
      sigprocmask(SIG_SETMASK, &before, nullptr);  // a pending one now ends the child
      // A run must not outlive its sweep: if the driver dies, the run checkpoints and stops.
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(143);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
        close(fd);
      }
      execve(o.self.c_str(), argv.data(), envp.data());
      _exit(127);
    }
    running[pid] = task;
  };
  while (next < tasks.size() || !running.empty()) {
    while (g_sweep_signal == 0 && next < tasks.size() && static_cast<int>(running.size()) < o.jobs)
      start(tasks[next++]);
    if (running.empty()) break;
    int status = 0;
    // Polled, so that a long ensemble's progress can be reported meanwhile.
    const pid_t pid = waitpid(-1, &status, WNOHANG);
    if (pid < 0 && errno != EINTR) throw std::runtime_error("waitpid failed");
    if (g_sweep_signal != 0 && !forwarded) {
      forwarded = true;
      for (const auto& [p, j] : running) kill(p, SIGTERM);  // they checkpoint and stop
    }
    if (pid <= 0) {
      if (!o.quiet && o.ensemble > 0 &&
          std::chrono::duration<double>(std::chrono::steady_clock::now() - last_progress).count() >=
              o.progress_every) {
        last_progress = std::chrono::steady_clock::now();
        for (const auto& [p, task] : running) report_ensemble(task);
      }
      usleep(200000);
      continue;
    }
    const auto it = running.find(pid);
    if (it == running.end()) continue;
    const std::vector<Job> task = it->second;
    running.erase(it);
    const int task_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    for (const Job& j : task) {
      const fs::path d = replica_dir(o.out_dir, j.point, j.replica);
      int code = task_code;
      // Read at most once, and only where needed: it judges an ensemble member and gives the
      // line of a finished one.
      std::optional<nlohmann::json> summary_read;
      auto summary = [&]() -> const nlohmann::json& {
        if (!summary_read) summary_read = read_json_file((d / "summary.json").string());
        return *summary_read;
      };
      if (o.ensemble > 0 && code < 128) {
        // An ensemble's status is its worst member's: judge each by what it left.
        if (fs::exists(d / "summary.json"))
          code = summary().value("complete", false) ? 0 : 3;
        else if (fs::exists(d / "blowup.json"))
          code = kExitBlowUp;
        else if (code == 0 || code == 3 || code == kExitBlowUp)
          code = 1;  // did not finish
      }
      std::string desc;
      for (size_t a = 0; a < plan.axes.size(); ++a)
        desc +=
            fmt::format("{}{}={}", a ? ", " : "", plan.axes[a].key, plan.points[j.point].values[a]);
      if (code == 0 || code == 3) {
        ++done_now;
        if (code == 3) stopped_early = true;
        if (!o.quiet) {
          const nlohmann::json& s = summary();
          const double el =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          const double eta = el / done_now * (todo.size() - done_now) / 1.0;
          std::fprintf(
              stderr,
              "  %s[%zu/%zu] point %zu replica %d (%s): <s> = %s (%ld "
              "avalanches) in %.0f s%s; ETA %.0f s\n",
              who.c_str(), finished_before + done_now, mine_total, j.point, j.replica, desc.c_str(),
              mean_with_error(number_or_nan(s, "mean_avalanche"),
                              number_or_nan(s, "stderr_avalanche"), s.value("n_avalanches", 0L))
                  .c_str(),
              s.value("n_avalanches", 0L), s.value("wall_seconds", 0.0),
              code == 3 ? ", stopped early" : "", eta);
        }
      } else if (code == 130 || code == 143 || g_sweep_signal != 0) {
        // Interrupted: its checkpoint is there for the next run of the sweep.
      } else if (code == kExitBlowUp && fs::exists(d / "blowup.json")) {
        // Kept as failed: a rerun of the sweep would replay the same blow-up.
        failures.push_back(fmt::format("point {} replica {} ({}): {}; state in {}", j.point,
                                       j.replica, desc, blow_up_summary(d),
                                       (d / "blowup.h5").string()));
        if (!o.quiet) std::fprintf(stderr, "  %s\n", failures.back().c_str());
      } else {
        const fs::path log = replica_dir(o.out_dir, task.front().point, task.front().replica);
        failures.push_back(fmt::format("point {} replica {} ({}): exit status {}; see {}", j.point,
                                       j.replica, desc, code, (log / "run.log").string()));
        if (!o.quiet) std::fprintf(stderr, "  %s\n", failures.back().c_str());
        // Marked for the tables (replicas_failed, complete = 0; its avalanches so far stay in
        // its point) until a rerun of the sweep runs it again, from its checkpoint if any.
        write_json_atomically((d / "failed.json").string(), {{"exit_status", code},
                                                             {"log", (log / "run.log").string()},
                                                             {"message", failures.back()}});
      }
    }
  }
  const int mine_code = g_sweep_signal != 0 ? 128 + g_sweep_signal
                        : !failures.empty() ? 1
                        : stopped_early     ? 3
                                            : 0;
  if (!failures.empty()) {
    std::fprintf(stderr, "silodem sweep: %s%zu runs failed:\n", who.c_str(), failures.size());
    for (const std::string& f : failures) std::fprintf(stderr, "  %s\n", f.c_str());
  }
  // Every rank's runs are on disk: rank 0 gathers them.
  barrier();
  const int code = ranks ? ranks->max(mine_code) : mine_code;
  if (rank == 0) write_sweep_tables(plan, o.out_dir);
  if (code >= 128) {
    if (rank == 0)
      std::fprintf(stderr,
                   "silodem sweep: interrupted; finished runs and checkpoints are kept: rerun "
                   "the same command to resume\n");
    return code;
  }
  if (!o.quiet && rank == 0)
    std::fprintf(stderr, "silodem sweep: %s/points.csv, %s/sweep.h5\n", o.out_dir.c_str(),
                 o.out_dir.c_str());
  return code;
}

}  // namespace silodem
