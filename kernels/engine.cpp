#include "engine.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <type_traits>
#include <unordered_map>

#include "integrator.hpp"

namespace silodem {

namespace {

constexpr double kPi = 3.14159265358979323846;

Vec3 to_vec(const Vec3d& a) {
  return {static_cast<real>(a[0]), static_cast<real>(a[1]), static_cast<real>(a[2])};
}
Vec3d to_array(Vec3 a) {
  return {a.x, a.y, a.z};
}
Vec3 unit(const Vec3d& a, const std::string& what) {
  const Vec3 v = to_vec(a);
  const double n = norm(v);
  if (!(n > 0) || !std::isfinite(n))
    throw std::invalid_argument(what + " must be a non-zero vector");
  return (1.0 / n) * v;
}
double beta_of(double e) {
  const double l = std::log(e);
  return l / std::sqrt(l * l + kPi * kPi);
}
const char* axis_name(int a) {
  return a == 0 ? "x" : (a == 1 ? "y" : "z");
}

// Device loops used by the Engine's private members live here as free functions: CUDA
// forbids extended lambdas inside private member functions and constructors.

// Writes the staged grains into p from slot `offset` on. Their force and torque: gravity and
// nothing else until the next evaluation; no wall history.
void place_new_grains(const ExecSpace& exec, const Particles& staged, const Particles& p,
                      int offset, Vec3 g, int replica) {
  Kokkos::parallel_for(
      "silodem::place_new_grains", Range(exec, 0, staged.count), KOKKOS_LAMBDA(const int k) {
        const int i = offset + k;
        store(p.position, i, load(staged.position, k));
        store(p.velocity, i, load(staged.velocity, k));
        store(p.angular_velocity, i, load(staged.angular_velocity, k));
        p.radius(i) = staged.radius(k);
        p.inv_mass(i) = staged.inv_mass(k);
        p.inv_inertia(i) = staged.inv_inertia(k);
        p.id(i) = staged.id(k);
        p.replica(i) = replica;
        store(p.force, i, (1.0 / p.inv_mass(i)) * g);
        store(p.torque, i, Vec3{0, 0, 0});
        for (int f = 0; f < static_cast<int>(p.wall_spring.extent(1)); ++f)
          for (int a = 0; a < 3; ++a) p.wall_spring(i, f, a) = 0;
      });
}

// A closed slot floor is one plate (feature 0); open, it is two half-plates, feature 1 on the
// side of +across. The contact of a grain on that side does not open when the orifice does:
// its spring moves with it to feature 1, and back when the orifice closes.
void hand_over_slot_springs(const ExecSpace& exec, const Particles& p,
                            Kokkos::pair<int, int> grains, FloorWithHoleWall floor, int whole_plate,
                            int plus_half, bool opening) {
  Kokkos::parallel_for(
      "silodem::hand_over_slot_springs", Range(exec, grains.first, grains.second),
      KOKKOS_LAMBDA(const int i) {
        if (dot(load(p.position, i) - floor.point, floor.across) <= 0) {
          if (!opening)
            for (int a = 0; a < 3; ++a) p.wall_spring(i, plus_half, a) = 0;
          return;
        }
        const int from = opening ? whole_plate : plus_half, to = opening ? plus_half : whole_plate;
        for (int a = 0; a < 3; ++a) {
          p.wall_spring(i, to, a) = p.wall_spring(i, from, a);
          p.wall_spring(i, from, a) = 0;
        }
      });
}

// Copies the first `n` grains of src into dst (same arrays, maybe larger).
void copy_grains(const ExecSpace& exec, const Particles& src, const Particles& dst, int n) {
  Kokkos::parallel_for(
      "silodem::copy_grains", Range(exec, 0, n),
      KOKKOS_LAMBDA(const int i) { copy_grain(src, i, dst, i); });
}

// The grains of the replicas due for a rebuild: periodic coordinates wrapped, and the build
// position set to where they are. The others keep the build position of their last build,
// so that they bin and list exactly as they did then.
void prepare_build(const ExecSpace& exec, const Particles& p, const RebuildFlags& due, Vec3 lo,
                   const PeriodicBox& box) {
  Kokkos::parallel_for(
      "silodem::prepare_build", Range(exec, 0, p.count), KOKKOS_LAMBDA(const int i) {
        if (!due(p.replica(i))) return;
        Vec3 x = load(p.position, i);
        if (box.length.x > 0) x.x -= box.length.x * Kokkos::floor((x.x - lo.x) / box.length.x);
        if (box.length.y > 0) x.y -= box.length.y * Kokkos::floor((x.y - lo.y) / box.length.y);
        if (box.length.z > 0) x.z -= box.length.z * Kokkos::floor((x.z - lo.z) / box.length.z);
        store(p.position, i, x);
        for (int a = 0; a < 3; ++a) p.position_at_build(i, a) = p.position(i, a);
      });
}

// The grains of due replicas (flags) into their new places, p(i) = p(perm(i)), by way of
// `old`, which is left holding them in their old order; the other grains stay as they are.
void permute_due_grains(const ExecSpace& exec, const Particles& p, const Particles& old,
                        const RebuildFlags& flags, const IndexView& perm) {
  Kokkos::parallel_for(
      "silodem::keep_due_grains", Range(exec, 0, p.count), KOKKOS_LAMBDA(const int i) {
        if (flags(p.replica(i))) copy_grain(p, i, old, i);
      });
  Kokkos::parallel_for(
      "silodem::permute_due_grains", Range(exec, 0, p.count), KOKKOS_LAMBDA(const int i) {
        if (flags(p.replica(i))) copy_grain(old, perm(i), p, i);
      });
}

// Per replica, the largest squared displacement since the build (0 for a frozen one), a team
// per replica over its block.
void replica_drift(const ExecSpace& exec, const Particles& p, const ReplicaBlocks& blocks,
                   const ReplicaTable& table, const Kokkos::View<real*, MemSpace>& out) {
  auto x = p.position, built = p.position_at_build;
  Kokkos::parallel_for(
      "silodem::replica_drift", Teams(exec, static_cast<int>(out.extent(0)), Kokkos::AUTO),
      KOKKOS_LAMBDA(const Teams::member_type& m) {
        const int r = m.league_rank();
        real worst = 0;
        if (table(r).active)
          Kokkos::parallel_reduce(
              Kokkos::TeamThreadRange(m, blocks(r, 1)),
              [&](const int k, real& w) {
                const int i = blocks(r, 0) + k;
                const real d2 = norm2(load(x, i) - load(built, i));
                if (d2 > w) w = d2;
              },
              Kokkos::Max<real>(worst));
        Kokkos::single(Kokkos::PerTeam(m), [&]() { out(r) = worst; });
      });
}

// Grains outside the non-periodic bounds, or with a NaN coordinate.
// Frozen replicas are not looked at: one that blew up keeps the state it was stopped in.
int count_outside(const ExecSpace& exec, const Particles& p, Vec3 lo, Vec3 hi, const CellGrid& g,
                  const ReplicaTable& replicas) {
  int outside = 0;
  Kokkos::parallel_reduce(
      "silodem::check_domain", Range(exec, 0, p.count),
      KOKKOS_LAMBDA(const int i, int& c) {
        if (!replicas(p.replica(i)).active) return;
        const Vec3 x = load(p.position, i);
        const bool bad = (!g.periodic[0] && (x.x < lo.x || x.x > hi.x)) ||
                         (!g.periodic[1] && (x.y < lo.y || x.y > hi.y)) ||
                         (!g.periodic[2] && (x.z < lo.z || x.z > hi.z)) ||
                         !(x.x == x.x && x.y == x.y && x.z == x.z);
        if (bad) ++c;
      },
      outside);
  return outside;
}

// The largest squared speed a perturbation imposes (vertical and both horizontal components at
// their bounds); zero while it is off.
double imposed_speed2(const PerturbationSpec& q) {
  return q.active ? q.vz * q.vz + 2.0 * q.horizontal * q.horizontal : 0.0;
}

// What the blow-up watch reads back from the device at each check.
struct Health {
  int first_non_finite = 0;  // a grain with a NaN or Inf in its state; INT_MAX if none
  Kokkos::ValLocScalar<real, int> worst_overlap;  // over the smaller radius, at slot `loc`
  Kokkos::ValLocScalar<real, int> worst_wall;     // over the radius, of grain `loc`
  real kinetic = 0, elastic = 0, mass = 0;
};

Health measure_health(const ExecSpace& exec, const Particles& p, const NeighborList& l,
                      const PeriodicBox& box, const WallSet& walls, const ReplicaTable& replicas) {
  Health h;
  using Worst = Kokkos::MaxLoc<real, int>;
  Kokkos::parallel_reduce(
      "silodem::check_health", Range(exec, 0, p.count),
      KOKKOS_LAMBDA(const int i, int& bad, typename Worst::value_type& worst,
                    typename Worst::value_type& wall, real& ke, real& elastic, real& mass) {
        const int rep = p.replica(i);
        // Frozen: finished, or blew up and kept as it was for the report.
        if (!replicas(rep).active) return;
        const Vec3 x = load(p.position, i), v = load(p.velocity, i),
                   w = load(p.angular_velocity, i);
        const HertzMindlin<false> pair(replicas(rep).pair_law), wall_law(replicas(rep).wall_law);
        const real all = x.x + x.y + x.z + v.x + v.y + v.z + w.x + w.y + w.z;
        if (!Kokkos::isfinite(all) && i < bad) bad = i;
        for (int s = l.offsets(i); s < l.offsets(i + 1); ++s) {
          const int j = l.partners(s);
          const Vec3 d = box.minimum_image(x - load(p.position, j));
          const real ri = p.radius(i), rj = p.radius(j);
          const real overlap = ri + rj - norm(d);
          const real rel = overlap / (ri < rj ? ri : rj);
          if (rel > worst.val) {
            worst.val = rel;
            worst.loc = s;
          }
          if (overlap > 0) elastic += pair.normal_energy(overlap, ri * rj / (ri + rj));
        }
        const real r = p.radius(i);
        walls.for_each_distance(x, rep, [&](real distance) {
          const real overlap = r - distance;
          if (overlap / r > wall.val) {
            wall.val = overlap / r;
            wall.loc = i;
          }
          if (overlap > 0) elastic += wall_law.normal_energy(overlap, r);
        });
        ke += 0.5 * norm2(v) / p.inv_mass(i) + 0.5 * norm2(w) / p.inv_inertia(i);
        mass += 1.0 / p.inv_mass(i);
      },
      Kokkos::Min<int>(h.first_non_finite), Worst(h.worst_overlap), Worst(h.worst_wall),
      Kokkos::Sum<real>(h.kinetic), Kokkos::Sum<real>(h.elastic), Kokkos::Sum<real>(h.mass));
  return h;
}

KOKKOS_INLINE_FUNCTION real grain_kinetic_energy(const Particles& p, int i) {
  return 0.5 * norm2(load(p.velocity, i)) / p.inv_mass(i) +
         0.5 * norm2(load(p.angular_velocity, i)) / p.inv_inertia(i);
}

// Grains [b, e) of p inside region r (every grain of the range without a region).
double kinetic_energy_of(const ExecSpace& exec, const Particles& p, int b, int e,
                         const PerturbationRegion* region) {
  real sum = 0;
  const bool all = region == nullptr;
  const PerturbationRegion r = all ? PerturbationRegion{} : *region;
  Kokkos::parallel_reduce(
      all ? "silodem::kinetic_energy" : "silodem::kinetic_energy_in_region", Range(exec, b, e),
      KOKKOS_LAMBDA(const int i, real& acc) {
        if (all || r.contains(load(p.position, i))) acc += grain_kinetic_energy(p, i);
      },
      sum);
  return sum;
}

// Moves the grains of [b, e) whose id is among the first k listed (state: position, then
// velocity).
void move_grains(const ExecSpace& exec, const Particles& p, int b, int e,
                 const Kokkos::View<ParticleId*, MemSpace>& ids,
                 const Kokkos::View<double* [6], Kokkos::LayoutRight, MemSpace>& state, int k) {
  Kokkos::parallel_for(
      "silodem::relocate", Range(exec, b, e), KOKKOS_LAMBDA(const int i) {
        for (int q = 0; q < k; ++q) {
          if (p.id(i) != ids(q)) continue;
          for (int a = 0; a < 3; ++a) {
            p.position(i, a) = state(q, a);
            p.velocity(i, a) = state(q, 3 + a);
          }
          for (int f = 0; f < static_cast<int>(p.wall_spring.extent(1)); ++f)
            for (int a = 0; a < 3; ++a) p.wall_spring(i, f, a) = 0;
        }
      });
}

bool same_vec(const Vec3d& a, const Vec3d& b) {
  return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
}

// Rows [b, e) of a per-grain or per-slot array, (row, [feature,] component) flattened, on the
// host: one replica's share of the arrays moves, not the ensemble's.
template <class V>
std::vector<double> rows_of(const ExecSpace& exec, const V& v, int b, int e) {
  const int n = e - b;
  const int nf = V::rank == 3 ? static_cast<int>(v.extent(1)) : 1;
  Kokkos::View<double*, MemSpace> flat("silodem::rows", static_cast<size_t>(n) * nf * 3);
  Kokkos::parallel_for(
      "silodem::rows_of", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
        // Captured here, not first inside the if constexpr (nvcc cannot).
        const auto src = v;
        const auto dst = flat;
        const int row = b + i;
        for (int f = 0; f < nf; ++f)
          for (int a = 0; a < 3; ++a) {
            if constexpr (V::rank == 3)
              dst((static_cast<size_t>(i) * nf + f) * 3 + a) = src(row, f, a);
            else
              dst(static_cast<size_t>(i) * 3 + a) = src(row, a);
          }
      });
  auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), flat);
  return std::vector<double>(h.data(), h.data() + h.extent(0));
}

// run.device_block and run.gather_lanes, checked (the scene parser has said so already;
// this guards other callers). Automatic: Kokkos' own block size and one lane per grain.
LaunchShape launch_shape_of(const SystemSpec& s) {
  const int b = s.device_block, l = s.gather_lanes;
  if (!(b == 0 || (b >= 32 && b <= 1024 && b % 32 == 0)))
    throw std::invalid_argument("device_block = " + std::to_string(b) +
                                ": must be 0 (automatic) or a multiple of 32 in [32, 1024]");
  if (!(l >= 0 && l <= 32 && (l & (l - 1)) == 0))
    throw std::invalid_argument("gather_lanes = " + std::to_string(l) +
                                ": must be 0 (automatic) or a power of two up to 32");
  if (b > 0 && l > b)
    throw std::invalid_argument("gather_lanes = " + std::to_string(l) +
                                ": must not exceed device_block = " + std::to_string(b));
  return LaunchShape{b, l == 0 ? 1 : l};
}

}  // namespace

ContactConstants grain_grain_constants(const Material& g) {
  ContactConstants c;
  c.e_star = effective_youngs_modulus(g, g);
  c.g_star = effective_shear_modulus(g, g);
  c.beta = beta_of(g.restitution);
  c.friction = g.friction;
  return c;
}

ContactConstants grain_wall_constants(const Material& g, const Material& w) {
  ContactConstants c;
  c.e_star = effective_youngs_modulus(g, w);
  c.g_star = effective_shear_modulus(g, w);
  c.beta = beta_of(w.restitution);
  c.friction = w.friction;
  return c;
}

Engine::Engine(const SystemSpec& spec, const ExecSpace& exec)
    : Engine(std::vector<SystemSpec>{spec}, exec) {}

Engine::Engine(const std::vector<SystemSpec>& specs, const ExecSpace& exec) : exec_(exec) {
  init_common(specs);
  int n = 0;
  for (const SystemSpec& s : specs) n += static_cast<int>(s.grains.size());
  allocate(n);
  int offset = 0;
  for (size_t r = 0; r < specs.size(); ++r) {
    upload_grains(specs[r].grains, offset, static_cast<int>(r));
    rep_[r].count = static_cast<int>(specs[r].grains.size());
    offset += rep_[r].count;
  }
  rebuild();
  rebuilds_ = 0;
  for (Replica& r : rep_) r.rebuilds = 0;
  check_initial_overlaps(specs[0].overlap_tolerance);
  // Forces at t = 0, without advancing the springs.
  compute_forces(false);
  reset_energy_reference();
  exec_.fence("silodem::Engine::Engine");
}

Engine::Engine(const SystemSpec& spec, const EngineState& state, const ExecSpace& exec)
    : Engine(std::vector<SystemSpec>{spec}, std::vector<EngineState>{state}, exec) {}

Engine::Engine(const std::vector<SystemSpec>& specs, const std::vector<EngineState>& states,
               const ExecSpace& exec)
    : exec_(exec) {
  init_common(specs);
  restore(states);
  reset_energy_reference();
  exec_.fence("silodem::Engine::Engine(state)");
}

Kokkos::pair<int, int> Engine::block(int r) const {
  if (r < 0) return {0, p_.count};
  if (r >= replica_count())
    throw std::out_of_range("replica " + std::to_string(r) + " of an ensemble of " +
                            std::to_string(replica_count()));
  return {rep_[r].begin, rep_[r].begin + rep_[r].count};
}

std::string Engine::replica_label(int r) const {
  return replica_count() > 1 ? " (replica " + std::to_string(r) + ")" : "";
}

void Engine::update_blocks() {
  int begin = 0;
  for (Replica& r : rep_) {
    r.begin = begin;
    begin += r.count;
  }
  if (blocks_.extent(0) != rep_.size()) return;  // before init_common allocated it
  bool same = true;
  for (int r = 0; r < replica_count(); ++r) {
    same = same && blocks_host_(r, 0) == rep_[r].begin && blocks_host_(r, 1) == rep_[r].count;
    blocks_host_(r, 0) = rep_[r].begin;
    blocks_host_(r, 1) = rep_[r].count;
  }
  if (!same) Kokkos::deep_copy(exec_, blocks_, blocks_host_);
}

EngineState Engine::save_state() const {
  if (replica_count() != 1)
    throw std::logic_error("Engine::save_state(): an ensemble saves one state per replica");
  return save_state(0);
}

EngineState Engine::save_state(int r) const {
  exec_.fence("silodem::Engine::save_state");
  const auto [b, e] = block(r);
  const Replica& R = rep_[r];
  EngineState st;
  st.steps = step_count(r);
  st.rebuilds = R.rebuilds;
  st.time = time(r);
  st.grid_origin = to_array(grid_.origin);
  st.has_gravity = true;
  st.gravity = to_array(R.physics.gravity);
  st.rebuild_pending = R.rebuild_pending;
  const GrainSnapshot g = snapshot(r);
  st.id = g.id;
  st.radius = g.radius;
  st.position = g.position;
  st.velocity = g.velocity;
  st.angular_velocity = g.angular_velocity;
  st.force = g.force;
  st.torque = g.torque;
  const int n = e - b, nf = static_cast<int>(p_.wall_spring.extent(1));
  const std::vector<double> at_build = rows_of(exec_, p_.position_at_build, b, e);
  st.position_at_build.resize(n);
  for (int i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      st.position_at_build[i][a] = at_build[static_cast<size_t>(i) * 3 + a];
  st.wall_features = nf;
  st.wall_spring = rows_of(exec_, p_.wall_spring, b, e);
  if (list_.pairs > 0) {
    // A replica owns the slots of its grains, a contiguous range: its partners are its own.
    int s0 = 0, s1 = 0;
    Kokkos::deep_copy(s0, Kokkos::subview(list_.offsets, b));
    Kokkos::deep_copy(s1, Kokkos::subview(list_.offsets, e));
    if (s1 > s0) {
      auto hp = Kokkos::create_mirror_view_and_copy(
          Kokkos::HostSpace(), Kokkos::subview(list_.partners, Kokkos::make_pair(s0, s1)));
      for (int s = 0; s < s1 - s0; ++s) st.list_partners.push_back(hp(s) - b);
      if (pair_friction_) st.list_springs = rows_of(exec_, list_.tangential_spring, s0, s1);
    }
  }
  st.silo = silo_;
  if (silo_) {
    st.contact_peak = contact_peak(r);
    st.counters = silo_counters(r);
    st.planes = R.planes;
    const int listed = static_cast<int>(st.counters.reinjected);
    if (listed > 0) {
      auto hid = Kokkos::create_mirror_view_and_copy(
          Kokkos::HostSpace(),
          Kokkos::subview(hooks_.reinject_ids, r, Kokkos::make_pair(0, listed)));
      for (int k = 0; k < listed; ++k) st.reinject_ids.push_back(hid(k));
    }
  }
  st.perturbation = R.perturbation;
  for (const FloorWithHoleWall& f : R.floors) st.floor_open.push_back(static_cast<char>(f.open));
  return st;
}

void Engine::restore(const std::vector<EngineState>& states) {
  look_soon();
  const int nr = replica_count();
  if (static_cast<int>(states.size()) != nr)
    throw std::invalid_argument(std::to_string(states.size()) + " saved states for " +
                                std::to_string(nr) + " replicas");
  int n = 0;
  for (int r = 0; r < nr; ++r) {
    const EngineState& st = states[r];
    if (st.has_gravity) rep_[r].physics.gravity = to_vec(st.gravity);
    rep_[r].rebuild_pending = st.rebuild_pending;
    if (st.wall_features != std::max(walls_.feature_count(), 1))
      throw std::invalid_argument("checkpoint has " + std::to_string(st.wall_features) +
                                  " wall features, the scene " +
                                  std::to_string(walls_.feature_count()));
    if (!same_vec(st.grid_origin, states[0].grid_origin))
      throw std::invalid_argument(
          "the saved replicas do not share the cell grid's origin "
          "(replica " +
          std::to_string(r) + ")");
    n += static_cast<int>(st.id.size());
  }
  allocate(n);
  int offset = 0;
  for (int r = 0; r < nr; ++r) {
    const EngineState& st = states[r];
    const int k = static_cast<int>(st.id.size());
    std::vector<GrainSpec> grains(k);
    for (int i = 0; i < k; ++i) {
      grains[i].id = st.id[i];
      grains[i].diameter = 2.0 * st.radius[i];
      grains[i].position = st.position_at_build[i];  // the list is rebuilt where it was built
      grains[i].velocity = st.velocity[i];
      grains[i].angular_velocity = st.angular_velocity[i];
    }
    upload_grains(grains, offset, r);
    rep_[r].count = k;
    offset += k;
    for (size_t q = 0; q < rep_[r].floors.size() && q < st.floor_open.size(); ++q)
      rep_[r].floors[q].open = st.floor_open[q];
  }
  update_blocks();
  upload_floors();
  grid_.origin = to_vec(states[0].grid_origin);
  Kokkos::deep_copy(exec_, p_.position_at_build, p_.position);
  // Binning at the build positions must give back the saved order: the saved grains are
  // sorted by the cells of those positions, ties by id.
  bins_.bin(exec_, grid_, nr, p_);
  {
    auto perm = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bins_.perm);
    for (int i = 0; i < n; ++i)
      if (perm(i) != i)
        throw std::invalid_argument(
            "checkpoint grains are not in the order of their last list "
            "build; the checkpoint is inconsistent");
  }
  list_.build(exec_, grid_, box_, p_, bins_.cell_start, skin_);
  pair_buffers_.reserve(list_.capacity(), pair_friction_, pairs_by_owner());
  {
    auto off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.offsets);
    auto hp = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.partners);
    decltype(Kokkos::create_mirror_view(list_.tangential_spring)) hsp;
    if (pair_friction_) hsp = Kokkos::create_mirror_view(list_.tangential_spring);
    for (int r = 0; r < nr; ++r) {
      const EngineState& st = states[r];
      const auto [b, e] = block(r);
      const int s0 = off(b), s1 = off(e);
      if (s1 - s0 != static_cast<int>(st.list_partners.size()))
        throw std::invalid_argument(
            "rebuilt neighbour list differs from the checkpoint's (" + std::to_string(s1 - s0) +
            " vs " + std::to_string(st.list_partners.size()) + " pairs)" + replica_label(r));
      for (int s = s0; s < s1; ++s) {
        if (hp(s) - b != st.list_partners[s - s0])
          throw std::invalid_argument("rebuilt neighbour list differs from the checkpoint's" +
                                      replica_label(r));
        if (pair_friction_)
          for (int a = 0; a < 3; ++a)
            hsp(s, a) = st.list_springs[static_cast<size_t>(s - s0) * 3 + a];
      }
    }
    if (pair_friction_ && list_.pairs > 0) Kokkos::deep_copy(exec_, list_.tangential_spring, hsp);
  }
  exec_.fence("silodem::Engine::restore");
  // Now the state of the moment: positions, forces, wall springs.
  auto hx = Kokkos::create_mirror_view(p_.position);
  auto hf = Kokkos::create_mirror_view(p_.force);
  auto ht = Kokkos::create_mirror_view(p_.torque);
  auto hs = Kokkos::create_mirror_view(p_.wall_spring);
  const int nf = static_cast<int>(p_.wall_spring.extent(1));
  for (int r = 0; r < nr; ++r) {
    const EngineState& st = states[r];
    const int b = rep_[r].begin;
    for (int i = 0; i < rep_[r].count; ++i)
      for (int a = 0; a < 3; ++a) {
        hx(b + i, a) = st.position[i][a];
        hf(b + i, a) = st.force[i][a];
        ht(b + i, a) = st.torque[i][a];
        for (int f = 0; f < nf; ++f)
          hs(b + i, f, a) = st.wall_spring[(static_cast<size_t>(i) * nf + f) * 3 + a];
      }
  }
  Kokkos::deep_copy(exec_, p_.position, hx);
  Kokkos::deep_copy(exec_, p_.force, hf);
  Kokkos::deep_copy(exec_, p_.torque, ht);
  Kokkos::deep_copy(exec_, p_.wall_spring, hs);
  // Replicas saved at different steps go on from their own: the ensemble counts from the
  // latest, the others carry an offset.
  steps_ = 0;
  for (const EngineState& st : states) steps_ = std::max(steps_, st.steps);
  for (int r = 0; r < nr; ++r) rep_[r].step_offset = states[r].steps - steps_;
  upload_silo();
  rebuilds_ = 0;
  for (int r = 0; r < nr; ++r) {
    rep_[r].rebuilds = states[r].rebuilds;
    rebuilds_ = std::max(rebuilds_, states[r].rebuilds);
  }
  for (int r = 0; r < nr; ++r) {
    const EngineState& st = states[r];
    if (st.silo) {
      enable_silo(r, st.planes);
      auto c = Kokkos::create_mirror_view(hooks_.counters);
      Kokkos::deep_copy(c, hooks_.counters);
      c(r, crossings_down) = st.counters.crossings_down;
      c(r, crossings_up) = st.counters.crossings_up;
      c(r, last_crossing_step) = st.counters.last_crossing_step;
      c(r, reinject_count) = static_cast<long long>(st.reinject_ids.size());
      Kokkos::deep_copy(exec_, hooks_.counters, c);
      counters_seen_valid_ = false;
      auto hid = Kokkos::create_mirror_view(hooks_.reinject_ids);
      Kokkos::deep_copy(hid, hooks_.reinject_ids);
      for (size_t k = 0; k < st.reinject_ids.size(); ++k) hid(r, k) = st.reinject_ids[k];
      Kokkos::deep_copy(exec_, hooks_.reinject_ids, hid);
      // A perturbation in progress goes on with the peaks it has seen so far.
      Kokkos::deep_copy(exec_, Kokkos::subview(peak_.peak, r, static_cast<int>(peak_overlap)),
                        static_cast<real>(st.contact_peak.overlap));
      Kokkos::deep_copy(exec_,
                        Kokkos::subview(peak_.peak, r, static_cast<int>(peak_force_per_mass)),
                        static_cast<real>(st.contact_peak.force_per_mass));
    }
    set_perturbation(r, st.perturbation);
  }
  upload_physics();  // the saved gravities
}

void Engine::init_common(const std::vector<SystemSpec>& specs) {
  if (specs.empty()) throw std::invalid_argument("an ensemble needs at least one replica");
  const SystemSpec& spec = specs[0];
  const int nr = static_cast<int>(specs.size());
  if (spec.stability.check_every < 1)
    throw std::invalid_argument("stability.check_every must be >= 1");
  stability_ = spec.stability;
  deep_.seen = Kokkos::View<unsigned long long, MemSpace>("silodem::deep_contact");
  Kokkos::deep_copy(deep_.seen, DeepContactWatch::none);
  deep_.max_overlap = stability_.max_overlap;
  drift_watch_ = Kokkos::View<DriftWatch, MemSpace>("silodem::drift_watch");
  drift_seen_ = Kokkos::create_mirror_view(drift_watch_);
  drift_extremes_ = Kokkos::View<DriftExtremes, MemSpace>("silodem::drift_extremes");
  if (spec.list_check_max_interval < 1)
    throw std::invalid_argument(
        "list_check_max_interval = " + std::to_string(spec.list_check_max_interval) +
        ": must be >= 1 (1: the host looks at the displacement every step)");
  list_check_max_ = spec.list_check_max_interval;
  drift_fusion_ = spec.drift_fusion;
  shape_ = launch_shape_of(spec);
  if (!(spec.skin >= 0)) throw std::invalid_argument("skin must be >= 0");
  skin_ = spec.skin;
  rebuild_every_ = spec.rebuild_every;
  if (rebuild_every_ < 0)
    throw std::invalid_argument("rebuild_every = " + std::to_string(rebuild_every_) +
                                ": must be 0 (on displacement) or a number of steps");
  domain_min_ = to_vec(spec.domain.min);
  domain_max_ = to_vec(spec.domain.max);
  pair_friction_ = spec.grain_material.friction > 0;
  wall_friction_ = spec.wall_material.friction > 0;
  // What the replicas share: one grid, one list, one set of wall types, one kernel variant.
  for (int r = 1; r < nr; ++r) {
    const SystemSpec& s = specs[r];
    auto differs = [&](const std::string& what) {
      throw std::invalid_argument(
          "replica " + std::to_string(r) + ": " + what +
          " differs from replica 0's; the replicas of an ensemble share the domain, the skin, "
          "the rebuild policy, the stability watch, the wall types and whether grains and "
          "walls have friction");
    };
    if (!same_vec(s.domain.min, spec.domain.min) || !same_vec(s.domain.max, spec.domain.max) ||
        s.domain.periodic != spec.domain.periodic)
      differs("the domain");
    if (s.skin != spec.skin) differs("the skin");
    if (s.rebuild_every != spec.rebuild_every) differs("run.rebuild_every");
    if (s.list_check_max_interval != spec.list_check_max_interval)
      differs("run.list_check_max_interval");
    if (s.device_block != spec.device_block || s.gather_lanes != spec.gather_lanes)
      differs("run.device_block or run.gather_lanes");
    if (s.drift_fusion != spec.drift_fusion) differs("run.kick_drift");
    if (s.stability.check_every != spec.stability.check_every ||
        s.stability.max_overlap != spec.stability.max_overlap ||
        s.stability.energy_jump != spec.stability.energy_jump)
      differs("the stability watch");
    if ((s.grain_material.friction > 0) != pair_friction_ ||
        (s.wall_material.friction > 0) != wall_friction_)
      differs("whether there is friction");
    if (s.overlap_tolerance != spec.overlap_tolerance) differs("run.initial_overlap_tolerance");
    if (s.walls.size() != spec.walls.size()) differs("the number of walls");
    for (size_t w = 0; w < s.walls.size(); ++w)
      if (s.walls[w].type != spec.walls[w].type ||
          (s.walls[w].type == WallType::floor_with_hole && s.walls[w].hole != spec.walls[w].hole))
        differs("the type of " + s.walls[w].name);
  }
  rep_.assign(nr, Replica{});
  for (int r = 0; r < nr; ++r) {
    const SystemSpec& s = specs[r];
    if (!(s.timestep > 0)) throw std::invalid_argument("timestep must be > 0");
    Replica& R = rep_[r];
    R.grain_material = s.grain_material;
    R.pair_constants = grain_grain_constants(s.grain_material);
    R.wall_constants = grain_wall_constants(s.grain_material, s.wall_material);
    R.physics.dt = s.timestep;
    R.physics.gravity = to_vec(s.gravity);
    R.physics.pair_law = HertzMindlin<true>(R.pair_constants);
    R.physics.wall_law = HertzMindlin<true>(R.wall_constants);
    R.physics.active = 1;
  }
  list_.with_springs = old_list_.with_springs = pair_friction_;
  list_.with_reverse_positions = old_list_.with_reverse_positions = pairs_by_owner();
  build_walls(specs);
  setup_grid(spec);
  for (int r = 1; r < nr; ++r) {
    double r_max = 0.5 * specs[r].max_grain_diameter;
    for (const GrainSpec& g : specs[r].grains) r_max = std::max(r_max, 0.5 * g.diameter);
    if (static_cast<real>(r_max) != max_radius_)
      throw std::invalid_argument("replica " + std::to_string(r) +
                                  ": the largest grain differs from replica 0's; the replicas of "
                                  "an ensemble share the cell grid");
  }
  physics_ = ReplicaTable("silodem::replica_physics", nr);
  rebuild_due_ = RebuildFlags("silodem::rebuild_due", nr);
  rebuild_due_host_ = Kokkos::create_mirror_view(rebuild_due_);
  due_list_ = IndexView("silodem::due_replicas", nr);
  due_list_host_ = Kokkos::create_mirror_view(due_list_);
  blocks_ = ReplicaBlocks("silodem::replica_blocks", nr);
  blocks_host_ = Kokkos::create_mirror_view(blocks_);
  replica_drift_ = Kokkos::View<real*, MemSpace>("silodem::replica_drift", nr);
  replica_drift_host_ = Kokkos::create_mirror_view(replica_drift_);
  replica_drift_seen_.assign(nr, 0.0);
  upload_physics();
}

void Engine::upload_physics() {
  // Not initialised: every entry is assigned below (on the GPU build an initialised host
  // mirror is an OpenMP launch, tens of µs, at every protocol action of every replica).
  auto h = Kokkos::create_mirror_view(Kokkos::WithoutInitializing, physics_);
  for (int r = 0; r < replica_count(); ++r) h(r) = rep_[r].physics;
  Kokkos::deep_copy(exec_, physics_, h);
}

void Engine::set_active(int r, bool active) {
  block(r);
  if (active && rep_[r].failed)
    throw std::logic_error("replica " + std::to_string(r) +
                           " blew up and stays frozen: its state is not one to go on from");
  if ((rep_[r].physics.active != 0) == active) return;
  look_soon();
  if (active)
    rep_[r].step_offset -= steps_ - rep_[r].frozen_since;  // the steps it sat out
  else
    rep_[r].frozen_since = steps_;
  rep_[r].physics.active = active ? 1 : 0;
  upload_physics();
  if (active && silo_) upload_silo();  // its step offset changed
}

void Engine::allocate(int n) {
  const int nf = walls_.feature_count();
  p_ = Particles("silodem::grains::", n, nf);
  scratch_ = Particles("silodem::grains_sorted::", n, nf);
}

// Writes grains[k] into slot offset + k, in replica r; masses and inertias from its material.
void Engine::check_diameter(const GrainSpec& g) const {
  const double max_d = 2.0 * max_radius_;
  // max_radius_ is stored in the device scalar: allow its rounding (float builds).
  if (g.diameter > max_d * (1 + 8 * std::numeric_limits<real>::epsilon()))
    throw std::invalid_argument(
        "grain " + std::to_string(g.id) + " of diameter " + std::to_string(g.diameter) +
        " m is larger than the cell grid was made for (" + std::to_string(max_d) + " m)");
}

void Engine::upload_grains(const std::vector<GrainSpec>& grains, int offset, int r) {
  const int n = static_cast<int>(grains.size());
  if (n == 0) return;
  // Staged through contiguous views of their own: a strided subview of a device array cannot
  // be the target of a host copy. Whole views go over, rows past n included (stale, unread).
  // The device may still be reading the stage for the last batch (place_new_grains): wait
  // before the host writes it again or it is replaced.
  exec_.fence("silodem::Engine::upload_grains");
  UploadStage& u = upload_;
  if (static_cast<int>(u.grains.position.extent(0)) < n) {
    u.grains =
        Particles("silodem::grains_upload::", grown_extent(u.grains.position.extent(0), n), 1);
    u.x = Kokkos::create_mirror_view(u.grains.position);
    u.v = Kokkos::create_mirror_view(u.grains.velocity);
    u.w = Kokkos::create_mirror_view(u.grains.angular_velocity);
    u.r = Kokkos::create_mirror_view(u.grains.radius);
    u.inv_mass = Kokkos::create_mirror_view(u.grains.inv_mass);
    u.inv_inertia = Kokkos::create_mirror_view(u.grains.inv_inertia);
    u.id = Kokkos::create_mirror_view(u.grains.id);
  }
  Particles& staged = u.grains;
  staged.count = n;
  const auto &hx = u.x, &hv = u.v, &hw = u.w;
  const auto& hr = u.r;
  const auto &him = u.inv_mass, &hii = u.inv_inertia;
  const auto& hid = u.id;
  const double rho = rep_[r].grain_material.density;
  for (int i = 0; i < n; ++i) {
    const GrainSpec& g = grains[i];
    check_diameter(g);
    const double rad = 0.5 * g.diameter;
    const double m = rho * 4.0 / 3.0 * kPi * rad * rad * rad;
    for (int a = 0; a < 3; ++a) {
      hx(i, a) = g.position[a];
      hv(i, a) = g.velocity[a];
      hw(i, a) = g.angular_velocity[a];
    }
    hr(i) = rad;
    him(i) = 1.0 / m;
    hii(i) = 1.0 / (0.4 * m * rad * rad);
    hid(i) = g.id;
  }
  Kokkos::deep_copy(exec_, staged.position, hx);
  Kokkos::deep_copy(exec_, staged.velocity, hv);
  Kokkos::deep_copy(exec_, staged.angular_velocity, hw);
  Kokkos::deep_copy(exec_, staged.radius, hr);
  Kokkos::deep_copy(exec_, staged.inv_mass, him);
  Kokkos::deep_copy(exec_, staged.inv_inertia, hii);
  Kokkos::deep_copy(exec_, staged.id, hid);
  place_new_grains(exec_, staged, p_, offset, rep_[r].physics.gravity, r);
}

void Engine::build_walls(const std::vector<SystemSpec>& specs) {
  std::vector<PlaneWall> planes;
  std::vector<RectangleWall> rects;
  std::vector<CylinderWall> cyls;
  std::vector<FloorWithHoleWall> floors;
  for (size_t r = 0; r < specs.size(); ++r) {
    std::vector<int> order[4];
    for (size_t idx = 0; idx < specs[r].walls.size(); ++idx) {
      const WallSpec& w = specs[r].walls[idx];
      order[static_cast<int>(w.type)].push_back(static_cast<int>(idx));
      switch (w.type) {
        case WallType::plane:
          planes.push_back({to_vec(w.point), unit(w.normal, w.name + ".normal")});
          break;
        case WallType::rectangle: {
          const Vec3 n = unit(w.normal, w.name + ".normal");
          Vec3 u = to_vec(w.axis_u);
          u -= dot(u, n) * n;
          if (!(norm(u) > 1e-12))
            throw std::invalid_argument(w.name + ".axis_u must not be parallel to the normal");
          u = (1.0 / norm(u)) * u;
          rects.push_back({to_vec(w.point), u, cross(n, u), static_cast<real>(w.half_u),
                           static_cast<real>(w.half_v)});
          break;
        }
        case WallType::cylinder:
          cyls.push_back(
              {to_vec(w.point), unit(w.axis, w.name + ".axis"), static_cast<real>(w.radius)});
          break;
        case WallType::floor_with_hole: {
          FloorWithHoleWall f{};
          f.point = to_vec(w.point);
          f.normal = unit(w.normal, w.name + ".normal");
          Vec3 u = to_vec(w.axis_u);
          u -= dot(u, f.normal) * f.normal;
          if (w.hole == HoleShape::slot && !(norm(u) > 1e-12))
            throw std::invalid_argument(w.name + ".slot_axis must not be parallel to the normal");
          f.slot_axis = norm(u) > 1e-12 ? (1.0 / norm(u)) * u : Vec3{0, 0, 0};
          f.across = cross(f.normal, f.slot_axis);
          f.half_width = 0.5 * w.hole_diameter;
          f.kind =
              w.hole == HoleShape::circle ? FloorWithHoleWall::circle : FloorWithHoleWall::slot;
          f.open = w.open ? 1 : 0;
          floors.push_back(f);
          rep_[r].floors.push_back(f);
          break;
        }
      }
    }
    if (r == 0) {
      wall_scene_index_.clear();
      for (const auto& o : order)
        wall_scene_index_.insert(wall_scene_index_.end(), o.begin(), o.end());
    }
  }
  auto upload = [&](auto& view, const auto& vec, const char* label) {
    using V = std::remove_reference_t<decltype(view)>;
    view = V(std::string(label), vec.size());
    auto h = Kokkos::create_mirror_view(view);
    for (size_t k = 0; k < vec.size(); ++k) h(k) = vec[k];
    Kokkos::deep_copy(exec_, view, h);
  };
  upload(walls_.planes, planes, "silodem::walls::planes");
  upload(walls_.rectangles, rects, "silodem::walls::rectangles");
  upload(walls_.cylinders, cyls, "silodem::walls::cylinders");
  upload(walls_.floors, floors, "silodem::walls::floors");
  const int nr = static_cast<int>(specs.size());
  walls_.n_planes = static_cast<int>(planes.size()) / nr;
  walls_.n_rectangles = static_cast<int>(rects.size()) / nr;
  walls_.n_cylinders = static_cast<int>(cyls.size()) / nr;
  walls_.n_floors = static_cast<int>(floors.size()) / nr;
}

void Engine::setup_grid(const SystemSpec& spec) {
  double r_max = 0.5 * spec.max_grain_diameter;
  for (const GrainSpec& g : spec.grains) r_max = std::max(r_max, 0.5 * g.diameter);
  max_radius_ = r_max;
  const double cutoff = std::max(2.0 * r_max + skin_, 1e-300);
  const double lo[3] = {domain_min_.x, domain_min_.y, domain_min_.z};
  const double hi[3] = {domain_max_.x, domain_max_.y, domain_max_.z};
  double len[3];
  long dims[3];
  for (int a = 0; a < 3; ++a) {
    len[a] = hi[a] - lo[a];
    if (!(len[a] > 0))
      throw std::invalid_argument(std::string("domain.max must exceed domain.min along ") +
                                  axis_name(a));
    dims[a] = std::max(1L, static_cast<long>(std::floor(len[a] / cutoff)));
    grid_.periodic[a] = spec.domain.periodic[a];
    if (grid_.periodic[a] && dims[a] < 3) {
      std::ostringstream m;
      m << "a periodic domain needs a length of at least 3 neighbour cutoffs along " << axis_name(a)
        << ": " << len[a] << " m < 3 x (largest diameter + skin) = " << 3 * cutoff << " m";
      throw std::invalid_argument(m.str());
    }
  }
  // Keep the grid in proportion to the grains: a huge empty domain must not allocate
  // billions of cells. Coarser cells stay correct, only slower to search.
  const long limit = std::max<long>(1 << 20, 8L * static_cast<long>(spec.grains.size()));
  while (dims[0] * dims[1] * dims[2] > limit) {
    int a = 0;
    for (int b = 1; b < 3; ++b)
      if (dims[b] > dims[a]) a = b;
    dims[a] = std::max(grid_.periodic[a] ? 3L : 1L, dims[a] / 2);
  }
  grid_.origin = domain_min_;
  grid_.dims[0] = static_cast<int>(dims[0]);
  grid_.dims[1] = static_cast<int>(dims[1]);
  grid_.dims[2] = static_cast<int>(dims[2]);
  grid_.inv_cell = {static_cast<real>(dims[0] / len[0]), static_cast<real>(dims[1] / len[1]),
                    static_cast<real>(dims[2] / len[2])};
  if (static_cast<long>(grid_.ncells()) * replica_count() > 2147483647L)
    throw std::invalid_argument("an ensemble of " + std::to_string(replica_count()) +
                                " replicas of " + std::to_string(grid_.ncells()) +
                                " cells each is over the 2^31 cell index limit");
  periodic_ = false;
  for (int a = 0; a < 3; ++a) {
    const double l = grid_.periodic[a] ? len[a] : 0.0;
    (a == 0 ? box_.length.x : a == 1 ? box_.length.y : box_.length.z) = l;
    (a == 0   ? box_.half_length.x
     : a == 1 ? box_.half_length.y
              : box_.half_length.z) = l > 0 ? 0.5 * l : Kokkos::Experimental::infinity_v<real>;
    periodic_ = periodic_ || grid_.periodic[a];
  }
}

void Engine::check_domain() {
  Vec3 lo = domain_min_;
  const Vec3 hi = domain_max_;
  // In a silo every grain below the re-injection plane is on its way back to the top (its
  // crossing is recorded in the drift and the protocol re-injects it at its next check), so
  // one that falls past the bottom of the box is not lost: at 980 m/s^2 the grains a
  // perturbation squeezes are thrown out of the orifice at 12-18 m/s, past the 10 d of room in
  // one check interval. The grid files such a grain in its bottom cells meanwhile.
  if (silo_) lo.z = -Kokkos::Experimental::infinity_v<real>;
  const CellGrid g = grid_;
  int outside = count_outside(exec_, p_, lo, hi, g, physics_);
  if (outside == 0) return;
  // Grains thrown out of the box by an unstable step: report the blow-up, not the box.
  watch_health();
  if (replica_count() > 1 && (outside = count_outside(exec_, p_, lo, hi, g, physics_)) == 0)
    return;  // every one of them was in a replica that blew up, now frozen
  const GrainSnapshot s = snapshot();
  for (size_t i = 0; i < s.id.size(); ++i) {
    if (rep_[s.replica[i]].physics.active == 0) continue;
    for (int a = 0; a < 3; ++a) {
      const double x = s.position[i][a];
      const double l = a == 0 ? lo.x : (a == 1 ? lo.y : lo.z);
      const double h = a == 0 ? hi.x : (a == 1 ? hi.y : hi.z);
      if (std::isnan(x) || (!g.periodic[a] && (x < l || x > h))) {
        std::ostringstream m;
        m << outside << " grain(s) outside the domain at t = " << time(s.replica[i]) << " s (step "
          << step_count(s.replica[i]) << "); first: grain id " << s.id[i]
          << replica_label(s.replica[i]) << " at " << axis_name(a) << " = " << x << " m, domain "
          << axis_name(a) << " in [" << l << ", " << h
          << "] m. Enlarge domain.min/domain.max, make the axis periodic, or close the "
             "domain with walls";
        if (replica_count() == 1) throw SimulationError(m.str());
        // In an ensemble, that replica alone stops; the scan goes on for the others.
        fail_replica(s.replica[i], BlowUpCause::outside_domain, {s.id[i]}, m.str());
        break;
      }
    }
  }
}

void Engine::check_initial_overlaps(double tolerance) const {
  // The blow-up watch's measure, in one pass: its depths are over the radius, the tolerance is
  // over the diameter.
  const Health h = measure_health(exec_, p_, list_, box_, walls_, physics_);
  const real wall_depth = 0.5 * h.worst_wall.val;
  // A grain that starts inside a wall would be shot out at the first step and reported as a
  // blow-up of the time step: it is an error of the scene.
  if (wall_depth > tolerance) {
    const GrainSnapshot s = snapshot();
    const int i = h.worst_wall.loc;
    const int r = s.replica[i];
    ContactRecord deepest;
    for (const ContactRecord& c : contacts(r))
      if (c.id_a == s.id[i] && c.id_b < 0 && c.overlap > deepest.overlap) deepest = c;
    std::ostringstream m;
    m << "initial grain " << s.id[i] << replica_label(r) << " at (" << s.position[i][0] << ", "
      << s.position[i][1] << ", " << s.position[i][2] << ") m overlaps ";
    if (deepest.wall >= 0)
      m << "walls[" << deepest.wall << "]";
    else
      m << "a wall";
    m << " by " << wall_depth * 2 * s.radius[i] << " m = " << wall_depth
      << " of its diameter; at most " << tolerance
      << " is accepted (run.initial_overlap_tolerance)";
    // WallSet puts the planes first.
    const auto planes_end = wall_scene_index_.begin() + walls_.n_planes;
    if (std::find(wall_scene_index_.begin(), planes_end, deepest.wall) != planes_end)
      m << ". A plane's grains live on the side its normal points to";
    throw std::invalid_argument(m.str());
  }
  const real worst = 0.5 * h.worst_overlap.val;
  if (worst <= tolerance) return;
  for (int r = 0; r < replica_count(); ++r) {
    const GrainSnapshot s = snapshot(r);
    std::unordered_map<std::int64_t, double> radius_of;
    for (size_t i = 0; i < s.id.size(); ++i) radius_of[s.id[i]] = s.radius[i];
    for (const ContactRecord& c : contacts(r)) {
      if (c.id_b < 0) continue;
      const double d_min = 2 * std::min(radius_of[c.id_a], radius_of[c.id_b]);
      if (c.overlap / d_min > tolerance * (1 - 1e-12)) {
        std::ostringstream m;
        m << "initial grains " << c.id_a << " and " << c.id_b << replica_label(r) << " overlap by "
          << c.overlap << " m = " << c.overlap / d_min << " of the smaller diameter; at most "
          << tolerance << " is accepted (run.initial_overlap_tolerance)";
        throw std::invalid_argument(m.str());
      }
    }
  }
  throw std::invalid_argument("initial grains overlap by " + std::to_string(worst) +
                              " of a diameter, over run.initial_overlap_tolerance");
}

void Engine::rebuild() {
  look_soon();
  rebuild_replicas(std::vector<int>(replica_count(), 1));
}

void Engine::rebuild_replicas(const std::vector<int>& asked) {
  report_flagged_deep_contact();
  // Before the build positions are taken: a replica that blew up keeps its last good ones,
  // which bin and list it (unused, as it is frozen) without a NaN or a far-away cell.
  check_domain();
  std::vector<int> due = asked;
  for (int r = 0; r < replica_count(); ++r) due[r] = due[r] && !rep_[r].failed;
  // Grain counts as at the last build and some replica not due: the due ones are rebuilt alone.
  // Only an insertion changes a replica's count, and it adds grains, so the total tells.
  const bool counts_kept = list_.grains == p_.count && list_.offsets.extent(0) > 0;
  const bool all = std::all_of(due.begin(), due.end(), [](int d) { return d != 0; });
  if (!all && counts_kept) {
    rebuild_due_replicas(due);
    return;
  }
  // The host decides which replicas are due: their flags go down once, none come back.
  for (int r = 0; r < replica_count(); ++r) rebuild_due_host_(r) = due[r];
  Kokkos::deep_copy(exec_, rebuild_due_, rebuild_due_host_);
  prepare_build(exec_, p_, rebuild_due_, domain_min_, box_);
  bins_.bin(exec_, grid_, replica_count(), p_);
  permute_into(exec_, p_, scratch_, bins_.perm);
  std::swap(p_, scratch_);
  std::swap(list_, old_list_);
  list_.build(exec_, grid_, box_, p_, bins_.cell_start, skin_);
  pair_buffers_.reserve(list_.capacity(), pair_friction_, pairs_by_owner());
  // old_list_ indexes the grains as they were before the sort, i.e. scratch_.
  list_.transfer_springs(exec_, old_list_, scratch_, p_, bins_.perm);
  for (int r = 0; r < replica_count(); ++r)
    if (due[r]) ++rep_[r].rebuilds;
  update_blocks();
  ++rebuilds_;
}

void Engine::rebuild_due_replicas(const std::vector<int>& due) {
  const int nr = replica_count();
  int n_due = 0;
  for (int r = 0; r < nr; ++r) {
    rebuild_due_host_(r) = due[r];
    if (due[r]) due_list_host_(n_due++) = r;
  }
  Kokkos::deep_copy(exec_, rebuild_due_, rebuild_due_host_);
  Kokkos::deep_copy(exec_, due_list_, due_list_host_);
  if (n_due > 0) {
    prepare_build(exec_, p_, rebuild_due_, domain_min_, box_);
    bins_.bin_replicas(exec_, grid_, nr, p_, rebuild_due_, due_list_, n_due, blocks_);
    // Through scratch_, which keeps them in their old order: the spring transfer looks up the
    // partners' ids there.
    permute_due_grains(exec_, p_, scratch_, rebuild_due_, bins_.perm);
  }
  std::swap(list_, old_list_);
  list_.build(exec_, grid_, box_, p_, bins_.cell_start, skin_, &old_list_, rebuild_due_);
  pair_buffers_.reserve(list_.capacity(), pair_friction_, pairs_by_owner());
  list_.transfer_springs(exec_, old_list_, scratch_, p_, bins_.perm, rebuild_due_);
  for (int r = 0; r < nr; ++r)
    if (due[r]) ++rep_[r].rebuilds;
  ++rebuilds_;
}

const std::vector<double>& Engine::replica_displacements2() {
  replica_drift(exec_, p_, blocks_, physics_, replica_drift_);
  Kokkos::deep_copy(exec_, replica_drift_host_, replica_drift_);
  exec_.fence("silodem::Engine::replica_displacements2");
  for (int r = 0; r < replica_count(); ++r) replica_drift_seen_[r] = replica_drift_host_(r);
  return replica_drift_seen_;
}

void Engine::shift_cell_grid(const Vec3d& offset) {
  look_soon();
  grid_.origin += to_vec(offset);
}

template <bool F, bool P>
void Engine::launch_pairs(bool advance) {
  if constexpr (host_backend) {
    if (pairs_by_owner()) {
      pair_buffers_.reserve_owned(p_.count, F);
      const PairForcesByOwner<F, P> k{
          {p_, list_, pair_buffers_, physics_, box_, advance, deep_, peak_}};
      const auto policy = thread_range_policy(exec_, pair_ranges_, p_.count);
      Kokkos::parallel_for("silodem::pair_forces", policy,
                           OverThreadRanges<decltype(k)>(k, pair_ranges_));
      exec_.fence("silodem::thread_ranges_done");  // k goes out of scope
      return;
    }
  }
  PairForces<F, P> k{p_, list_, pair_buffers_, physics_, box_, advance, deep_, peak_};
  // A host backend has no thread blocks: there the block size means nothing.
  if (shape_.block == 0 || !LaunchShape::on_device())
    Kokkos::parallel_for("silodem::pair_forces", Range(exec_, 0, list_.pairs), k);
  else
    Kokkos::parallel_for("silodem::pair_forces",
                         team_policy(exec_, list_.pairs, LaunchShape{shape_.block, 1}),
                         OnePerTeamThread<decltype(k)>{k, list_.pairs});
}

template <bool PF, bool WF, bool Silo>
GatherAndKick<PF, WF, Silo> Engine::gather_kernel(bool advance, const SiloHooks& hooks) const {
  return {p_,
          list_,
          pair_buffers_,
          WallContacts<WF>{p_, walls_, physics_, advance, deep_, peak_},
          physics_,
          advance,
          hooks,
          pairs_by_owner()};
}

template <bool Silo>
KickDrift<Silo> Engine::drift_kernel(const SiloHooks& hooks) const {
  return {p_, physics_, hooks, deep_, drift_watch_, drift_fresh_};
}

template <bool PF, bool WF, bool Silo>
void Engine::launch_gather(bool advance) {
  // The closing kick of the step being computed: its drive takes the key of the next step,
  // whose opening kick comes at the same time.
  SiloHooks next = hooks_;
  next.step = steps_ + 2;
  if constexpr (host_backend) {
    if (shape_.ranged()) {
      const auto k = gather_kernel<PF, WF, Silo>(advance, next);
      const auto policy = thread_range_policy(exec_, gather_ranges_, p_.count);
      Kokkos::parallel_for("silodem::gather_walls_kick", policy,
                           OverThreadRanges<decltype(k)>(k, gather_ranges_));
      exec_.fence("silodem::thread_ranges_done");  // k goes out of scope
      return;
    }
  }
  if (shape_.ranged())
    Kokkos::parallel_for("silodem::gather_walls_kick", Range(exec_, 0, p_.count),
                         gather_kernel<PF, WF, Silo>(advance, next));
  else
    Kokkos::parallel_for(
        "silodem::gather_walls_kick", team_policy(exec_, p_.count, shape_),
        GatherAndKickLanes<PF, WF, Silo>{gather_kernel<PF, WF, Silo>(advance, next), p_.count});
}

template <bool PF, bool WF>
void Engine::launch_gather_of_scene(bool advance) {
  if (silo_ && advance)
    launch_gather<PF, WF, true>(advance);
  else
    launch_gather<PF, WF, false>(advance);
}

template <bool PF, bool WF, bool Silo>
void Engine::launch_gather_drift() {
  // The drift belongs to the next step: its crossings are counted as that step's, and the
  // closing kick before it takes that step's drive.
  SiloHooks next = hooks_;
  next.step = steps_ + 2;
  GatherKickDrift<PF, WF, Silo> k{gather_kernel<PF, WF, Silo>(true, next),
                                  drift_kernel<Silo>(next)};
  if constexpr (host_backend) {
    if (shape_.ranged()) {
      const auto policy = thread_range_policy(exec_, gather_ranges_, p_.count);
      Kokkos::parallel_reduce("silodem::gather_walls_kick_drift", policy,
                              OverThreadRangesReduce<decltype(k)>(k, gather_ranges_),
                              drift_extremes_);
      exec_.fence("silodem::thread_ranges_done");  // k goes out of scope
      drift_fresh_ = false;
      return;
    }
  }
  if (shape_.ranged())
    Kokkos::parallel_reduce("silodem::gather_walls_kick_drift", FusedRange(exec_, 0, p_.count), k,
                            drift_extremes_);
  else
    Kokkos::parallel_reduce("silodem::gather_walls_kick_drift",
                            team_policy(exec_, p_.count, shape_),
                            GatherKickDriftLanes<PF, WF, Silo>{k, p_.count}, drift_extremes_);
  drift_fresh_ = false;
}

void Engine::launch_kick_drift() {
  hooks_.step = steps_ + 1;
  const auto policy = Range(exec_, 0, p_.count);
  // Into a device View: no host synchronisation, the host reads it every few steps.
  if (silo_)
    Kokkos::parallel_reduce("silodem::kick_drift", policy, drift_kernel<true>(hooks_),
                            drift_extremes_);
  else
    Kokkos::parallel_reduce("silodem::kick_drift", policy, drift_kernel<false>(hooks_),
                            drift_extremes_);
  drift_fresh_ = false;
}

void Engine::finish_step(bool fuse_next_drift) {
  if (!fuse_next_drift) {
    compute_forces(true);
    return;
  }
  pair_pass(true);
  auto with_silo = [&](auto pf, auto wf) {
    constexpr bool PF = decltype(pf)::value, WF = decltype(wf)::value;
    if (silo_)
      launch_gather_drift<PF, WF, true>();
    else
      launch_gather_drift<PF, WF, false>();
  };
  using T = std::true_type;
  using F = std::false_type;
  if (pair_friction_) {
    if (wall_friction_)
      with_silo(T{}, T{});
    else
      with_silo(T{}, F{});
  } else {
    if (wall_friction_)
      with_silo(F{}, T{});
    else
      with_silo(F{}, F{});
  }
}

void Engine::pair_pass(bool advance) {
  if (pair_friction_) {
    if (periodic_)
      launch_pairs<true, true>(advance);
    else
      launch_pairs<true, false>(advance);
  } else {
    if (periodic_)
      launch_pairs<false, true>(advance);
    else
      launch_pairs<false, false>(advance);
  }
}

void Engine::compute_forces(bool advance) {
  pair_pass(advance);
  if (pair_friction_) {
    if (wall_friction_)
      launch_gather_of_scene<true, true>(advance);
    else
      launch_gather_of_scene<true, false>(advance);
  } else {
    if (wall_friction_)
      launch_gather_of_scene<false, true>(advance);
    else
      launch_gather_of_scene<false, false>(advance);
  }
}

void Engine::read_drift_watch() {
  Kokkos::deep_copy(exec_, drift_seen_, drift_watch_);
  exec_.fence("silodem::Engine::read_drift_watch");
  drift_fresh_ = true;
  ++looks_;
  DriftWatch& w = drift_seen_();
  if (w.latest.displacement2 == Kokkos::Experimental::infinity_v<real> ||
      w.worst_before_latest == Kokkos::Experimental::infinity_v<real>) {
    report_and_clear_deep_contact();
    // The others' displacements are hidden behind the flag: rebuild now, which is always
    // safe, and count nothing as late.
    w.latest.displacement2 = Kokkos::Experimental::infinity_v<real>;
    w.worst_before_latest = 0;
  }
  // The steps since the last look ran on a list no look had confirmed for them (a fixed
  // interval confirms nothing by design).
  if (rebuild_every_ == 0 && w.worst_before_latest > 0.25 * skin_ * skin_) ++late_rebuilds_;
}

long Engine::steps_to_next_check(double margin) const {
  // The fastest grain at twice its speed, any imposed perturbation velocity and the largest
  // gravity over the interval: how far a grain could go in m steps.
  double dt = 0, g = 0, imposed = 0;
  for (const Replica& r : rep_) {
    dt = std::max(dt, static_cast<double>(r.physics.dt));
    g = std::max(g, static_cast<double>(norm(r.physics.gravity)));
    imposed = std::max(imposed, std::sqrt(imposed_speed2(r.perturbation)));
  }
  const double v = 2.0 * std::sqrt(static_cast<double>(drift_seen_().latest.speed2)) + imposed;
  auto reach = [&](long m) {
    const double t = m * dt;
    return v * t + 0.5 * g * t * t;
  };
  // The steps between two looks run unconfirmed: m of them are safe while reach(m) < margin.
  long m = 0;
  while (m + 1 < list_check_max_ && reach(m + 1) <= margin) ++m;
  return m + 1;
}

// A replica whose grains have moved this fraction of half the skin is rebuilt by a pass that
// another replica called (Engine::advance).
constexpr double kRideAlong = 0.5;

void Engine::advance(long steps) {
  counters_seen_valid_ = false;
  const real half_skin2 = 0.25 * skin_ * skin_;
  const int nr = replica_count();
  std::vector<int> flag(nr, 1);
  long& until_check = until_look_;
  bool drifted = false;  // this step's kick-drift was fused into the last step's gather
  const bool fuse = fuse_now();
  for (long s = 0; s < steps; ++s) {
    if (!drifted) launch_kick_drift();
    const bool look = --until_check <= 0;
    if (look) read_drift_watch();
    bool due = false;
    if (rebuild_every_ > 0) {
      // A fixed interval, each replica on its own count of steps; the watch only serves the
      // deep-contact report.
      for (int r = 0; r < nr; ++r) {
        // A frozen replica's clock stands still: at its due step it would be due at every step.
        flag[r] = rep_[r].physics.active &&
                  ((step_count(r) + 1) % rebuild_every_ == 0 || rep_[r].rebuild_pending);
        if (rep_[r].physics.active) rep_[r].rebuild_pending = false;
        due = due || flag[r];
      }
      if (look) until_check = list_check_max_;
      // A re-sort would make the deep-contact watch's grain indices stale: look first.
      if (due && !look) {
        read_drift_watch();
        until_check = list_check_max_;
      }
    } else if (look) {
      // On displacement. The sums do not depend on when a list was built (neighbor_list.hpp),
      // so rebuilding a replica early changes no trajectory. When a grain somewhere has moved
      // half the skin, the pass serves every replica past kRideAlong of that: a replica that
      // moves slowly rides along with the fast ones' passes, rebuilt about every 1/kRideAlong
      // of its own interval, rather than calling passes of its own or being rebuilt at every
      // pass. For the same reason the look may come every few steps: the lists only have to
      // hold until then.
      const real d2 = drift_seen_().latest.displacement2;
      due = d2 > half_skin2;
      double kept = due ? 0.0 : std::sqrt(static_cast<double>(d2));  // largest not rebuilt
      std::fill(flag.begin(), flag.end(), 1);
      if (due && nr > 1 && d2 != Kokkos::Experimental::infinity_v<real>) {
        const std::vector<double>& moved = replica_displacements2();
        int any = 0;
        for (int r = 0; r < nr; ++r) {
          flag[r] = moved[r] > kRideAlong * kRideAlong * half_skin2;
          any += flag[r];
          if (!flag[r]) kept = std::max(kept, std::sqrt(moved[r]));
        }
        if (any == 0) {  // cannot be, but a pass for none would leave the list due
          std::fill(flag.begin(), flag.end(), 1);
          kept = 0;
        }
      }
      until_check = steps_to_next_check(0.5 * skin_ - kept);
    }
    if (due) rebuild_replicas(flag);
    // Fused with the next step's drift unless the host needs the state between the two: at
    // the end of the call, or for the blow-up check (or the passes run apart).
    drifted = fuse && s + 1 < steps && (steps_ + 1) % stability_.check_every != 0;
    finish_step(drifted);
    ++steps_;
    if (steps_ % stability_.check_every == 0) watch_health();
  }
  exec_.fence("silodem::Engine::advance");
  throw_failures();
}

bool Engine::fuse_now() const {
  switch (drift_fusion_) {
    case DriftFusion::fused:
      return true;
    case DriftFusion::apart:
      return false;
    case DriftFusion::automatic:
      break;
  }
  return host_backend || p_.count <= kFusedGrainsMax;
}

void Engine::watch_health() {
  for (;;) {
    try {
      check_health();
      return;
    } catch (const BlowUpError& e) {
      if (replica_count() == 1) throw;
      // Frozen, so that the next check looks past it at the others.
      fail_replica(e);
    }
  }
}

void Engine::fail_replica(const BlowUpError& e) {
  fail_replica(e.replica, e.cause, e.ids, e.what());
}

void Engine::fail_replica(int r, BlowUpCause cause, const std::vector<ParticleId>& ids,
                          const std::string& message) {
  ReplicaFailure f;
  f.replica = r;
  f.cause = cause;
  f.step = step_count(r);
  f.time = time(r);
  f.ids = ids;
  f.message = "replica " + std::to_string(r) + ": " + message;
  f.state = snapshot(r);
  f.contacts = contacts(r);
  rep_[r].failed = true;
  set_active(r, false);
  energy_reference_stale_ = true;
  failures_.push_back(std::move(f));
}

void Engine::refuse_if_failed(int r, const char* what) const {
  if (rep_[r].failed)
    throw SimulationError(std::string("cannot ") + what + " replica " + std::to_string(r) +
                          ": it blew up at step " + std::to_string(step_count(r)) +
                          " and is frozen");
}

void Engine::throw_failures() {
  if (failures_.empty()) return;
  std::vector<ReplicaFailure> f;
  f.swap(failures_);
  throw ReplicaBlowUps(std::move(f));
}

void Engine::enable_silo(int r, const SiloPlanes& planes) {
  look_soon();
  block(r);
  silo_ = true;
  counters_seen_valid_ = false;
  const int nr = replica_count();
  if (hooks_.counters.extent(0) == 0) {
    hooks_.counters = CounterView("silodem::silo_counters", nr);
    auto h = Kokkos::create_mirror_view(hooks_.counters);
    for (int q = 0; q < nr; ++q) {
      for (int k = 0; k < silo_counter_count; ++k) h(q, k) = 0;
      h(q, last_crossing_step) = -1;
    }
    Kokkos::deep_copy(exec_, hooks_.counters, h);
  }
  if (peak_.peak.extent(0) == 0)
    peak_.peak = decltype(peak_.peak)("silodem::contact_peak", nr);  // zero
  rep_[r].planes = planes;
  upload_silo();
  // Room for every grain of the largest replica; what is listed survives the growth.
  int need = 1;
  for (const Replica& q : rep_) need = std::max(need, q.count);
  const int have = static_cast<int>(hooks_.reinject_ids.extent(1));
  if (have < need) {
    ReinjectIdView grown("silodem::reinject_ids", nr, need);
    if (have > 0)
      Kokkos::deep_copy(exec_, Kokkos::subview(grown, Kokkos::ALL, Kokkos::make_pair(0, have)),
                        hooks_.reinject_ids);
    hooks_.reinject_ids = grown;
  }
}

void Engine::upload_silo() {
  const int nr = replica_count();
  if (hooks_.planes.extent(0) == 0)
    hooks_.planes = Kokkos::View<SiloPlaneSet*, MemSpace>("silodem::silo_planes", nr);
  auto h = Kokkos::create_mirror_view(Kokkos::WithoutInitializing, hooks_.planes);  // all assigned
  for (int r = 0; r < nr; ++r) {
    h(r).step_offset = rep_[r].step_offset;
    h(r).detector_z = rep_[r].planes.detector_z;
    h(r).reinject_z = rep_[r].planes.reinject_z;
    h(r).perturb = PerturbationRegion::from(rep_[r].perturbation);
  }
  Kokkos::deep_copy(exec_, hooks_.planes, h);
}

SiloCounters Engine::silo_counters(int r) const {
  SiloCounters c;
  block(r);
  if (!silo_) return c;
  if (!counters_seen_valid_) {
    if (counters_seen_.extent(0) != hooks_.counters.extent(0))
      counters_seen_ = Kokkos::create_mirror_view(hooks_.counters);
    Kokkos::deep_copy(counters_seen_, hooks_.counters);  // waits for the steps before it
    counters_seen_valid_ = true;
  }
  c.crossings_down = counters_seen_(r, crossings_down);
  c.crossings_up = counters_seen_(r, crossings_up);
  c.last_crossing_step = counters_seen_(r, last_crossing_step);
  c.reinjected = counters_seen_(r, reinject_count);
  return c;
}

std::vector<ParticleId> Engine::take_reinjected(int r) {
  std::vector<ParticleId> out;
  if (!silo_) return out;
  const long long n = silo_counters(r).reinjected;
  if (n == 0) return out;
  if (n > static_cast<long long>(hooks_.reinject_ids.extent(1)))
    throw SimulationError("more grains reached the re-injection plane (" + std::to_string(n) +
                          ") than there are grains: counter corrupted" + replica_label(r));
  auto ids = Kokkos::create_mirror_view_and_copy(
      Kokkos::HostSpace(),
      Kokkos::subview(hooks_.reinject_ids, r, Kokkos::make_pair(0, static_cast<int>(n))));
  for (int k = 0; k < static_cast<int>(n); ++k) out.push_back(ids(k));
  // Atomics filled the list in no set order: sort, so that what follows is deterministic.
  std::sort(out.begin(), out.end());
  Kokkos::deep_copy(exec_, Kokkos::subview(hooks_.counters, r, static_cast<int>(reinject_count)),
                    0LL);
  counters_seen_(r, reinject_count) = 0;  // read just above, so valid
  return out;
}

void Engine::set_perturbation(int r, const PerturbationSpec& q) {
  look_soon();
  block(r);
  rep_[r].perturbation = q;
  rep_[r].physics.perturbing = q.active ? 1 : 0;
  reset_energy_reference();
  upload_silo();
  upload_physics();
}

ContactPeak Engine::contact_peak(int r) const {
  block(r);
  ContactPeak c;
  if (peak_.peak.extent(0) == 0) return c;
  real h[contact_peak_entries];
  Kokkos::View<real*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> hv(
      h, contact_peak_entries);
  Kokkos::deep_copy(exec_, hv, Kokkos::subview(peak_.peak, r, Kokkos::ALL));
  exec_.fence("silodem::Engine::contact_peak");
  c.overlap = h[peak_overlap];
  c.force_per_mass = h[peak_force_per_mass];
  return c;
}

void Engine::reset_contact_peak(int r) {
  block(r);
  if (peak_.peak.extent(0) == 0) return;
  Kokkos::deep_copy(exec_, Kokkos::subview(peak_.peak, r, Kokkos::ALL), real(0));
}

void Engine::set_orifice_open(int r, bool open) {
  look_soon();
  block(r);
  if (rep_[r].floors.empty()) return;
  const int now = open ? 1 : 0;
  for (int k = 0; k < static_cast<int>(rep_[r].floors.size()); ++k) {
    FloorWithHoleWall& f = rep_[r].floors[k];
    if (f.kind == FloorWithHoleWall::slot && f.open != now)
      hand_over_slot_springs(exec_, p_, block(r), f, walls_.floor_feature(k, 0),
                             walls_.floor_feature(k, 1), open);
    f.open = now;
  }
  upload_floors();
  reset_energy_reference();
}

void Engine::set_gravity(int r, const Vec3d& g) {
  look_soon();
  block(r);
  const Vec3 now = to_vec(g);
  const Vec3 was = rep_[r].physics.gravity;
  if (now.x == was.x && now.y == was.y && now.z == was.z) return;
  rep_[r].physics.gravity = now;
  upload_physics();
  // The forces of this instant under the new gravity, so the next step's opening kick uses
  // them.
  forces_now(r);
  reset_energy_reference();
}

void Engine::upload_floors() {
  auto h = Kokkos::create_mirror_view(walls_.floors);
  const int nf = walls_.n_floors;
  for (int r = 0; r < replica_count(); ++r)
    for (int k = 0; k < nf; ++k) h(r * nf + k) = rep_[r].floors[k];
  Kokkos::deep_copy(exec_, walls_.floors, h);
}

void Engine::add_grains(int r, const std::vector<GrainSpec>& grains) {
  look_soon();
  block(r);
  refuse_if_failed(r, "add grains to");
  if (grains.empty()) return;
  check_new_grains(grains);
  exec_.fence("silodem::Engine::add_grains");
  // With the list and the indices the grains have now: the health check that reports a grain
  // outside the box reads the list, which has no rows for grains appended below.
  report_flagged_deep_contact();
  check_domain();
  // Frozen by what was just found: the next advance reports it, as any failure found here.
  if (rep_[r].failed) return;
  const int n0 = p_.count, n1 = n0 + static_cast<int>(grains.size());
  const int nf = walls_.feature_count();
  if (n1 > static_cast<int>(p_.position.extent(0))) {
    // Grown with room to spare: a silo fills in dozens of batches, an ensemble in dozens per
    // replica, and each reallocation re-initialises and copies every array.
    const int capacity = grown_extent(p_.position.extent(0), n1);
    Particles grown("silodem::grains::", capacity, nf);
    copy_grains(exec_, p_, grown, n0);
    p_ = grown;
    scratch_ = Particles("silodem::grains_sorted::", capacity, nf);
  }
  // Slots past the count are never written before they are used: still as allocated.
  p_.count = scratch_.count = n1;
  upload_grains(grains, n0, r);
  rep_[r].count += static_cast<int>(grains.size());
  // Only this replica is rebuilt (its new grains have no build position yet); the others
  // keep their order and lists, as if it had never happened.
  std::vector<int> only(replica_count(), 0);
  only[r] = 1;
  rebuild_replicas(only);
  if (silo_) enable_silo(r, rep_[r].planes);
  // Forces on the new grains from their contacts.
  forces_now(r);
  reset_energy_reference();
}

void Engine::forces_now(int r) {
  if (rep_[r].failed) return;  // frozen as it blew up: its forces stay those of that moment
  // Without advancing any spring; in an ensemble, only in replica r.
  if (replica_count() == 1) {
    compute_forces(false);
    return;
  }
  std::vector<int> was(replica_count());
  for (int q = 0; q < replica_count(); ++q) {
    was[q] = rep_[q].physics.active;
    rep_[q].physics.active = q == r ? 1 : 0;
  }
  upload_physics();
  compute_forces(false);
  for (int q = 0; q < replica_count(); ++q) rep_[q].physics.active = was[q];
  upload_physics();
}

void Engine::reset_energy_reference() {
  // An ensemble's replicas change state by hand (re-injection, perturbation) many times per
  // check interval between them: the reference is taken at the next check instead, which
  // then tests everything but the jump, rather than a pass over every grain each time.
  if (replica_count() > 1) {
    energy_reference_stale_ = true;
    return;
  }
  const Health h = measure_health(exec_, p_, list_, box_, walls_, physics_);
  energy_reference_ = h.kinetic + h.elastic;
}

void Engine::check_health() {
  const Health h = measure_health(exec_, p_, list_, box_, walls_, physics_);
  const double reference = energy_reference_;
  // Kinetic plus elastic: an arch that gives way turns stored energy into motion honestly.
  energy_reference_ = h.kinetic + h.elastic;
  // Energy the interval could have gained honestly besides the reference: gravity acting on
  // grains at rest for the whole interval, and what the perturbation imparts. An ensemble is
  // watched as a whole, with the largest of its replicas' supplies.
  double g_dt = 0, perturbation = 0;
  for (const Replica& r : rep_) {
    g_dt = std::max(
        g_dt, static_cast<double>(norm(r.physics.gravity)) * r.physics.dt * stability_.check_every);
    perturbation = std::max(perturbation, imposed_speed2(r.perturbation));
  }
  const double supply = 0.5 * h.mass * g_dt * g_dt + 0.5 * h.mass * perturbation;
  const bool non_finite = h.first_non_finite < p_.count;
  const bool deep_pair = h.worst_overlap.val > stability_.max_overlap;
  const bool deep_wall = h.worst_wall.val > stability_.max_overlap;
  const bool jump =
      !energy_reference_stale_ && h.kinetic > stability_.energy_jump * (reference + supply);
  energy_reference_stale_ = false;
  if (!(non_finite || deep_pair || deep_wall || jump)) return;

  const GrainSnapshot s = snapshot();
  std::ostringstream what;
  std::vector<int> grains;
  auto name = [&](int i) { return std::to_string(s.id[i]) + replica_label(s.replica[i]); };
  if (non_finite) {
    for (size_t i = 0; i < s.id.size() && grains.size() < 5; ++i) {
      bool bad = false;
      for (int a = 0; a < 3; ++a)
        bad = bad || !std::isfinite(s.position[i][a]) || !std::isfinite(s.velocity[i][a]) ||
              !std::isfinite(s.angular_velocity[i][a]);
      if (bad) grains.push_back(static_cast<int>(i));
    }
    what << "grain id " << name(grains.front())
         << " has a position, velocity or spin that is NaN or infinite";
    throw_blow_up(BlowUpCause::non_finite, what.str(), grains, s);
  }
  if (deep_pair) {
    const int slot = h.worst_overlap.loc;
    int owner = 0, partner = 0;
    Kokkos::deep_copy(owner, Kokkos::subview(list_.owners, slot));
    Kokkos::deep_copy(partner, Kokkos::subview(list_.partners, slot));
    grains = {owner, partner};
    what << "grains " << s.id[owner] << " and " << name(partner) << " overlap by "
         << h.worst_overlap.val
         << " of the smaller radius (stability.max_overlap = " << stability_.max_overlap << ")";
    throw_blow_up(BlowUpCause::overlap, what.str(), grains, s);
  }
  if (deep_wall) {
    grains = {h.worst_wall.loc};
    what << "grain " << name(grains[0]) << " is " << h.worst_wall.val
         << " of its radius into a wall (stability.max_overlap = " << stability_.max_overlap << ")";
    throw_blow_up(BlowUpCause::overlap, what.str(), grains, s);
  }
  std::vector<std::pair<double, int>> speed;
  for (size_t i = 0; i < s.id.size(); ++i)
    speed.push_back({-(s.velocity[i][0] * s.velocity[i][0] + s.velocity[i][1] * s.velocity[i][1] +
                       s.velocity[i][2] * s.velocity[i][2]),
                     static_cast<int>(i)});
  std::partial_sort(speed.begin(), speed.begin() + std::min<size_t>(5, speed.size()), speed.end());
  for (size_t k = 0; k < std::min<size_t>(5, speed.size()); ++k) grains.push_back(speed[k].second);
  what << "the kinetic energy jumped to " << h.kinetic << " J from " << reference
       << " J (kinetic + elastic) at the last check " << stability_.check_every
       << " steps ago (stability.energy_jump = " << stability_.energy_jump << "); fastest grain id "
       << name(grains.front());
  throw_blow_up(BlowUpCause::energy_jump, what.str(), grains, s);
}

void Engine::report_and_clear_deep_contact() {
  if (replica_count() == 1) report_deep_contact();
  try {
    report_deep_contact();
  } catch (const BlowUpError& e) {
    if (!rep_[e.replica].failed) fail_replica(e);
  }
  // Ordered on exec_ before the next pass that may raise it again.
  Kokkos::deep_copy(exec_, deep_.seen, DeepContactWatch::none);
}

void Engine::report_flagged_deep_contact() {
  if (deep_.seen.data() == nullptr) return;
  unsigned long long seen = 0;
  Kokkos::deep_copy(seen, deep_.seen);  // blocking: after the passes that may raise it
  if (seen != DeepContactWatch::none) report_and_clear_deep_contact();
}

void Engine::check_new_grains(const std::vector<GrainSpec>& grains) const {
  const Vec3 lo = domain_min_, hi = domain_max_;
  for (const GrainSpec& g : grains) {
    if (!(g.diameter > 0))
      throw std::invalid_argument("grain " + std::to_string(g.id) + " of diameter " +
                                  std::to_string(g.diameter) + " m: must be > 0");
    check_diameter(g);
    for (int a = 0; a < 3; ++a) {
      const double x = g.position[a];
      const double l = a == 0 ? lo.x : (a == 1 ? lo.y : lo.z);
      const double h = a == 0 ? hi.x : (a == 1 ? hi.y : hi.z);
      if (!std::isfinite(x) || !std::isfinite(g.velocity[a]) ||
          !std::isfinite(g.angular_velocity[a]) || (!grid_.periodic[a] && (x < l || x > h))) {
        std::ostringstream m;
        m << "grain " << g.id << " to be added at " << axis_name(a) << " = " << x << " m (velocity "
          << g.velocity[a] << " m/s, spin " << g.angular_velocity[a]
          << " rad/s): needs a finite state inside the domain, " << axis_name(a) << " in [" << l
          << ", " << h << "] m";
        throw std::invalid_argument(m.str());
      }
    }
  }
}

void Engine::report_deep_contact() {
  unsigned long long seen = 0;
  Kokkos::deep_copy(seen, deep_.seen);
  const GrainSnapshot s = snapshot();
  std::ostringstream what;
  if (seen == DeepContactWatch::none) {
    // No force pass saw a deep contact: the drift's displacement is not finite by itself, a
    // state that is NaN or infinite or a speed whose square overflows the device scalar.
    // Grains of replicas frozen earlier keep the state they blew up with: not this one.
    std::vector<int> grains;
    int fastest = -1;
    double fastest_v2 = -1;
    for (size_t k = 0; k < s.id.size(); ++k) {
      if (rep_[s.replica[k]].failed) continue;
      real v2 = 0;
      bool bad = false;
      for (int a = 0; a < 3; ++a) {
        v2 += static_cast<real>(s.velocity[k][a]) * static_cast<real>(s.velocity[k][a]);
        bad = bad || !std::isfinite(s.position[k][a]) || !std::isfinite(s.angular_velocity[k][a]);
      }
      if ((bad || !std::isfinite(static_cast<double>(v2))) && grains.size() < 5)
        grains.push_back(static_cast<int>(k));
      if (!(static_cast<double>(v2) <= fastest_v2)) {
        fastest_v2 = static_cast<double>(v2);
        fastest = static_cast<int>(k);
      }
    }
    // Should none show it on the host (rounded otherwise), the fastest grain is the one.
    if (grains.empty() && fastest >= 0) grains.push_back(fastest);
    if (grains.empty())
      throw std::logic_error(
          "the drift watch saw a displacement that is not finite with no active grain");
    const int k = grains.front();
    what << "grain id " << s.id[k] << replica_label(s.replica[k]) << " has a displacement per "
         << "step that is not finite (velocity " << s.velocity[k][0] << ", " << s.velocity[k][1]
         << ", " << s.velocity[k][2] << " m/s)";
    throw_blow_up(BlowUpCause::non_finite, what.str(), grains, s);
  }
  const int i = static_cast<int>(seen >> 32);
  const unsigned long long j = seen & 0xffffffffull;
  std::vector<int> grains = {i};
  if (j == 0xffffffffull) {
    what << "grain " << s.id[i] << replica_label(s.replica[i]) << " went deeper than "
         << stability_.max_overlap << " of its radius into a wall";
  } else {
    grains.push_back(static_cast<int>(j));
    what << "grains " << s.id[i] << " and " << s.id[j] << replica_label(s.replica[i])
         << " overlapped by more than " << stability_.max_overlap << " of the smaller radius";
  }
  what << " since the last check (stability.max_overlap)";
  throw_blow_up(BlowUpCause::overlap, what.str(), grains, s);
}

void Engine::throw_blow_up(BlowUpCause cause, const std::string& what,
                           const std::vector<int>& grains, const GrainSnapshot& s) const {
  const int r = grains.empty() ? 0 : s.replica[grains.front()];
  double r_min = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < s.radius.size(); ++i)
    if (s.replica[i] == r) r_min = std::min(r_min, s.radius[i]);
  const double dt = rep_[r].physics.dt;
  const double rayleigh = rayleigh_time(r_min, rep_[r].grain_material);
  std::ostringstream msg;
  msg << std::setprecision(3) << "numerical blow-up at step " << step_count(r)
      << " (t = " << time(r) << " s): " << what << ". Likely cause: the time step " << dt << " s ("
      << dt / rayleigh
      << " x the Rayleigh time) is too large for these grains and impacts. Fix: a smaller "
         "[run] timestep (try half), or timestep = \"auto\"";
  std::vector<ParticleId> ids;
  for (int g : grains) ids.push_back(s.id[g]);
  BlowUpError e(msg.str(), cause, step_count(r), time(r), ids);
  e.replica = r;
  throw e;
}

void Engine::relocate(int r, const std::vector<GrainMove>& moves) {
  const auto [b, e] = block(r);
  refuse_if_failed(r, "move grains of");
  if (moves.empty()) return;
  look_soon();
  const int k = static_cast<int>(moves.size());
  GrainRows& m = relocation_rows_;
  m.reserve(k);
  // The staged rows may still feed an earlier move's copy.
  exec_.fence("silodem::Engine::relocate");
  for (int q = 0; q < k; ++q) {
    m.ids_staged(q) = moves[q].id;
    for (int a = 0; a < 3; ++a) {
      m.state_staged(q, a) = moves[q].position[a];
      m.state_staged(q, 3 + a) = moves[q].velocity[a];
    }
  }
  const auto rows = Kokkos::make_pair(0, k);
  Kokkos::deep_copy(exec_, Kokkos::subview(m.ids, rows), Kokkos::subview(m.ids_staged, rows));
  Kokkos::deep_copy(exec_, Kokkos::subview(m.state, rows, Kokkos::ALL),
                    Kokkos::subview(m.state_staged, rows, Kokkos::ALL));
  move_grains(exec_, p_, b, e, m.ids, m.state, k);
  // A jump beyond the skin rebuilds the list at the next step before any force is computed:
  // through the displacement check, or, on a fixed interval, through this flag.
  rep_[r].rebuild_pending = rebuild_every_ > 0;
  reset_energy_reference();
}

double Engine::kinetic_energy() const {
  return kinetic_energy_of(exec_, p_, 0, p_.count, nullptr);
}

double Engine::kinetic_energy(int r) const {
  const auto [b, e] = block(r);
  return kinetic_energy_of(exec_, p_, b, e, nullptr);
}

double Engine::kinetic_energy_in(int r, const PerturbationSpec& region) const {
  const auto [b, e] = block(r);
  const PerturbationRegion q = PerturbationRegion::from(region);
  return kinetic_energy_of(exec_, p_, b, e, &q);
}

GrainSnapshot Engine::snapshot() const {
  if (replica_count() == 1) return snapshot(0);
  GrainSnapshot all;
  for (int r = 0; r < replica_count(); ++r) {
    GrainSnapshot s = snapshot(r);
    auto append = [](auto& to, const auto& from) { to.insert(to.end(), from.begin(), from.end()); };
    append(all.id, s.id);
    append(all.radius, s.radius);
    append(all.position, s.position);
    append(all.velocity, s.velocity);
    append(all.angular_velocity, s.angular_velocity);
    append(all.force, s.force);
    append(all.torque, s.torque);
    append(all.replica, s.replica);
  }
  all.time = time(0);
  all.step = steps_;
  return all;
}

GrainSnapshot Engine::snapshot(int r) const {
  exec_.fence("silodem::Engine::snapshot");
  const int b = block(r).first, e = block(r).second;
  GrainSnapshot s;
  s.time = time(r);
  s.step = step_count(r);
  const int n = e - b;
  // One replica's block, staged contiguously on the device, so that a replica's snapshot
  // moves its own grains only.
  Particles src = p_;
  if (replica_count() > 1) {
    if (static_cast<int>(snapshot_stage_.position.extent(0)) < n)
      snapshot_stage_ = Particles("silodem::snapshot::", n + n / 2 + 64, 1);
    src = snapshot_stage_;
    const Particles all = p_;
    Kokkos::parallel_for(
        "silodem::snapshot_block", Range(exec_, 0, n), KOKKOS_LAMBDA(const int i) {
          for (int a = 0; a < 3; ++a) {
            src.position(i, a) = all.position(b + i, a);
            src.velocity(i, a) = all.velocity(b + i, a);
            src.angular_velocity(i, a) = all.angular_velocity(b + i, a);
            src.force(i, a) = all.force(b + i, a);
            src.torque(i, a) = all.torque(b + i, a);
          }
          src.radius(i) = all.radius(b + i);
          src.id(i) = all.id(b + i);
        });
  }
  auto hx = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.position);
  auto hv = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.velocity);
  auto hw = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.angular_velocity);
  auto hf = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.force);
  auto ht = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.torque);
  auto hr = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.radius);
  auto hid = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), src.id);
  s.id.resize(n);
  s.radius.resize(n);
  s.position.resize(n);
  s.velocity.resize(n);
  s.angular_velocity.resize(n);
  s.force.resize(n);
  s.torque.resize(n);
  s.replica.assign(n, r);
  for (int i = 0; i < n; ++i) {
    s.id[i] = hid(i);
    s.radius[i] = hr(i);
    for (int a = 0; a < 3; ++a) {
      s.position[i][a] = hx(i, a);
      s.velocity[i][a] = hv(i, a);
      s.angular_velocity[i][a] = hw(i, a);
      s.force[i][a] = hf(i, a);
      s.torque[i][a] = ht(i, a);
    }
  }
  return s;
}

GrainKinematics Engine::motion(int r) const {
  // Not a structured binding: the lambda below captures b (C++17 forbids that; clang refuses).
  const Kokkos::pair<int, int> range = block(r);
  const int b = range.first;
  const int n = range.second - b;
  GrainRows& staged = motion_rows_;
  staged.reserve(n);
  const Particles all = p_;
  const auto ids = staged.ids;
  const auto st = staged.state;
  Kokkos::parallel_for(
      "silodem::motion_block", Range(exec_, 0, n), KOKKOS_LAMBDA(const int i) {
        ids(i) = all.id(b + i);
        for (int a = 0; a < 3; ++a) {
          st(i, a) = all.position(b + i, a);
          st(i, 3 + a) = all.velocity(b + i, a);
        }
      });
  const auto rows = Kokkos::make_pair(0, n);
  Kokkos::deep_copy(Kokkos::subview(staged.ids_staged, rows), Kokkos::subview(ids, rows));
  Kokkos::deep_copy(Kokkos::subview(staged.state_staged, rows, Kokkos::ALL),
                    Kokkos::subview(st, rows, Kokkos::ALL));
  GrainKinematics m;
  m.time = time(r);
  m.id.resize(n);
  m.position.resize(n);
  m.velocity.resize(n);
  for (int i = 0; i < n; ++i) {
    m.id[i] = staged.ids_staged(i);
    for (int a = 0; a < 3; ++a) {
      m.position[i][a] = staged.state_staged(i, a);
      m.velocity[i][a] = staged.state_staged(i, 3 + a);
    }
  }
  return m;
}

std::vector<ContactRecord> Engine::contacts() const {
  std::vector<ContactRecord> out;
  for (int r = 0; r < replica_count(); ++r) {
    std::vector<ContactRecord> c = contacts(r);
    out.insert(out.end(), c.begin(), c.end());
  }
  return out;
}

std::vector<ContactRecord> Engine::contacts(int r) const {
  exec_.fence("silodem::Engine::contacts");
  const int b = block(r).first;
  // Diagnostic path: copy to the host and evaluate there with the same device-callable law
  // (dt = 0, so no spring moves). Not used in the time loop.
  const GrainSnapshot s = snapshot(r);
  auto off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.offsets);
  auto part = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.partners);
  decltype(Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(),
                                               list_.tangential_spring)) spring;
  if (pair_friction_ && list_.tangential_spring.extent(0) > 0)
    spring = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.tangential_spring);
  auto wspring = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.wall_spring);
  auto him = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_mass);
  std::vector<ContactRecord> out;
  const HertzMindlin<true> pair_law(rep_[r].pair_constants), wall_law(rep_[r].wall_constants);
  const int n = static_cast<int>(s.id.size());
  auto record = [&](ContactRecord& c, const ContactForce& cf, real overlap, Vec3 nrm, Vec3 sp) {
    c.overlap = overlap;
    c.normal = to_array(nrm);
    c.normal_force = to_array(cf.normal);
    c.tangential_force = to_array(cf.tangential);
    c.tangential_spring = to_array(sp);
    out.push_back(c);
  };
  // i and j index the replica's block; b + i the engine's arrays.
  for (int i = 0; i < n; ++i) {
    const Vec3 xi = to_vec(s.position[i]), vi = to_vec(s.velocity[i]),
               wi = to_vec(s.angular_velocity[i]);
    for (int k = off(b + i); k < off(b + i + 1); ++k) {
      const int j = part(k) - b;
      PairContact pc;
      if (!pair_contact<true>(box_, xi, to_vec(s.position[j]), s.radius[i], s.radius[j], vi,
                              to_vec(s.velocity[j]), wi, to_vec(s.angular_velocity[j]), pc))
        continue;
      Vec3 sp{0, 0, 0};
      if (spring.extent(0) > 0) sp = {spring(k, 0), spring(k, 1), spring(k, 2)};
      Vec3 sp_eval = sp;
      const real r_eff = s.radius[i] * s.radius[j] / (s.radius[i] + s.radius[j]);
      const real m_eff = 1.0 / (him(b + i) + him(b + j));
      ContactForce cf = pair_law(pc.overlap, pc.n, pc.v_rel, r_eff, m_eff, sp_eval, 0.0);
      if (!pair_friction_) cf.tangential = {0, 0, 0};
      ContactRecord c;
      c.id_a = s.id[i];
      c.id_b = s.id[j];
      c.r_eff = r_eff;
      record(c, cf, pc.overlap, pc.n, sp);
    }
  }
  // Walls, on the host with copies of the wall geometry.
  auto planes = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), walls_.planes);
  auto rects = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), walls_.rectangles);
  auto cyls = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), walls_.cylinders);
  auto floors = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), walls_.floors);
  for (int i = 0; i < n; ++i) {
    const Vec3 x = to_vec(s.position[i]), v = to_vec(s.velocity[i]),
               om = to_vec(s.angular_velocity[i]);
    const real rad = s.radius[i];
    int feature = 0, wall = 0;
    auto one = [&](const WallProximity& w) {
      WallContact wc;
      if (wall_contact(w, rad, v, om, wc)) {
        Vec3 sp{wspring(b + i, feature, 0), wspring(b + i, feature, 1), wspring(b + i, feature, 2)};
        Vec3 sp_eval = sp;
        ContactForce cf = wall_law(wc.overlap, wc.n, wc.v_rel, rad, 1.0 / him(b + i), sp_eval, 0.0);
        if (!wall_friction_) cf.tangential = {0, 0, 0};
        ContactRecord c;
        c.id_a = s.id[i];
        c.id_b = -1;
        c.r_eff = rad;
        c.wall = wall_scene_index_[wall];
        c.feature = feature;
        record(c, cf, wc.overlap, wc.n, sp);
      }
      ++feature;
    };
    // `wall` counts in the type grouping of WallSet; wall_scene_index_ maps it back.
    for (int k = 0; k < walls_.n_planes; ++k, ++wall)
      one(planes(r * walls_.n_planes + k).proximity(x));
    for (int k = 0; k < walls_.n_rectangles; ++k, ++wall)
      one(rects(r * walls_.n_rectangles + k).proximity(x));
    for (int k = 0; k < walls_.n_cylinders; ++k, ++wall)
      one(cyls(r * walls_.n_cylinders + k).proximity(x));
    for (int k = 0; k < walls_.n_floors; ++k, ++wall) {
      const FloorWithHoleWall& fl = floors(r * walls_.n_floors + k);
      const int nf = fl.feature_count();
      for (int q = 0; q < 2; ++q) {
        if (q < nf)
          one(fl.proximity(x, q));
        else
          ++feature;
      }
    }
  }
  return out;
}

EnergyReport Engine::energy() const {
  if (replica_count() != 1)
    throw std::logic_error("Engine::energy() is for a single system, not an ensemble");
  EnergyReport e;
  const GrainSnapshot s = snapshot();
  auto him = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_mass);
  auto hii = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_inertia);
  const Vec3 g = rep_[0].physics.gravity;
  for (size_t i = 0; i < s.id.size(); ++i) {
    const Vec3 v = to_vec(s.velocity[i]), w = to_vec(s.angular_velocity[i]);
    e.translational += 0.5 * norm2(v) / him(i);
    e.rotational += 0.5 * norm2(w) / hii(i);
    e.gravitational -= dot(g, to_vec(s.position[i])) / him(i);
  }
  const HertzMindlin<true> pl(rep_[0].pair_constants), wl(rep_[0].wall_constants);
  for (const ContactRecord& c : contacts())
    e.elastic += (c.id_b >= 0 ? pl : wl).normal_energy(c.overlap, c.r_eff);
  return e;
}

Vec3d Engine::momentum() const {
  const Particles p = p_;
  Vec3d total{0, 0, 0};
  for (int a = 0; a < 3; ++a) {
    real sum = 0;
    Kokkos::parallel_reduce(
        "silodem::momentum", Range(exec_, 0, p.count),
        KOKKOS_LAMBDA(const int i, real& acc) { acc += p.velocity(i, a) / p.inv_mass(i); }, sum);
    total[a] = sum;
  }
  return total;
}

}  // namespace silodem
