// The CPU pair pass runs W slots at a time with selects in place of branches; it must give
// what the one-slot pass gives, slot by slot, for touching, sliding and open pairs alike.
#include <gtest/gtest.h>

#include <cmath>

#include "helpers.hpp"

namespace silodem {
namespace {

using HostVectors =
    decltype(Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), VectorView()));

struct PassResult {
  HostVectors force, owner_torque, partner_torque, spring;
};

template <class Functor>
PassResult run_pass(const Engine& eng, const Material& m, const Functor& make, int launches) {
  const NeighborList& l = eng.neighbor_list();
  NeighborList list = l;  // shallow; the springs get a private copy below
  list.tangential_spring = VectorView("test::spring", l.tangential_spring.extent(0));
  Kokkos::deep_copy(list.tangential_spring, l.tangential_spring);
  PairForceBuffers out;
  out.reserve(l.capacity(), true);
  PairForces<true, true> one{eng.particles(), list, out,
                             HertzMindlin<true>(grain_grain_constants(m)),
                             eng.periodic_box(), static_cast<real>(eng.timestep())};
  Kokkos::parallel_for("test::pair_pass", Kokkos::RangePolicy<ExecSpace>(0, launches), make(one));
  Kokkos::fence();
  auto host = [](const VectorView& v) {
    return Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), v);
  };
  return {host(out.force), host(out.owner_torque), host(out.partner_torque),
          host(list.tangential_spring)};
}

void expect_same(const PassResult& a, const PassResult& b, int pairs, const char* what) {
  // The two passes share every formula; only fused multiply-adds may round differently.
  auto scale = [&](const auto& v) {
    double m = 0;
    for (int s = 0; s < pairs; ++s)
      for (int k = 0; k < 3; ++k) m = std::max(m, std::fabs(v(s, k)));
    return m;
  };
  const double tol = 1e-12;
  const double fs = scale(a.force), ts = scale(a.owner_torque), ss = scale(a.spring);
  ASSERT_GT(fs, 0) << what;
  ASSERT_GT(ss, 0) << what;
  for (int s = 0; s < pairs; ++s)
    for (int k = 0; k < 3; ++k) {
      ASSERT_NEAR(a.force(s, k), b.force(s, k), tol * fs) << what << " slot " << s;
      ASSERT_NEAR(a.owner_torque(s, k), b.owner_torque(s, k), tol * ts) << what << " slot " << s;
      ASSERT_NEAR(a.partner_torque(s, k), b.partner_torque(s, k), tol * ts)
          << what << " slot " << s;
      ASSERT_NEAR(a.spring(s, k), b.spring(s, k), tol * ss) << what << " slot " << s;
      // An open pair leaves nothing behind in either pass.
      if (a.force(s, 0) == 0 && a.force(s, 1) == 0 && a.force(s, 2) == 0)
        ASSERT_EQ(b.spring(s, k), 0) << what << " slot " << s;
    }
}

void compare_passes(const Engine& eng, const Material& m, const char* what) {
  const int pairs = eng.neighbor_list().pairs;
  constexpr int W = 8;
  const PassResult one = run_pass(
      eng, m, [](const PairForces<true, true>& k) { return k; }, pairs);
  const PassResult lanes = run_pass(
      eng, m, [&](const PairForces<true, true>& k) { return PairForceLanes<true, true, W>{k, pairs}; },
      (pairs + W - 1) / W);
  int touching = 0, open = 0;
  for (int s = 0; s < pairs; ++s)
    (one.force(s, 0) != 0 || one.force(s, 1) != 0 || one.force(s, 2) != 0) ? ++touching : ++open;
  EXPECT_GT(touching, 20) << what;
  EXPECT_GT(open, 50) << what;
  expect_same(one, lanes, pairs, what);
}

TEST(PairPass, LanesEqualOneSlotInASettlingPile) {
  // Polydisperse grains dropped into a box: resting, rolling and sliding contacts at once.
  SystemSpec s = testing::empty_system(0.5, 0.5);
  s.gravity = {0, 0, -50};
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.05, 0.05, 0.3};
  s.grains = testing::random_gas(300, 0.006, 0.012, {0, 0, 0.0}, {0.05, 0.05, 0.3}, 0.2, 4);
  s.walls = {testing::plane({0, 0, 0}, {0, 0, 1}), testing::plane({0, 0, 0}, {1, 0, 0}),
             testing::plane({0.05, 0, 0}, {-1, 0, 0}), testing::plane({0, 0, 0}, {0, 1, 0}),
             testing::plane({0, 0.05, 0}, {0, -1, 0})};
  s.skin = 0.004;
  s.timestep = 5e-6;
  Engine eng(s);
  for (int k = 0; k < 3; ++k) {
    eng.advance(12000);
    compare_passes(eng, s.grain_material, "pile");
  }
}

TEST(PairPass, LanesEqualOneSlotInAPeriodicGas) {
  // Fast collisions across periodic faces: the minimum image and frequent sliding.
  SystemSpec s = testing::empty_system(0.7, 0.3);
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.1, 0.1, 0.1};
  s.domain.periodic = {true, true, true};
  s.grains =
      testing::random_gas(500, 0.008, 0.012, s.domain.min, s.domain.max, 2.0, 5, s.domain.periodic);
  s.skin = 0.003;
  s.timestep = 2e-6;
  Engine eng(s);
  eng.advance(3000);
  compare_passes(eng, s.grain_material, "gas");
}

}  // namespace
}  // namespace silodem
