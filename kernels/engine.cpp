#include "engine.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <type_traits>
#include <unordered_map>

#include "integrator.hpp"

namespace silodem {

namespace {

constexpr double kPi = 3.14159265358979323846;

Vec3 to_vec(const Vec3d& a) { return {a[0], a[1], a[2]}; }
Vec3d to_array(Vec3 a) { return {a.x, a.y, a.z}; }
Vec3 unit(const Vec3d& a, const std::string& what) {
  const Vec3 v = to_vec(a);
  const double n = norm(v);
  if (!(n > 0) || !std::isfinite(n)) throw std::invalid_argument(what + " must be a non-zero vector");
  return (1.0 / n) * v;
}
double beta_of(double e) {
  const double l = std::log(e);
  return l / std::sqrt(l * l + kPi * kPi);
}
const char* axis_name(int a) { return a == 0 ? "x" : (a == 1 ? "y" : "z"); }

// Device loops used by the Engine's private members live here as free functions: CUDA
// forbids extended lambdas inside private member functions and constructors.

// Grains outside the non-periodic bounds, or with a NaN coordinate.
int count_outside(const ExecSpace& exec, const Particles& p, Vec3 lo, Vec3 hi, const CellGrid& g) {
  int outside = 0;
  Kokkos::parallel_reduce(
      "silodem::check_domain", Kokkos::RangePolicy<ExecSpace>(exec, 0, p.count),
      KOKKOS_LAMBDA(const int i, int& c) {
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

// Largest overlap of any listed pair, as a fraction of the smaller diameter.
real max_relative_overlap(const ExecSpace& exec, const Particles& p, const NeighborList& l,
                          const PeriodicBox& box) {
  real worst = 0;
  Kokkos::parallel_reduce(
      "silodem::check_initial_overlaps", Kokkos::RangePolicy<ExecSpace>(exec, 0, p.count),
      KOKKOS_LAMBDA(const int i, real& w) {
        for (int s = l.offsets(i); s < l.offsets(i + 1); ++s) {
          const int j = l.partners(s);
          const Vec3 d = box.minimum_image(load(p.position, i) - load(p.position, j));
          const real ri = p.radius(i), rj = p.radius(j);
          const real rel = (ri + rj - norm(d)) / (2.0 * (ri < rj ? ri : rj));
          if (rel > w) w = rel;
        }
      },
      Kokkos::Max<real>(worst));
  return worst;
}

}  // namespace

ContactConstants grain_grain_constants(const Material& g) {
  ContactConstants c;
  const double nu = g.poisson_ratio, E = g.youngs_modulus;
  c.e_star = 1.0 / (2.0 * (1 - nu * nu) / E);
  c.g_star = 1.0 / (2.0 * 2.0 * (2 - nu) * (1 + nu) / E);
  c.beta = beta_of(g.restitution);
  c.friction = g.friction;
  return c;
}

ContactConstants grain_wall_constants(const Material& g, const Material& w) {
  ContactConstants c;
  const double n1 = g.poisson_ratio, E1 = g.youngs_modulus;
  const double n2 = w.poisson_ratio, E2 = w.youngs_modulus;
  c.e_star = 1.0 / ((1 - n1 * n1) / E1 + (1 - n2 * n2) / E2);
  c.g_star = 1.0 / (2 * (2 - n1) * (1 + n1) / E1 + 2 * (2 - n2) * (1 + n2) / E2);
  c.beta = beta_of(w.restitution);
  c.friction = w.friction;
  return c;
}

Engine::Engine(const SystemSpec& spec, const ExecSpace& exec) : exec_(exec) {
  if (!(spec.timestep > 0)) throw std::invalid_argument("timestep must be > 0");
  if (!(spec.skin >= 0)) throw std::invalid_argument("skin must be >= 0");
  dt_ = spec.timestep;
  skin_ = spec.skin;
  gravity_ = to_vec(spec.gravity);
  domain_min_ = to_vec(spec.domain.min);
  domain_max_ = to_vec(spec.domain.max);
  pair_constants_ = grain_grain_constants(spec.grain_material);
  wall_constants_ = grain_wall_constants(spec.grain_material, spec.wall_material);
  pair_law_ = HertzMindlin<true>(pair_constants_);
  wall_law_ = HertzMindlin<true>(wall_constants_);
  pair_friction_ = spec.grain_material.friction > 0;
  wall_friction_ = spec.wall_material.friction > 0;

  build_walls(spec);
  const int n = static_cast<int>(spec.grains.size());
  const int nf = walls_.feature_count();
  p_ = Particles("silodem::grains::", n, nf);
  scratch_ = Particles("silodem::grains_sorted::", n, nf);
  list_.with_springs = old_list_.with_springs = pair_friction_;

  auto hx = Kokkos::create_mirror_view(p_.position);
  auto hv = Kokkos::create_mirror_view(p_.velocity);
  auto hw = Kokkos::create_mirror_view(p_.angular_velocity);
  auto hr = Kokkos::create_mirror_view(p_.radius);
  auto him = Kokkos::create_mirror_view(p_.inv_mass);
  auto hii = Kokkos::create_mirror_view(p_.inv_inertia);
  auto hid = Kokkos::create_mirror_view(p_.id);
  const double rho = spec.grain_material.density;
  for (int i = 0; i < n; ++i) {
    const GrainSpec& g = spec.grains[i];
    const double r = 0.5 * g.diameter;
    const double m = rho * 4.0 / 3.0 * kPi * r * r * r;
    for (int a = 0; a < 3; ++a) {
      hx(i, a) = g.position[a];
      hv(i, a) = g.velocity[a];
      hw(i, a) = g.angular_velocity[a];
    }
    hr(i) = r;
    him(i) = 1.0 / m;
    hii(i) = 1.0 / (0.4 * m * r * r);
    hid(i) = g.id;
  }
  Kokkos::deep_copy(exec_, p_.position, hx);
  Kokkos::deep_copy(exec_, p_.velocity, hv);
  Kokkos::deep_copy(exec_, p_.angular_velocity, hw);
  Kokkos::deep_copy(exec_, p_.radius, hr);
  Kokkos::deep_copy(exec_, p_.inv_mass, him);
  Kokkos::deep_copy(exec_, p_.inv_inertia, hii);
  Kokkos::deep_copy(exec_, p_.id, hid);
  setup_grid(spec);

  rebuild();
  rebuilds_ = 0;
  check_initial_overlaps(spec.overlap_tolerance);
  // Forces at t = 0, without advancing the springs.
  compute_forces(0.0, 0.0);
  exec_.fence("silodem::Engine::Engine");
}

void Engine::build_walls(const SystemSpec& spec) {
  std::vector<PlaneWall> planes;
  std::vector<RectangleWall> rects;
  std::vector<CylinderWall> cyls;
  std::vector<FloorWithHoleWall> floors;
  std::vector<int> order[4];
  for (size_t idx = 0; idx < spec.walls.size(); ++idx) {
    const WallSpec& w = spec.walls[idx];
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
        rects.push_back({to_vec(w.point), u, cross(n, u), w.half_u, w.half_v});
        break;
      }
      case WallType::cylinder:
        cyls.push_back({to_vec(w.point), unit(w.axis, w.name + ".axis"), w.radius});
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
        f.kind = w.hole == HoleShape::circle ? FloorWithHoleWall::circle : FloorWithHoleWall::slot;
        f.open = w.open ? 1 : 0;
        floors.push_back(f);
        break;
      }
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
  walls_.n_planes = static_cast<int>(planes.size());
  walls_.n_rectangles = static_cast<int>(rects.size());
  walls_.n_cylinders = static_cast<int>(cyls.size());
  walls_.n_floors = static_cast<int>(floors.size());
  wall_scene_index_.clear();
  for (const auto& o : order) wall_scene_index_.insert(wall_scene_index_.end(), o.begin(), o.end());
}

void Engine::setup_grid(const SystemSpec& spec) {
  double r_max = 0;
  for (const GrainSpec& g : spec.grains) r_max = std::max(r_max, 0.5 * g.diameter);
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
      m << "a periodic domain needs a length of at least 3 neighbour cutoffs along "
        << axis_name(a) << ": " << len[a] << " m < 3 x (largest diameter + skin) = " << 3 * cutoff
        << " m";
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
  grid_.inv_cell = {dims[0] / len[0], dims[1] / len[1], dims[2] / len[2]};
  periodic_ = false;
  for (int a = 0; a < 3; ++a) {
    const double l = grid_.periodic[a] ? len[a] : 0.0;
    (a == 0 ? box_.length.x : a == 1 ? box_.length.y : box_.length.z) = l;
    (a == 0 ? box_.half_length.x : a == 1 ? box_.half_length.y : box_.half_length.z) =
        l > 0 ? 0.5 * l : Kokkos::Experimental::infinity_v<real>;
    periodic_ = periodic_ || grid_.periodic[a];
  }
}

void Engine::check_domain() const {
  const Vec3 lo = domain_min_, hi = domain_max_;
  const CellGrid g = grid_;
  const int outside = count_outside(exec_, p_, lo, hi, g);
  if (outside == 0) return;
  const GrainSnapshot s = snapshot();
  for (size_t i = 0; i < s.id.size(); ++i) {
    for (int a = 0; a < 3; ++a) {
      const double x = s.position[i][a];
      const double l = a == 0 ? lo.x : (a == 1 ? lo.y : lo.z);
      const double h = a == 0 ? hi.x : (a == 1 ? hi.y : hi.z);
      if (std::isnan(x) || (!g.periodic[a] && (x < l || x > h))) {
        std::ostringstream m;
        m << outside << " grain(s) outside the domain at t = " << time_ << " s (step " << steps_
          << "); first: grain id " << s.id[i] << " at " << axis_name(a) << " = " << x
          << " m, domain " << axis_name(a) << " in [" << l << ", " << h
          << "] m. Enlarge domain.min/domain.max, make the axis periodic, or close the "
             "domain with walls";
        throw SimulationError(m.str());
      }
    }
  }
}

void Engine::check_initial_overlaps(double tolerance) const {
  const real worst = max_relative_overlap(exec_, p_, list_, box_);
  if (worst <= tolerance) return;
  const GrainSnapshot s = snapshot();
  std::unordered_map<std::int64_t, double> radius_of;
  for (size_t i = 0; i < s.id.size(); ++i) radius_of[s.id[i]] = s.radius[i];
  for (const ContactRecord& c : contacts()) {
    if (c.id_b < 0) continue;
    const double d_min = 2 * std::min(radius_of[c.id_a], radius_of[c.id_b]);
    if (c.overlap / d_min > tolerance * (1 - 1e-12)) {
      std::ostringstream m;
      m << "initial grains " << c.id_a << " and " << c.id_b << " overlap by " << c.overlap
        << " m = " << c.overlap / d_min << " of the smaller diameter; at most " << tolerance
        << " is accepted (run.initial_overlap_tolerance)";
      throw std::invalid_argument(m.str());
    }
  }
  throw std::invalid_argument("initial grains overlap by " + std::to_string(worst) +
                              " of a diameter, over run.initial_overlap_tolerance");
}

void Engine::rebuild() {
  // Wrap periodic coordinates; lists and the skin criterion restart from here.
  {
    const Particles p = p_;
    const Vec3 lo = domain_min_;
    const PeriodicBox box = box_;
    Kokkos::parallel_for(
        "silodem::wrap_periodic", Kokkos::RangePolicy<ExecSpace>(exec_, 0, p.count),
        KOKKOS_LAMBDA(const int i) {
          Vec3 x = load(p.position, i);
          if (box.length.x > 0) x.x -= box.length.x * Kokkos::floor((x.x - lo.x) / box.length.x);
          if (box.length.y > 0) x.y -= box.length.y * Kokkos::floor((x.y - lo.y) / box.length.y);
          if (box.length.z > 0) x.z -= box.length.z * Kokkos::floor((x.z - lo.z) / box.length.z);
          store(p.position, i, x);
        });
  }
  check_domain();
  bins_.bin(exec_, grid_, p_);
  permute_into(exec_, p_, scratch_, bins_.perm);
  std::swap(p_, scratch_);
  std::swap(list_, old_list_);
  list_.build(exec_, grid_, box_, p_, bins_.cell_start, skin_);
  pair_buffers_.reserve(list_.capacity(), pair_friction_);
  // old_list_ indexes the grains as they were before the sort, i.e. scratch_.
  list_.transfer_springs(exec_, old_list_, scratch_, p_, bins_.perm);
  Kokkos::deep_copy(exec_, p_.position_at_build, p_.position);
  ++rebuilds_;
}

void Engine::shift_cell_grid(const Vec3d& offset) {
  grid_.origin += to_vec(offset);
}

template <bool F, bool P>
void Engine::launch_pairs(real spring_dt) {
  PairForces<F, P> k{p_, list_, pair_buffers_, HertzMindlin<F>(pair_constants_), box_, spring_dt};
  Kokkos::parallel_for("silodem::pair_forces", Kokkos::RangePolicy<ExecSpace>(exec_, 0, list_.pairs),
                       k);
}

template <bool PF, bool WF>
void Engine::launch_gather(real spring_dt, real half_dt) {
  GatherAndKick<PF, WF> k{p_,
                          list_,
                          pair_buffers_,
                          WallContacts<WF>{p_, walls_, HertzMindlin<WF>(wall_constants_), spring_dt},
                          gravity_,
                          half_dt};
  Kokkos::parallel_for("silodem::gather_walls_kick",
                       Kokkos::RangePolicy<ExecSpace>(exec_, 0, p_.count), k);
}

void Engine::compute_forces(real spring_dt, real half_dt) {
  if (pair_friction_) {
    if (periodic_) launch_pairs<true, true>(spring_dt);
    else launch_pairs<true, false>(spring_dt);
  } else {
    if (periodic_) launch_pairs<false, true>(spring_dt);
    else launch_pairs<false, false>(spring_dt);
  }
  if (pair_friction_) {
    if (wall_friction_) launch_gather<true, true>(spring_dt, half_dt);
    else launch_gather<true, false>(spring_dt, half_dt);
  } else {
    if (wall_friction_) launch_gather<false, true>(spring_dt, half_dt);
    else launch_gather<false, false>(spring_dt, half_dt);
  }
}

void Engine::advance(long steps) {
  const real half_skin2 = 0.25 * skin_ * skin_;
  for (long s = 0; s < steps; ++s) {
    real max_d2 = 0;
    Kokkos::parallel_reduce("silodem::kick_drift",
                            Kokkos::RangePolicy<ExecSpace>(exec_, 0, p_.count),
                            KickDrift{p_, dt_}, Kokkos::Max<real>(max_d2));
    if (max_d2 > half_skin2) rebuild();
    compute_forces(dt_, 0.5 * dt_);
    ++steps_;
    time_ = steps_ * static_cast<double>(dt_);
  }
  exec_.fence("silodem::Engine::advance");
}

GrainSnapshot Engine::snapshot() const {
  exec_.fence("silodem::Engine::snapshot");
  GrainSnapshot s;
  s.time = time_;
  s.step = steps_;
  const int n = p_.count;
  auto hx = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.position);
  auto hv = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.velocity);
  auto hw = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.angular_velocity);
  auto hf = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.force);
  auto ht = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.torque);
  auto hr = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.radius);
  auto hid = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.id);
  s.id.resize(n);
  s.radius.resize(n);
  s.position.resize(n);
  s.velocity.resize(n);
  s.angular_velocity.resize(n);
  s.force.resize(n);
  s.torque.resize(n);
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

std::vector<ContactRecord> Engine::contacts() const {
  exec_.fence("silodem::Engine::contacts");
  // Diagnostic path: copy to the host and evaluate there with the same device-callable law
  // (dt = 0, so no spring moves). Not used in the time loop.
  const GrainSnapshot s = snapshot();
  auto off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.offsets);
  auto part = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.partners);
  decltype(Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.tangential_spring)) spring;
  if (pair_friction_ && list_.tangential_spring.extent(0) > 0)
    spring = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), list_.tangential_spring);
  auto wspring = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.wall_spring);
  auto him = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_mass);
  std::vector<ContactRecord> out;
  const HertzMindlin<true> pair_law(pair_constants_), wall_law(wall_constants_);
  const int n = p_.count;
  auto record = [&](ContactRecord& c, const ContactForce& cf, real overlap, Vec3 nrm, Vec3 sp) {
    c.overlap = overlap;
    c.normal = to_array(nrm);
    c.normal_force = to_array(cf.normal);
    c.tangential_force = to_array(cf.tangential);
    c.tangential_spring = to_array(sp);
    out.push_back(c);
  };
  for (int i = 0; i < n; ++i) {
    const Vec3 xi = to_vec(s.position[i]), vi = to_vec(s.velocity[i]),
               wi = to_vec(s.angular_velocity[i]);
    for (int k = off(i); k < off(i + 1); ++k) {
      const int j = part(k);
      PairContact pc;
      if (!pair_contact<true>(box_, xi, to_vec(s.position[j]), s.radius[i], s.radius[j], vi,
                              to_vec(s.velocity[j]), wi, to_vec(s.angular_velocity[j]), pc))
        continue;
      Vec3 sp{0, 0, 0};
      if (spring.extent(0) > 0) sp = {spring(k, 0), spring(k, 1), spring(k, 2)};
      Vec3 sp_eval = sp;
      const real r_eff = s.radius[i] * s.radius[j] / (s.radius[i] + s.radius[j]);
      const real m_eff = 1.0 / (him(i) + him(j));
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
    const real r = s.radius[i];
    int feature = 0, wall = 0;
    auto one = [&](const WallProximity& w) {
      WallContact wc;
      if (wall_contact(w, r, v, om, wc)) {
        Vec3 sp{wspring(i, feature, 0), wspring(i, feature, 1), wspring(i, feature, 2)};
        Vec3 sp_eval = sp;
        ContactForce cf = wall_law(wc.overlap, wc.n, wc.v_rel, r, 1.0 / him(i), sp_eval, 0.0);
        if (!wall_friction_) cf.tangential = {0, 0, 0};
        ContactRecord c;
        c.id_a = s.id[i];
        c.id_b = -1;
        c.r_eff = r;
        c.wall = wall_scene_index_[wall];
        c.feature = feature;
        record(c, cf, wc.overlap, wc.n, sp);
      }
      ++feature;
    };
    // `wall` counts in the type grouping of WallSet; wall_scene_index_ maps it back.
    for (int k = 0; k < walls_.n_planes; ++k, ++wall) one(planes(k).proximity(x));
    for (int k = 0; k < walls_.n_rectangles; ++k, ++wall) one(rects(k).proximity(x));
    for (int k = 0; k < walls_.n_cylinders; ++k, ++wall) one(cyls(k).proximity(x));
    for (int k = 0; k < walls_.n_floors; ++k, ++wall) {
      const int nf = floors(k).feature_count();
      for (int q = 0; q < 2; ++q) {
        if (q < nf) one(floors(k).proximity(x, q));
        else ++feature;
      }
    }
  }
  return out;
}

EnergyReport Engine::energy() const {
  EnergyReport e;
  const GrainSnapshot s = snapshot();
  auto him = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_mass);
  auto hii = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p_.inv_inertia);
  for (size_t i = 0; i < s.id.size(); ++i) {
    const Vec3 v = to_vec(s.velocity[i]), w = to_vec(s.angular_velocity[i]);
    e.translational += 0.5 * norm2(v) / him(i);
    e.rotational += 0.5 * norm2(w) / hii(i);
    e.gravitational -= dot(gravity_, to_vec(s.position[i])) / him(i);
  }
  const HertzMindlin<true> pl(pair_constants_), wl(wall_constants_);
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
        "silodem::momentum", Kokkos::RangePolicy<ExecSpace>(exec_, 0, p.count),
        KOKKOS_LAMBDA(const int i, real& acc) { acc += p.velocity(i, a) / p.inv_mass(i); }, sum);
    total[a] = sum;
  }
  return total;
}

}  // namespace silodem
