// Basic device types shared by every kernel: the scalar, a small 3-vector and the spaces.
#pragma once

#include <Kokkos_Core.hpp>
#include <cstdint>

namespace silodem {

// One scalar for the whole device state and arithmetic, chosen when the engine is built
// (CMake SILODEM_PRECISION = double | float; the accuracy study measures what float costs).
#if defined(SILODEM_PRECISION_FLOAT)
using real = float;
#else
using real = double;
#endif

using ExecSpace = Kokkos::DefaultExecutionSpace;
using MemSpace = ExecSpace::memory_space;
using DeviceType = Kokkos::Device<ExecSpace, MemSpace>;

using ParticleId = std::int64_t;

struct Vec3 {
  real x, y, z;
};

KOKKOS_FORCEINLINE_FUNCTION Vec3 operator+(Vec3 a, Vec3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
KOKKOS_FORCEINLINE_FUNCTION Vec3 operator-(Vec3 a, Vec3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
KOKKOS_FORCEINLINE_FUNCTION Vec3 operator-(Vec3 a) {
  return {-a.x, -a.y, -a.z};
}
KOKKOS_FORCEINLINE_FUNCTION Vec3 operator*(real s, Vec3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
KOKKOS_FORCEINLINE_FUNCTION Vec3 operator*(Vec3 a, real s) {
  return {s * a.x, s * a.y, s * a.z};
}
KOKKOS_FORCEINLINE_FUNCTION Vec3& operator+=(Vec3& a, Vec3 b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
KOKKOS_FORCEINLINE_FUNCTION Vec3& operator-=(Vec3& a, Vec3 b) {
  a.x -= b.x;
  a.y -= b.y;
  a.z -= b.z;
  return a;
}
KOKKOS_FORCEINLINE_FUNCTION real dot(Vec3 a, Vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
KOKKOS_FORCEINLINE_FUNCTION Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
KOKKOS_FORCEINLINE_FUNCTION real norm2(Vec3 a) {
  return dot(a, a);
}
KOKKOS_FORCEINLINE_FUNCTION real norm(Vec3 a) {
  return Kokkos::sqrt(dot(a, a));
}

// Views of per-grain vectors are stored as (n, 3) so that both backends get a plain layout
// the kernels can index without knowing it.
using VectorView = Kokkos::View<real* [3], MemSpace>;
using ScalarView = Kokkos::View<real*, MemSpace>;
using IdView = Kokkos::View<ParticleId*, MemSpace>;
using IndexView = Kokkos::View<int*, MemSpace>;

template <class V>
KOKKOS_FORCEINLINE_FUNCTION Vec3 load(const V& v, int i) {
  return {v(i, 0), v(i, 1), v(i, 2)};
}
template <class V>
KOKKOS_FORCEINLINE_FUNCTION void store(const V& v, int i, Vec3 a) {
  v(i, 0) = a.x;
  v(i, 1) = a.y;
  v(i, 2) = a.z;
}

}  // namespace silodem
