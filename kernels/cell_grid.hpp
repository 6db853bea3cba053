// Uniform cell grid over the domain, and the periodic minimum image.
#pragma once

#include "types.hpp"

namespace silodem {

// Minimum image along periodic axes. Coordinates are wrapped at every list build and move
// less than half a skin before the next, so a separation is off by at most one period: a
// compare and a subtraction do, with no rounding call. A non-periodic axis has an infinite
// half-length and a zero length, where the correction would vanish; it is skipped instead
// (the silos are periodic along z alone), by a branch that takes the same way for every pair.
struct PeriodicBox {
  Vec3 length{0, 0, 0};
  Vec3 half_length{Kokkos::Experimental::infinity_v<real>, Kokkos::Experimental::infinity_v<real>,
                   Kokkos::Experimental::infinity_v<real>};
  KOKKOS_FORCEINLINE_FUNCTION static real image(real d, real l, real h) {
    return d - l * (static_cast<real>(d > h) - static_cast<real>(d < -h));
  }
  KOKKOS_FORCEINLINE_FUNCTION Vec3 minimum_image(Vec3 d) const {
    if (length.x > 0) d.x = image(d.x, length.x, half_length.x);
    if (length.y > 0) d.y = image(d.y, length.y, half_length.y);
    if (length.z > 0) d.z = image(d.z, length.z, half_length.z);
    return d;
  }
};

struct CellGrid {
  Vec3 origin{0, 0, 0};
  Vec3 inv_cell{1, 1, 1};
  int dims[3] = {1, 1, 1};
  bool periodic[3] = {false, false, false};

  KOKKOS_FORCEINLINE_FUNCTION int ncells() const { return dims[0] * dims[1] * dims[2]; }

  // Grains outside a non-periodic bound go to the edge cell: still found by the stencil.
  KOKKOS_FORCEINLINE_FUNCTION int axis_cell(real x, int a) const {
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
  KOKKOS_FORCEINLINE_FUNCTION int linear(int cx, int cy, int cz) const {
    return (cz * dims[1] + cy) * dims[0] + cx;
  }
  KOKKOS_FORCEINLINE_FUNCTION int cell_of(Vec3 x) const {
    return linear(axis_cell(x.x, 0), axis_cell(x.y, 1), axis_cell(x.z, 2));
  }
  // Neighbour cell along one axis, or -1 past a non-periodic edge.
  KOKKOS_FORCEINLINE_FUNCTION int shift(int c, int dc, int a) const {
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
