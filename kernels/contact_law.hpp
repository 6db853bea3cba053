// Hertz normal force with Mindlin tangential spring, damping and Coulomb limit (SPEC §2).
// Device-callable; the loops that apply it live in pair_forces.hpp and wall_forces.hpp.
#pragma once

#include "types.hpp"

namespace silodem {

struct ContactForce {
  Vec3 normal;      // on grain i, along n
  Vec3 tangential;  // on grain i, in the tangent plane
  real fn;          // normal = fn n (damping may make it negative)
};

// Material constants of one interaction class (grain-grain or grain-wall).
struct ContactConstants {
  real e_star = 0;  // effective Young's modulus, 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2
  real g_star = 0;  // effective shear modulus, 1/G* = 2(2-nu1)(1+nu1)/E1 + ...
  real beta = 0;    // ln(e)/sqrt(ln(e)^2 + pi^2), <= 0
  real friction = 0;
};

template <bool Friction>
struct HertzMindlin {
  // Precomputed so that one sqrt serves both damping coefficients:
  // g = -2 sqrt(5/6) beta sqrt(S m*), S = c E* sqrt(R* dn)  =>  g = k_damp sqrt(m* sqrt(R* dn)).
  real e_star;
  real g_star;
  real normal_damping;      // -2 sqrt(5/6) beta sqrt(2 E*)
  real tangential_damping;  // -2 sqrt(5/6) beta sqrt(8 G*)
  real friction;

  HertzMindlin() = default;
  explicit HertzMindlin(const ContactConstants& c)
      : e_star(c.e_star),
        g_star(c.g_star),
        normal_damping(-2.0 * Kokkos::sqrt(5.0 / 6.0) * c.beta * Kokkos::sqrt(2.0 * c.e_star)),
        tangential_damping(-2.0 * Kokkos::sqrt(5.0 / 6.0) * c.beta * Kokkos::sqrt(8.0 * c.g_star)),
        friction(c.friction) {}
  // The same coefficients; the friction terms are simply not evaluated without Friction.
  template <bool Other>
  KOKKOS_FORCEINLINE_FUNCTION explicit HertzMindlin(const HertzMindlin<Other>& o)
      : e_star(o.e_star),
        g_star(o.g_star),
        normal_damping(o.normal_damping),
        tangential_damping(o.tangential_damping),
        friction(o.friction) {}

  // overlap > 0, n the unit normal from the partner (or wall) towards grain i, v_rel the
  // velocity of i's contact point relative to the partner's. The tangential spring is
  // advanced by dt (dt = 0 evaluates forces without advancing time).
  KOKKOS_FORCEINLINE_FUNCTION ContactForce operator()(real overlap, Vec3 n, Vec3 v_rel, real r_eff,
                                                      real m_eff, Vec3& tangential_spring,
                                                      real dt) const {
    const real sqrt_rd = Kokkos::sqrt(r_eff * overlap);
    const real damping_root = Kokkos::sqrt(m_eff * sqrt_rd);
    const real kn = (4.0 / 3.0) * e_star * sqrt_rd;
    const real vn = dot(v_rel, n);
    const real gn = normal_damping * damping_root;
    ContactForce out;
    const real fn = kn * overlap - gn * vn;
    out.normal = fn * n;
    out.fn = fn;
    out.tangential = {0, 0, 0};
    if constexpr (Friction) {
      const real kt = 8.0 * g_star * sqrt_rd;
      const real gt = tangential_damping * damping_root;
      const Vec3 vt = v_rel - vn * n;
      // The contact frame turns: bring the spring back into the tangent plane, keeping its length.
      Vec3 s = tangential_spring;
      const real len2 = norm2(s);
      if (len2 > 0) {
        s -= dot(s, n) * n;
        const real proj2 = norm2(s);
        if (proj2 > 0) s = s * Kokkos::sqrt(len2 / proj2);
      }
      s += dt * vt;
      Vec3 ft = -kt * s - gt * vt;
      const real limit = friction * Kokkos::fabs(fn);
      const real ft2 = norm2(ft);
      if (ft2 > limit * limit) {
        ft = ft * (limit / Kokkos::sqrt(ft2));
        // Sliding: the spring alone carries no more than the Coulomb limit.
        const real spring_force = kt * norm(s);
        if (spring_force > limit) s = s * (limit / spring_force);
      }
      tangential_spring = s;
      out.tangential = ft;
    }
    return out;
  }

  // Elastic energy stored in the normal spring, integral of (4/3) E* sqrt(R*) dn^{3/2}.
  KOKKOS_INLINE_FUNCTION real normal_energy(real overlap, real r_eff) const {
    return (8.0 / 15.0) * e_star * Kokkos::sqrt(r_eff) * overlap * overlap * Kokkos::sqrt(overlap);
  }
};

}  // namespace silodem
