#include "silo/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace silodem {

namespace {
constexpr double kPi = 3.14159265358979323846;

// Grains near a point, through a coarse hash grid of cell size d.
class Neighbourhood {
 public:
  Neighbourhood(const std::vector<Vec3d>& pts, double cell) : pts_(pts), inv_(1.0 / cell) {
    for (size_t k = 0; k < pts.size(); ++k) cells_[key(pts[k])].push_back(static_cast<int>(k));
  }
  void add(const Vec3d& p) {
    pts_.push_back(p);
    cells_[key(p)].push_back(static_cast<int>(pts_.size() - 1));
  }
  // Is any point closer than `dist` to p? (dist <= cell)
  bool near(const Vec3d& p, double dist) const {
    const long cx = cell(p[0]), cy = cell(p[1]), cz = cell(p[2]);
    for (long a = cx - 1; a <= cx + 1; ++a)
      for (long b = cy - 1; b <= cy + 1; ++b)
        for (long c = cz - 1; c <= cz + 1; ++c) {
          auto it = cells_.find(pack(a, b, c));
          if (it == cells_.end()) continue;
          for (int k : it->second) {
            const double dx = pts_[k][0] - p[0], dy = pts_[k][1] - p[1], dz = pts_[k][2] - p[2];
            if (dx * dx + dy * dy + dz * dz < dist * dist) return true;
          }
        }
    return false;
  }

 private:
  long cell(double x) const { return static_cast<long>(std::floor(x * inv_)); }
  static std::int64_t pack(long a, long b, long c) {
    return ((static_cast<std::int64_t>(a) & 0x1FFFFF) << 42) |
           ((static_cast<std::int64_t>(b) & 0x1FFFFF) << 21) |
           (static_cast<std::int64_t>(c) & 0x1FFFFF);
  }
  std::int64_t key(const Vec3d& p) const { return pack(cell(p[0]), cell(p[1]), cell(p[2])); }
  std::vector<Vec3d> pts_;
  double inv_;
  std::unordered_map<std::int64_t, std::vector<int>> cells_;
};

}  // namespace

bool SiloGeometry::inside(double x, double y) const {
  const double r = radius();
  if (kind == SiloKind::cylindrical) return std::hypot(x, y) <= 0.5 * width - r;
  return std::fabs(x) <= 0.5 * width - r && std::fabs(y) <= 0.5 * thickness - r;
}

double SiloGeometry::cross_section() const {
  return kind == SiloKind::cylindrical ? kPi * 0.25 * width * width : width * thickness;
}

long SiloGeometry::capacity() const {
  const double d = grain_diameter;
  if (kind == SiloKind::quasi2d && thickness < 2.0 * d)
    return static_cast<long>(0.82 * width * height / (kPi * 0.25 * d * d));
  return static_cast<long>(0.64 * cross_section() * height / (kPi * d * d * d / 6.0));
}

SystemSpec silo_system(const SiloGeometry& g, const Material& grain, const Material& wall) {
  SystemSpec s;
  const double d = g.grain_diameter;
  s.grain_material = grain;
  s.wall_material = wall;
  s.gravity = {0, 0, -g.gravity};
  s.max_grain_diameter = d;
  // Below the re-injection plane a grain falls on for up to a check interval: room for it.
  const double z_min = -(g.outlet_depth + 10 * d);
  auto plane = [](const char* name, Vec3d p, Vec3d n) {
    WallSpec w;
    w.type = WallType::plane;
    w.name = name;
    w.point = p;
    w.normal = n;
    return w;
  };
  WallSpec floor;
  floor.type = WallType::floor_with_hole;
  floor.name = "floor";
  floor.point = {0, 0, 0};
  floor.normal = {0, 0, 1};
  floor.hole_diameter = g.orifice_diameter;
  floor.open = false;  // filled closed, opened by the protocol
  if (g.kind == SiloKind::quasi2d) {
    const double hw = 0.5 * g.width, ht = 0.5 * g.thickness;
    s.domain.min = {-hw - d, -ht - d, z_min};
    s.domain.max = {hw + d, ht + d, g.height + d};
    // Side walls are infinite planes: they also guide the jet below the floor.
    s.walls = {
        plane("wall_x_low", {-hw, 0, 0}, {1, 0, 0}), plane("wall_x_high", {hw, 0, 0}, {-1, 0, 0}),
        plane("wall_y_low", {0, -ht, 0}, {0, 1, 0}), plane("wall_y_high", {0, ht, 0}, {0, -1, 0})};
    floor.hole = HoleShape::slot;
    floor.axis_u = {0, 1, 0};
  } else {
    const double R = 0.5 * g.width;
    s.domain.min = {-R - d, -R - d, z_min};
    s.domain.max = {R + d, R + d, g.height + d};
    WallSpec cyl;
    cyl.type = WallType::cylinder;
    cyl.name = "wall";
    cyl.point = {0, 0, 0};
    cyl.axis = {0, 0, 1};
    cyl.radius = R;
    s.walls = {cyl};
    floor.hole = HoleShape::circle;
  }
  s.walls.push_back(floor);
  s.walls.push_back(plane("lid", {0, 0, g.height}, {0, 0, -1}));
  return s;
}

SiloPlanes silo_planes(const SiloGeometry& g) {
  return {-g.detector_depth, -g.outlet_depth};
}

double reinjection_height(const SiloGeometry& g) {
  return g.height - 1.01 * g.radius();
}

std::vector<Vec3d> insertion_spots(const SiloGeometry& g, const std::vector<Vec3d>& existing,
                                   int count, std::mt19937_64& rng) {
  const double d = g.grain_diameter, r = g.radius();
  const double clear = 1.05 * d;  // new grains start clear of everyone
  Neighbourhood hood(existing, clear);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vec3d> out;
  const double z_lo = g.fill_bottom + r, z_hi = g.height - 1.01 * r;
  const double half = g.kind == SiloKind::cylindrical ? 0.5 * g.width : 0.5 * g.width;
  const double half_y = g.kind == SiloKind::cylindrical ? 0.5 * g.width : 0.5 * g.thickness;
  const int tries = 50 * count + 1000;
  for (int t = 0; t < tries && static_cast<int>(out.size()) < count; ++t) {
    const Vec3d p{-half + 2 * half * u(rng), -half_y + 2 * half_y * u(rng),
                  z_lo + (z_hi - z_lo) * u(rng)};
    if (!g.inside(p[0], p[1]) || hood.near(p, clear)) continue;
    hood.add(p);
    out.push_back(p);
  }
  return out;
}

bool reinjection_spot(const SiloGeometry& g, double x, double y, const std::vector<Vec3d>& taken,
                      Vec3d& spot) {
  const double d = g.grain_diameter;
  const double clear = 1.02 * d;
  Neighbourhood hood(taken, clear);
  const double z0 = reinjection_height(g);
  auto try_at = [&](double px, double py, double pz) {
    if (!g.inside(px, py)) return false;
    const Vec3d p{px, py, pz};
    if (hood.near(p, clear)) return false;
    spot = p;
    return true;
  };
  // Clamp the horizontal position into the cross-section first (a grain in the outlet jet
  // can be a little off the silo's footprint).
  double cx = x, cy = y;
  if (g.kind == SiloKind::cylindrical) {
    const double rho = std::hypot(x, y), lim = 0.5 * g.width - 0.51 * d;
    if (rho > lim) cx = x * lim / rho, cy = y * lim / rho;
  } else {
    const double lx = 0.5 * g.width - 0.51 * d, ly = 0.5 * g.thickness - 0.5 * d;
    cx = std::clamp(x, -lx, lx);
    cy = ly > 0 ? std::clamp(y, -ly, ly) : 0.0;
  }
  for (int k = 0; k <= 12; ++k)
    if (try_at(cx, cy, z0 - 0.25 * d * k)) return true;
  for (int ring = 1; ring <= 10; ++ring) {
    const double rho = 0.5 * d * ring;
    const int n = g.kind == SiloKind::quasi2d ? 2 : 6 * ring;
    for (int q = 0; q < n; ++q) {
      const double th = 2 * kPi * q / n;
      const double px = cx + rho * std::cos(th),
                   py = g.kind == SiloKind::quasi2d ? cy : cy + rho * std::sin(th);
      for (int k = 0; k <= 12; ++k)
        if (try_at(px, py, z0 - 0.25 * d * k)) return true;
    }
  }
  return false;
}

}  // namespace silodem
