// Uniform cell grid over the domain, and the periodic minimum image.
#pragma once

#include "types.hpp"

namespace silodem {

// Minimum image along periodic axes. A non-periodic axis has length 0 and inverse 0, so the
// correction vanishes there without a branch.
struct PeriodicBox {
  Vec3 length{0, 0, 0};
  Vec3 inv_length{0, 0, 0};
  KOKKOS_INLINE_FUNCTION Vec3 minimum_image(Vec3 d) const {
    d.x -= length.x * Kokkos::nearbyint(d.x * inv_length.x);
    d.y -= length.y * Kokkos::nearbyint(d.y * inv_length.y);
    d.z -= length.z * Kokkos::nearbyint(d.z * inv_length.z);
    return d;
  }
};

struct CellGrid {
  Vec3 origin{0, 0, 0};
  Vec3 inv_cell{1, 1, 1};
  int dims[3] = {1, 1, 1};
  bool periodic[3] = {false, false, false};

  KOKKOS_INLINE_FUNCTION int ncells() const { return dims[0] * dims[1] * dims[2]; }

  // Grains outside a non-periodic bound go to the edge cell: still found by the stencil.
  KOKKOS_INLINE_FUNCTION int axis_cell(real x, int a) const {
    const real o = a == 0 ? origin.x : (a == 1 ? origin.y : origin.z);
    const real ic = a == 0 ? inv_cell.x : (a == 1 ? inv_cell.y : inv_cell.z);
    int c = static_cast<int>(Kokkos::floor((x - o) * ic));
    if (periodic[a]) {
      c %= dims[a];
      if (c < 0) c += dims[a];
    } else {
      c = c < 0 ? 0 : (c >= dims[a] ? dims[a] - 1 : c);
    }
    return c;
  }
  KOKKOS_INLINE_FUNCTION int linear(int cx, int cy, int cz) const {
    return (cz * dims[1] + cy) * dims[0] + cx;
  }
  KOKKOS_INLINE_FUNCTION int cell_of(Vec3 x) const {
    return linear(axis_cell(x.x, 0), axis_cell(x.y, 1), axis_cell(x.z, 2));
  }
  // Neighbour cell along one axis, or -1 past a non-periodic edge.
  KOKKOS_INLINE_FUNCTION int shift(int c, int dc, int a) const {
    int s = c + dc;
    if (periodic[a]) {
      if (s < 0) s += dims[a];
      if (s >= dims[a]) s -= dims[a];
      return s;
    }
    return (s < 0 || s >= dims[a]) ? -1 : s;
  }
};

}  // namespace silodem
