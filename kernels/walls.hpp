// Exact analytic wall geometry. Each feature answers one question: the gap vector from its
// nearest point to a grain centre. Forces are applied in wall_forces.hpp.
#pragma once

#include "types.hpp"

namespace silodem {

// Result of a proximity query: `gap` runs from the nearest wall point to the grain centre;
// for a one-sided wall `distance` is signed (negative behind the wall).
struct WallProximity {
  Vec3 normal;    // unit, from the wall towards the grain
  real distance;  // centre-to-surface distance along normal
};

// Infinite plane; grains live on the side `normal` points to (a half-space: a centre behind
// the plane still feels it, which keeps a fast grain from tunnelling).
struct PlaneWall {
  Vec3 point;
  Vec3 normal;
  KOKKOS_FORCEINLINE_FUNCTION WallProximity proximity(Vec3 x) const {
    return {normal, dot(x - point, normal)};
  }
  KOKKOS_FORCEINLINE_FUNCTION bool may_touch(Vec3 x, real r) const {
    return dot(x - point, normal) < r;
  }
};

// Finite flat rectangle (thin plate, two-sided): centre, unit in-plane axes u and v with
// half-lengths. The nearest point includes edges and corners.
struct RectangleWall {
  Vec3 center;
  Vec3 u, v;
  real half_u, half_v;
  KOKKOS_FORCEINLINE_FUNCTION WallProximity proximity(Vec3 x) const {
    const Vec3 d = x - center;
    const real a = Kokkos::clamp(dot(d, u), -half_u, half_u);
    const real b = Kokkos::clamp(dot(d, v), -half_v, half_v);
    const Vec3 gap = d - a * u - b * v;
    const real dist = norm(gap);
    const Vec3 n = dist > 0 ? (1.0 / dist) * gap : Vec3{0, 0, 0};
    return {n, dist};
  }
  // The distance to the plate's plane bounds the distance to the plate from below.
  KOKKOS_FORCEINLINE_FUNCTION bool may_touch(Vec3 x, real r) const {
    return Kokkos::fabs(dot(x - center, cross(u, v))) < r;
  }
};

// Inner surface of an infinite circular cylinder; grains live inside.
struct CylinderWall {
  Vec3 point;
  Vec3 axis;  // unit
  real radius;
  KOKKOS_FORCEINLINE_FUNCTION WallProximity proximity(Vec3 x) const {
    const Vec3 d = x - point;
    const Vec3 rho = d - dot(d, axis) * axis;
    const real r = norm(rho);
    // On the axis every direction is as far from the wall; any unit normal works.
    const Vec3 n = r > 0 ? (-1.0 / r) * rho : Vec3{0, 0, 0};
    return {n, radius - r};
  }
  // Touching means rho > radius - r; squared, so that grains inside cost no square root.
  KOKKOS_FORCEINLINE_FUNCTION bool may_touch(Vec3 x, real r) const {
    const Vec3 d = x - point;
    const real free = radius - r;
    return free <= 0 || norm2(d - dot(d, axis) * axis) > free * free;
  }
};

// A floor plane with an orifice, treated as a thin two-sided plate so that a grain that has
// fallen through never feels the floor from below as a deep overlap. The rim is an edge:
// a grain over the hole touches the nearest point of the rim, never the missing floor.
//   circle: one feature, the plate minus a disc of radius `half_width` around `point`.
//   slot:   two features, the half-plates on either side of a strip of half-width
//           `half_width` around the line through `point` along `slot_axis`.
// A closed orifice is a full plate (feature 0 only), as during filling.
struct FloorWithHoleWall {
  enum Kind : int { circle = 0, slot = 1 };
  Vec3 point;
  Vec3 normal;      // unit, up
  Vec3 slot_axis;   // unit, in-plane, along the slot (slot only)
  Vec3 across;      // unit, in-plane, normal x slot_axis (slot only)
  real half_width;  // hole radius, or half the slot width
  int kind;
  int open;

  KOKKOS_FORCEINLINE_FUNCTION int feature_count() const { return (kind == slot && open) ? 2 : 1; }

  KOKKOS_FORCEINLINE_FUNCTION WallProximity proximity(Vec3 x, int feature) const {
    const Vec3 d = x - point;
    const real h = dot(d, normal);
    Vec3 in_plane = d - h * normal;  // foot of the centre on the plane, relative to point
    if (open) {
      if (kind == circle) {
        const real rho = norm(in_plane);
        if (rho < half_width) {
          // Over the hole: nearest point is on the rim circle, radially outwards.
          // Exactly on the axis the rim is equidistant; take any direction (a grain of
          // d > D there is excluded at scene validation).
          const Vec3 dir = rho > 0 ? (1.0 / rho) * in_plane : any_perpendicular();
          in_plane = half_width * dir;
        }
      } else {
        const real sign = feature == 0 ? -1.0 : 1.0;  // feature 0: side of -across
        const real s = dot(in_plane, across) * sign;
        if (s < half_width) in_plane += (half_width - s) * sign * across;
      }
    }
    const Vec3 gap = d - in_plane;
    const real dist = norm(gap);
    const Vec3 n = dist > 0 ? (1.0 / dist) * gap : normal;
    return {n, dist};
  }

  // The distance to the floor's plane bounds the distance to any of its features from below.
  KOKKOS_FORCEINLINE_FUNCTION bool may_touch(Vec3 x, real r) const {
    return Kokkos::fabs(dot(x - point, normal)) < r;
  }

  KOKKOS_FORCEINLINE_FUNCTION Vec3 any_perpendicular() const {
    const Vec3 t = Kokkos::fabs(normal.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    const Vec3 p = t - dot(t, normal) * normal;
    return (1.0 / norm(p)) * p;
  }
};

}  // namespace silodem
