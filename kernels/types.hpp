// Basic device types shared by every kernel: the scalar, a small 3-vector and the spaces.
#pragma once

#include <Kokkos_Core.hpp>
#include <cstdint>

namespace silodem {

// The device scalars, chosen when the engine is built (CMake SILODEM_PRECISION); the accuracy
// study measures what each costs:
//   double: everything double;
//   mixed:  arithmetic, the integrated state (positions, velocities, spins) and radii double,
//           every other stored array (forces, torques, tangential springs, masses) float,
//           which halves the bytes of the per-pair arrays, the bulk of what a step moves;
//   float:  everything float.
// `real` is the arithmetic type, `stored_real` what the per-grain and per-pair arrays hold,
// `state_real` what the integrator accumulates into: each step adds an increment of order
// 1e-4 of the value, which float storage rounds by up to 1e-3 of itself (a free fall in
// float velocities is 8e-5 off after 0.1 s). Radii are kept with it because an overlap is the
// difference of two near-equal lengths: a float radius moves a resting overlap by 1e-4.
#if defined(SILODEM_PRECISION_FLOAT)
using real = float;
using stored_real = float;
using state_real = float;
#elif defined(SILODEM_PRECISION_MIXED)
using real = double;
using stored_real = float;
using state_real = double;
#else
using real = double;
using stored_real = double;
using state_real = double;
#endif

using ExecSpace = Kokkos::DefaultExecutionSpace;
using MemSpace = ExecSpace::memory_space;
using DeviceType = Kokkos::Device<ExecSpace, MemSpace>;
// The execution space runs on the host's threads (OpenMP, Serial): no device memory.
inline constexpr bool host_backend =
    Kokkos::SpaceAccessibility<Kokkos::HostSpace, MemSpace>::accessible;

// Every launch is light weight. Kokkos' CUDA backend otherwise puts a functor of more than
// 512 bytes (each of the step's passes carries 0.9-1.9 kB of Views) in constant memory, and
// before each such launch the host waits for the previous one to finish: the host could never
// run ahead of the device, and every kernel paid its launch in line. A light-weight launch
// passes the functor as a kernel argument (up to 4 kB; beyond, Kokkos copies it to global
// memory in stream order). Host backends ignore the hint.
using LightWeight = Kokkos::Experimental::WorkItemProperty::HintLightWeight_t;
using Range = Kokkos::RangePolicy<ExecSpace, LightWeight>;
using Teams = Kokkos::TeamPolicy<ExecSpace, LightWeight>;
// The fused gather-kick-drift pass on the default layout: its register count (about 180 in
// double) leaves one block of 256 threads per SM. SILODEM_FUSED_MIN_BLOCKS asks the compiler
// for room for that many blocks of SILODEM_FUSED_MAX_THREADS (0 and 0: no bound, as Range).
#ifndef SILODEM_FUSED_MAX_THREADS
#define SILODEM_FUSED_MAX_THREADS 0
#endif
#ifndef SILODEM_FUSED_MIN_BLOCKS
#define SILODEM_FUSED_MIN_BLOCKS 0
#endif
using FusedRange =
    Kokkos::RangePolicy<ExecSpace, LightWeight,
                        Kokkos::LaunchBounds<SILODEM_FUSED_MAX_THREADS, SILODEM_FUSED_MIN_BLOCKS>>;

using ParticleId = std::int64_t;

// The length to give an array that holds `current` entries and must hold `needed` (more):
// exactly `needed` the first time, half as much again after. A system that grows in batches
// (a silo's fill, 60 grains at a time) then reallocates a few times, not at every batch: on a
// GPU each reallocation is a driver call, a memset, and a free that waits for the device.
inline int grown_extent(long current, long needed) {
  const long more = current == 0 ? needed : needed + needed / 2 + 64;
  return static_cast<int>(more < 2147483647L ? more : needed);
}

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
using VectorView = Kokkos::View<stored_real* [3], MemSpace>;
using StateView = Kokkos::View<state_real* [3], MemSpace>;
using ScalarView = Kokkos::View<stored_real*, MemSpace>;
using StateScalarView = Kokkos::View<state_real*, MemSpace>;
using IdView = Kokkos::View<ParticleId*, MemSpace>;
using IndexView = Kokkos::View<int*, MemSpace>;

// Loads widen the stored scalar to `real`; stores round to it.
template <class V>
KOKKOS_FORCEINLINE_FUNCTION Vec3 load(const V& v, int i) {
  return {static_cast<real>(v(i, 0)), static_cast<real>(v(i, 1)), static_cast<real>(v(i, 2))};
}
template <class V>
KOKKOS_FORCEINLINE_FUNCTION void store(const V& v, int i, Vec3 a) {
  using S = typename V::value_type;
  v(i, 0) = static_cast<S>(a.x);
  v(i, 1) = static_cast<S>(a.y);
  v(i, 2) = static_cast<S>(a.z);
}

// A value as a store and a load would bring it back: rounded to the storage scalar.
KOKKOS_FORCEINLINE_FUNCTION Vec3 as_stored(Vec3 a) {
  return {static_cast<real>(static_cast<stored_real>(a.x)),
          static_cast<real>(static_cast<stored_real>(a.y)),
          static_cast<real>(static_cast<stored_real>(a.z))};
}

}  // namespace silodem
