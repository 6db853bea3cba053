// Binning with a deterministic sort by cell, and a half Verlet list (count -> scan -> fill)
// whose tangential springs are carried across rebuilds by persistent ids.
#pragma once

#include <stdexcept>
#include <string>

#include "cell_grid.hpp"
#include "particles.hpp"
#include "replicas.hpp"

namespace silodem {

// offsets(k) = counts(0) + ... + counts(k - 1) for k = 0 .. n (offsets has n + 1 entries;
// counts may be offsets itself). With `total`, also returns the sum, which waits for the
// device; without, the scan stays asynchronous. The sum is kept in 64 bits so that a total
// past the int range is seen as such (the offsets are then meaningless and must not be used).
inline void exclusive_scan(const ExecSpace& exec, const char* label, const IndexView& counts,
                           const IndexView& offsets, int n, long* total = nullptr) {
  const auto body = KOKKOS_LAMBDA(const int k, long& acc, const bool final) {
    const int c = k < n ? counts(k) : 0;
    if (final) offsets(k) = static_cast<int>(acc);
    acc += c;
  };
  const auto policy = Range(exec, 0, n + 1);
  if (total)
    Kokkos::parallel_scan(label, policy, body, *total);
  else
    Kokkos::parallel_scan(label, policy, body);
}

// Sorts v(begin) .. v(end - 1) by key(value), ascending; for the short runs of a cell or of
// one grain's reverse slots.
template <class V, class Key>
KOKKOS_INLINE_FUNCTION void insertion_sort(const V& v, int begin, int end, Key&& key) {
  for (int a = begin + 1; a < end; ++a) {
    const int x = v(a);
    const auto k = key(x);
    int b = a - 1;
    while (b >= begin && key(v(b)) > k) {
      v(b + 1) = v(b);
      --b;
    }
    v(b + 1) = x;
  }
}

// Sort grains by cell of their build position (position_at_build). perm(new) = old;
// cell_start(c) .. cell_start(c+1) are the grains of cell c in the new order. Inside a cell,
// grains are ordered by id, so the order (and every sum that follows it) does not depend on
// thread scheduling. Each replica of an ensemble has its own copy of the grid (cell
// replica * ncells + c), so its grains sort into one block, in the order they would have alone.
struct CellBins {
  IndexView cell_of;      // per grain, old order
  IndexView cell_count;   // per cell
  IndexView cell_start;   // per cell + 1
  IndexView cell_cursor;  // per cell
  IndexView perm;         // per grain

  void resize(int n, int ncells) {
    if (static_cast<int>(cell_of.extent(0)) < n) {
      const int grown = grown_extent(cell_of.extent(0), n);
      cell_of = IndexView("silodem::cell_of", grown);
      perm = IndexView("silodem::sort_permutation", grown);
    }
    if (static_cast<int>(cell_count.extent(0)) < ncells) {
      cell_count = IndexView("silodem::cell_count", ncells);
      cell_cursor = IndexView("silodem::cell_cursor", ncells);
      cell_start = IndexView("silodem::cell_start", ncells + 1);
    }
  }

  void bin(const ExecSpace& exec, const CellGrid& grid, int replicas, const Particles& p) {
    const int n = p.count;
    const int per_replica = grid.ncells();
    const int nc = per_replica * replicas;
    resize(n, nc);
    auto count = cell_count, cursor = cell_cursor, start = cell_start, cof = cell_of, pm = perm;
    auto x = p.position_at_build;
    auto ids = p.id;
    auto rep = p.replica;
    Kokkos::deep_copy(exec, Kokkos::subview(count, Kokkos::make_pair(0, nc)), 0);
    Kokkos::deep_copy(exec, Kokkos::subview(cursor, Kokkos::make_pair(0, nc)), 0);
    Kokkos::parallel_for(
        "silodem::bin_count", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          const int c = rep(i) * per_replica + grid.cell_of(load(x, i));
          cof(i) = c;
          Kokkos::atomic_inc(&count(c));
        });
    exclusive_scan(exec, "silodem::bin_scan", count, start, nc);
    Kokkos::parallel_for(
        "silodem::bin_fill", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          const int c = cof(i);
          pm(start(c) + Kokkos::atomic_fetch_add(&cursor(c), 1)) = i;
        });
    Kokkos::parallel_for(
        "silodem::bin_order_by_id", Range(exec, 0, nc), KOKKOS_LAMBDA(const int c) {
          // Cells hold a handful of grains.
          insertion_sort(pm, start(c), start(c + 1), [&](int v) { return ids(v); });
        });
  }

  // bin() for the n_due replicas of due_list alone (due: their flags), whose grain counts have
  // not changed since the last sort: each is binned and sorted within its own block, exactly as
  // bin() would, and every other grain keeps its place (perm(i) = i). A team per due replica
  // walks that replica's cells, so the cost follows the replicas that are due.
  void bin_replicas(const ExecSpace& exec, const CellGrid& grid, int replicas, const Particles& p,
                    const RebuildFlags& due, const IndexView& due_list, int n_due,
                    const ReplicaBlocks& blocks) {
    const int n = p.count;
    const int per_replica = grid.ncells();
    resize(n, per_replica * replicas);
    auto count = cell_count, cursor = cell_cursor, start = cell_start, cof = cell_of, pm = perm;
    auto x = p.position_at_build;
    auto ids = p.id;
    auto rep = p.replica;
    using Member = Teams::member_type;
    const Teams teams(exec, n_due, Kokkos::AUTO);
    Kokkos::parallel_for(
        "silodem::bin_clear_due", teams, KOKKOS_LAMBDA(const Member& m) {
          const int base = due_list(m.league_rank()) * per_replica;
          Kokkos::parallel_for(Kokkos::TeamThreadRange(m, per_replica), [&](const int c) {
            count(base + c) = 0;
            cursor(base + c) = 0;
          });
        });
    Kokkos::parallel_for(
        "silodem::bin_count_due", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          const int r = rep(i);
          if (!due(r)) {
            pm(i) = i;
            return;
          }
          const int c = r * per_replica + grid.cell_of(load(x, i));
          cof(i) = c;
          Kokkos::atomic_inc(&count(c));
        });
    Kokkos::parallel_for(
        "silodem::bin_scan_due", teams, KOKKOS_LAMBDA(const Member& m) {
          const int r = due_list(m.league_rank());
          const int base = r * per_replica, first = blocks(r, 0);
          Kokkos::parallel_scan(Kokkos::TeamThreadRange(m, per_replica),
                                [&](const int c, int& acc, const bool final) {
                                  if (final) start(base + c) = first + acc;
                                  acc += count(base + c);
                                });
          // The end of the last cell. It is also the start of the next replica's first cell,
          // which that replica's team (if due) writes with the same value.
          Kokkos::single(Kokkos::PerTeam(m),
                         [&]() { start(base + per_replica) = first + blocks(r, 1); });
        });
    Kokkos::parallel_for(
        "silodem::bin_fill_due", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          if (!due(rep(i))) return;
          const int c = cof(i);
          pm(start(c) + Kokkos::atomic_fetch_add(&cursor(c), 1)) = i;
        });
    Kokkos::parallel_for(
        "silodem::bin_order_due", teams, KOKKOS_LAMBDA(const Member& m) {
          const int base = due_list(m.league_rank()) * per_replica;
          Kokkos::parallel_for(Kokkos::TeamThreadRange(m, per_replica), [&](const int c) {
            insertion_sort(pm, start(base + c), start(base + c + 1), [&](int v) { return ids(v); });
          });
        });
  }
};

// Visits every candidate partner j of grain i (larger id, within r_i + r_j + skin) in the 27
// cells around i's cell, in i's replica.
struct CellStencil {
  CellGrid grid;
  PeriodicBox box;
  StateView x;
  StateScalarView rad;
  IdView ids;
  IndexView replica;
  IndexView start;
  real skin;

  template <class F>
  KOKKOS_INLINE_FUNCTION void operator()(const int i, F&& f) const {
    walk<false>(i, f);
  }

  // f(j, partner) for every grain j of the 27 cells, with no branch on `partner`: the id test
  // is true for half the candidates, in no order a predictor can learn (host backends).
  template <class F>
  KOKKOS_INLINE_FUNCTION void every_candidate(const int i, F&& f) const {
    walk<true>(i, f);
  }

 private:
  template <bool AllCandidates, class F>
  KOKKOS_INLINE_FUNCTION void walk(const int i, F&& f) const {
    const Vec3 xi = load(x, i);
    const int cx = grid.axis_cell(xi.x, 0), cy = grid.axis_cell(xi.y, 1),
              cz = grid.axis_cell(xi.z, 2);
    const ParticleId idi = ids(i);
    const real ri = rad(i);
    const int base = replica(i) * grid.ncells();
    for (int dz = -1; dz <= 1; ++dz) {
      const int sz = grid.shift(cz, dz, 2);
      if (sz < 0) continue;
      for (int dy = -1; dy <= 1; ++dy) {
        const int sy = grid.shift(cy, dy, 1);
        if (sy < 0) continue;
        const auto candidates = [&](const int begin, const int end) {
          for (int j = begin; j < end; ++j) {
            if constexpr (!AllCandidates)
              if (ids(j) <= idi) continue;
            const Vec3 d = box.minimum_image(xi - load(x, j));
            const real cut = ri + rad(j) + skin;
            const bool near = norm2(d) < cut * cut;
            if constexpr (AllCandidates)
              f(j, static_cast<bool>((ids(j) > idi) & near));
            else if (near)
              f(j);
          }
        };
        // The three cells along x are consecutive in the cell order, so their grains are too:
        // one run, unless a periodic x wraps around.
        const int row = base + grid.linear(0, sy, sz);
        const int lo = cx > 0 ? cx - 1 : 0, hi = cx + 1 < grid.dims[0] ? cx + 1 : cx;
        if (!grid.periodic[0] || (cx > 0 && cx + 1 < grid.dims[0])) {
          candidates(start(row + lo), start(row + hi + 1));
        } else {
          for (int dx = -1; dx <= 1; ++dx) {
            const int c = row + grid.shift(cx, dx, 0);
            candidates(start(c), start(c + 1));
          }
        }
      }
    }
  }
};

// Half list: pair (i, j) is stored once, in the list of the grain with the smaller id, so
// the owner of a pair never changes when grains are re-sorted. Each slot also knows its owner
// (a flat loop over pairs needs it), and each grain knows the slots where it is the partner
// (the reverse list), so that forces are summed per grain in a fixed order: no atomics, and
// the same sums whatever the number of threads.
// Per-grain arrays may be longer than the grains (grown_extent): only the first n (+ 1) count.
struct NeighborList {
  IndexView offsets;   // n + 1: slots of owner i are offsets(i) .. offsets(i+1), by partner id
  IndexView owners;    // capacity
  IndexView partners;  // capacity
  IndexView reverse_offsets;   // n + 1
  IndexView reverse_slots;     // capacity: slots whose partner is j, by owner id
  IndexView reverse_position;  // capacity: slot s is reverse_slots(reverse_position(s))
  IndexView reverse_cursor;    // n, workspace of the build
  static constexpr int kStaged = 16;
  // n, workspace of the build; the last column takes the host count's stores past kStaged.
  Kokkos::View<int * [kStaged + 1], MemSpace> staged;
  VectorView tangential_spring;  // capacity, or empty without friction
  int pairs = 0;
  int grains = 0;  // grains it was built for
  bool with_springs = true;
  // reverse_position is read only by the pass by owner (host backends): without it the build
  // neither allocates nor fills it.
  bool with_reverse_positions = true;

  int capacity() const { return static_cast<int>(partners.extent(0)); }

  void reserve(int n, long needed) {
    if (static_cast<int>(offsets.extent(0)) < n + 1) {
      const int grown = grown_extent(offsets.extent(0), n + 1);
      offsets = IndexView("silodem::nl_offsets", grown);
      reverse_offsets = IndexView("silodem::nl_reverse_offsets", grown);
      reverse_cursor = IndexView("silodem::nl_reverse_cursor", grown);
    }
    if (capacity() < needed) {
      // Grow with headroom; never cap: a list that cannot hold every pair is an error.
      const long grown = needed + needed / 4 + 64;
      if (grown > 2147483647L)
        throw std::runtime_error("neighbour list would need " + std::to_string(grown) +
                                 " slots, over the 2^31 index limit");
      owners = IndexView("silodem::nl_owners", grown);
      partners = IndexView("silodem::nl_partners", grown);
      reverse_slots = IndexView("silodem::nl_reverse_slots", grown);
      if (with_reverse_positions)
        reverse_position = IndexView("silodem::nl_reverse_position", grown);
      if (with_springs) tangential_spring = VectorView("silodem::nl_tangential_spring", grown);
    }
  }

  // Build over grains already sorted by `bins` (cell_start in the new order), at their build
  // positions. The cutoff of a pair is r_i + r_j + skin. With `carry` (the previous list) and
  // `due` (per replica), only the grains of due replicas are searched; every other grain, which
  // kept its index and build position since `carry` was built, copies its slots and springs
  // from it: the pairs a search would find, in the same order.
  void build(const ExecSpace& exec, const CellGrid& grid, const PeriodicBox& box,
             const Particles& p, const IndexView& cell_start, real skin,
             const NeighborList* carry = nullptr, const RebuildFlags& due = RebuildFlags()) {
    const int n = p.count;
    reserve(n, 0);
    const bool carrying = carry != nullptr;
    const IndexView ooff = carrying ? carry->offsets : IndexView();
    const IndexView opart = carrying ? carry->partners : IndexView();
    const VectorView ospring = carrying ? carry->tangential_spring : VectorView();
    auto rep = p.replica;
    auto off = offsets;
    auto x = p.position_at_build;
    auto rad = p.radius;
    auto ids = p.id;
    const CellStencil visit{grid, box, x, rad, ids, p.replica, cell_start, skin};
    // One stencil pass counts and keeps the first kStaged partners of each grain; the fill
    // then copies them, and walks the stencil again only for grains that had more.
    if (static_cast<int>(staged.extent(0)) < n)
      staged = Kokkos::View<int * [kStaged + 1], MemSpace>(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "silodem::nl_staged_partners"),
          grown_extent(staged.extent(0), n));
    auto stage = staged;
    Kokkos::parallel_for(
        "silodem::nl_count", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          if (carrying && !due(rep(i))) {
            off(i) = ooff(i + 1) - ooff(i);
            return;
          }
          int c = 0;
          // A plain `if` on a constant: nvcc refuses a lambda's first capture inside
          // `if constexpr`.
          if (host_backend) {
            // Every candidate is stored at the next free entry, and kept if it is a partner.
            visit.every_candidate(i, [&](int j, bool partner) {
              stage(i, c < kStaged ? c : kStaged) = j;
              c += partner;
            });
          } else {
            visit(i, [&](int j) {
              if (c < kStaged) stage(i, c) = j;
              ++c;
            });
          }
          off(i) = c;
        });
    long total = 0;
    exclusive_scan(exec, "silodem::nl_scan", off, off, n, &total);
    reserve(n, total);
    pairs = static_cast<int>(total);
    grains = n;
    auto part = partners;
    auto own = owners;
    auto roff = reverse_offsets;
    auto rslot = reverse_slots;
    auto spring = tangential_spring;
    const bool springs = with_springs;
    Kokkos::deep_copy(exec, roff, 0);
    Kokkos::parallel_for(
        "silodem::nl_fill", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          const int begin = off(i), count = off(i + 1) - begin;
          auto put = [&](int k, int j) {
            own(begin + k) = i;
            part(begin + k) = j;
            Kokkos::atomic_inc(&roff(j));
          };
          if (carrying && !due(rep(i))) {
            const int from = ooff(i);
            for (int k = 0; k < count; ++k) {
              put(k, opart(from + k));
              if (springs)
                for (int a = 0; a < 3; ++a) spring(begin + k, a) = ospring(from + k, a);
            }
            return;  // in partner-id order already
          }
          if (count <= kStaged) {
            for (int k = 0; k < count; ++k) put(k, stage(i, k));
          } else {
            int k = 0;
            visit(i, [&](int j) { put(k++, j); });
          }
          // Partners by id: the gather then sums a grain's contacts in an order that does not
          // depend on where the list was built (listed pairs that do not touch add exact
          // zeros), so the trajectory does not depend on when the list is rebuilt.
          insertion_sort(part, begin, begin + count, [&](int j) { return ids(j); });
        });
    // Reverse list: count (above) -> scan -> fill -> order each grain's slots.
    exclusive_scan(exec, "silodem::nl_reverse_scan", roff, roff, n);
    auto cursor = reverse_cursor;
    Kokkos::deep_copy(exec, cursor, 0);
    Kokkos::parallel_for(
        "silodem::nl_reverse_fill", Range(exec, 0, total), KOKKOS_LAMBDA(const int s) {
          const int j = part(s);
          rslot(roff(j) + Kokkos::atomic_fetch_add(&cursor(j), 1)) = s;
        });
    auto rpos = reverse_position;
    const bool positions = with_reverse_positions;
    Kokkos::parallel_for(
        "silodem::nl_reverse_order", Range(exec, 0, n), KOKKOS_LAMBDA(const int j) {
          insertion_sort(rslot, roff(j), roff(j + 1), [&](int v) { return ids(own(v)); });
          if (positions)
            for (int k = roff(j); k < roff(j + 1); ++k) rpos(rslot(k)) = k;
        });
  }

  // Carry the springs of `old` (built over the grains `old_p`, whose new order is given by
  // perm: new i was old perm(i)) into this list, matching pairs by persistent id.
  // With `only_due`, grains of replicas not due are left alone (build copied theirs).
  void transfer_springs(const ExecSpace& exec, const NeighborList& old, const Particles& old_p,
                        const Particles& p, const IndexView& perm,
                        const RebuildFlags& only_due = RebuildFlags()) {
    if (!with_springs) return;
    const bool some = only_due.extent(0) > 0;
    auto rep = p.replica;
    auto off = offsets;
    auto part = partners;
    auto spring = tangential_spring;
    auto ooff = old.offsets;
    auto opart = old.partners;
    auto ospring = old.tangential_spring;
    auto oid = old_p.id;
    auto ids = p.id;
    const bool have_old = old.offsets.extent(0) > 0 && old.pairs > 0;
    const int old_grains = old.grains;
    const int n = p.count;
    Kokkos::parallel_for(
        "silodem::nl_transfer_springs", Range(exec, 0, n), KOKKOS_LAMBDA(const int i) {
          if (some && !only_due(rep(i))) return;
          const int o = have_old ? perm(i) : 0;
          // Grains added since the old list was built (o past its end) have no history.
          const bool listed = have_old && o < old_grains;
          for (int s = off(i); s < off(i + 1); ++s) {
            Vec3 kept{0, 0, 0};
            if (listed) {
              const ParticleId pid = ids(part(s));
              for (int so = ooff(o); so < ooff(o + 1); ++so) {
                if (oid(opart(so)) == pid) {
                  kept = load(ospring, so);
                  break;
                }
              }
            }
            store(spring, s, kept);
          }
        });
  }
};

}  // namespace silodem
