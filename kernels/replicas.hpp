// An ensemble: independent silos (replicas) that share one set of device arrays and one launch
// per kernel, each with its own step, gravity and materials. A grain carries the index of its
// replica; pairs never cross replicas (cells are per replica, neighbour_list.hpp), so every
// replica evolves exactly as it would alone.
#pragma once

#include "contact_law.hpp"
#include "types.hpp"

namespace silodem {

// What a kernel needs to know about the replica a grain belongs to.
struct ReplicaPhysics {
  real dt = 0;
  Vec3 gravity{0, 0, 0};
  HertzMindlin<true> pair_law;  // grain-grain (its friction terms unused without friction)
  HertzMindlin<true> wall_law;  // grain-wall
  // 0: frozen. A replica whose protocol is done stops moving, and a force evaluation for one
  // replica (new grains) must leave every other untouched.
  int active = 1;
  // Its perturbation is on: the force passes keep its contact peak (contact_peak.hpp), which
  // costs nothing the rest of the time.
  int perturbing = 0;
};

using ReplicaTable = Kokkos::View<ReplicaPhysics*, MemSpace>;
// Per replica: due for a list rebuild (set by the host, read by the build's first pass).
using RebuildFlags = Kokkos::View<int*, MemSpace>;
// Per replica: its first grain and its grain count (the replicas' grains lie in blocks).
using ReplicaBlocks = Kokkos::View<int* [2], MemSpace>;

}  // namespace silodem
