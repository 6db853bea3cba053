// An ensemble (several independent systems in one set of arrays) runs every replica bitwise as
// that replica runs alone: its own step, gravity and materials, lists rebuilt at other times
// than alone without effect on the sums, grains added to or moved in one replica leaving the
// others untouched, and a replica saved from an ensemble continuing alone exactly as it would
// have in the ensemble.
#include <gtest/gtest.h>

#include "precision.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>

#include "helpers.hpp"

namespace silodem {
namespace {

// Grains falling through an orifice onto a catch plate: they flow, so lists are rebuilt often,
// and at times that depend on the replica's gravity and orifice.
SystemSpec hopper(double hole, double g, double youngs, double dt, unsigned seed) {
  SystemSpec s = testing::empty_system(0.5, 0.5);
  s.grain_material.youngs_modulus = youngs;
  s.gravity = {0, 0, -g};
  s.domain.min = {0, 0, -0.3};
  s.domain.max = {0.08, 0.08, 0.3};
  s.grains = testing::random_gas(120, 0.009, 0.011, {0, 0, 0.0}, {0.08, 0.08, 0.12}, 0.1, seed);
  s.walls = {testing::floor_with_hole({0.04, 0.04, 0}, HoleShape::circle, hole),
             testing::plane({0, 0, -0.25}, {0, 0, 1}),
             testing::plane({0, 0, 0}, {1, 0, 0}),
             testing::plane({0.08, 0, 0}, {-1, 0, 0}),
             testing::plane({0, 0, 0}, {0, 1, 0}),
             testing::plane({0, 0.08, 0}, {0, -1, 0})};
  s.timestep = dt;
  s.skin = 0.001;
  s.max_grain_diameter = 0.011;
  return s;
}

std::vector<SystemSpec> three() {
  return {hopper(0.03, 9.81, 1e8, 5e-6, 1), hopper(0.045, 5.0, 5e7, 7e-6, 2),
          hopper(0.03, 20.0, 1e8, 4e-6, 3)};
}

// The same grains, bitwise in the same state (matched by id: the order of the arrays follows
// the last list build, which need not be the same).
void expect_same(const GrainSnapshot& a, const GrainSnapshot& b, const std::string& what) {
  ASSERT_EQ(a.id.size(), b.id.size()) << what;
  std::map<std::int64_t, size_t> in_b;
  for (size_t i = 0; i < b.id.size(); ++i) in_b[b.id[i]] = i;
  long differ = 0;
  for (size_t i = 0; i < a.id.size(); ++i) {
    ASSERT_EQ(in_b.count(a.id[i]), 1u) << what << ": grain " << a.id[i] << " missing";
    const size_t j = in_b[a.id[i]];
    for (int k = 0; k < 3; ++k)
      differ += a.position[i][k] != b.position[j][k] || a.velocity[i][k] != b.velocity[j][k] ||
                a.angular_velocity[i][k] != b.angular_velocity[j][k] ||
                a.force[i][k] != b.force[j][k];
  }
  EXPECT_EQ(differ, 0) << what << ": components that differ";
}

std::vector<ContactRecord> sorted_pairs(std::vector<ContactRecord> c) {
  std::sort(c.begin(), c.end(), [](const ContactRecord& x, const ContactRecord& y) {
    return std::tie(x.id_a, x.id_b, x.wall, x.feature) <
           std::tie(y.id_a, y.id_b, y.wall, y.feature);
  });
  return c;
}

void expect_same_springs(const std::vector<ContactRecord>& a, const std::vector<ContactRecord>& b,
                         const std::string& what) {
  const auto x = sorted_pairs(a), y = sorted_pairs(b);
  ASSERT_EQ(x.size(), y.size()) << what;
  int loaded = 0;
  for (size_t k = 0; k < x.size(); ++k) {
    ASSERT_EQ(x[k].id_a, y[k].id_a) << what;
    ASSERT_EQ(x[k].id_b, y[k].id_b) << what;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(x[k].tangential_spring[c], y[k].tangential_spring[c]);
    loaded += x[k].tangential_spring[0] != 0;
  }
  EXPECT_GE(loaded, 5) << what << ": the comparison needs loaded springs";
}

std::vector<GrainSpec> newcomers() {
  std::vector<GrainSpec> g;
  for (int k = 0; k < 6; ++k)
    g.push_back(testing::grain(1000 + k, 0.01, {0.01 + 0.012 * k, 0.04, 0.25}, {0, 0, -0.5}));
  return g;
}

TEST(Ensemble, EveryReplicaEvolvesBitwiseAsAlone) {
  const std::vector<SystemSpec> specs = three();
  Engine ensemble(specs);
  std::vector<std::unique_ptr<Engine>> alone;
  for (const SystemSpec& s : specs) alone.push_back(std::make_unique<Engine>(s));
  ASSERT_EQ(ensemble.replica_count(), 3);
  for (int r = 0; r < 3; ++r) expect_same(ensemble.snapshot(r), alone[r]->snapshot(), "start");

  auto both = [&](long steps) {
    ensemble.advance(steps);
    for (auto& e : alone) e->advance(steps);
  };
  both(12000);
  // New grains in replica 1 only; a grain of replica 2 moved by hand.
  ensemble.add_grains(1, newcomers());
  alone[1]->add_grains(newcomers());
  const GrainSnapshot s2 = alone[2]->snapshot();
  const std::vector<GrainMove> moves = {{s2.id[5], {0.04, 0.04, 0.2}, {0, 0, -1}}};
  ensemble.relocate(2, moves);
  alone[2]->relocate(moves);
  both(12000);

  for (int r = 0; r < 3; ++r) {
    const std::string what = "replica " + std::to_string(r);
    expect_same(ensemble.snapshot(r), alone[r]->snapshot(), what);
    expect_same_springs(ensemble.contacts(r), alone[r]->contacts(), what);
    EXPECT_EQ(ensemble.time(r), alone[r]->time()) << what;
    // The ensemble rebuilds when any replica needs it: more often than each alone, which
    // changes nothing above.
    EXPECT_GT(ensemble.rebuild_count(r), alone[r]->rebuild_count()) << what;
  }
  EXPECT_EQ(ensemble.grain_count(1), 126);
  EXPECT_EQ(ensemble.grain_count(), 366);
}

// A list pass serves the replicas that have moved at least half of half the skin, not all: the
// one that falls slowest (2 m/s^2 against 9.81 and 40) is rebuilt at fewer passes than the
// ensemble makes, and not many more times than alone, while its grains, contacts and springs
// stay bitwise those of its run alone across the passes that skipped it.
TEST(Ensemble, APassRebuildsOnlyTheReplicasThatHaveMoved) {
  const std::vector<SystemSpec> specs = {hopper(0.03, 9.81, 1e8, 5e-6, 1),
                                         hopper(0.03, 2.0, 1e8, 5e-6, 2),
                                         hopper(0.03, 40.0, 1e8, 4e-6, 3)};
  Engine ensemble(specs);
  std::vector<std::unique_ptr<Engine>> alone;
  for (const SystemSpec& s : specs) alone.push_back(std::make_unique<Engine>(s));
  for (int k = 0; k < 8; ++k) {
    ensemble.advance(5000);
    for (auto& e : alone) e->advance(5000);
  }
  const long passes = ensemble.list_build_count();
  for (int r = 0; r < 3; ++r) {
    const std::string what = "replica " + std::to_string(r);
    expect_same(ensemble.snapshot(r), alone[r]->snapshot(), what);
    expect_same_springs(ensemble.contacts(r), alone[r]->contacts(), what);
    EXPECT_LE(ensemble.rebuild_count(r), passes) << what;
  }
  EXPECT_GT(alone[1]->rebuild_count(), 10);
  EXPECT_LT(ensemble.rebuild_count(1), passes * 3 / 4);
  // Ridden along at half of half the skin: about twice as often as alone, at most.
  EXPECT_LE(ensemble.rebuild_count(1), 2 * alone[1]->rebuild_count() + 2);
}

TEST(Ensemble, AReplicaSavedFromTheEnsembleContinuesAlone) {
  const std::vector<SystemSpec> specs = three();
  Engine ensemble(specs);
  ensemble.advance(15000);
  const EngineState saved = ensemble.save_state(1);
  Engine resumed(specs[1], saved);
  ensemble.advance(8000);
  resumed.advance(8000);
  expect_same(ensemble.snapshot(1), resumed.snapshot(), "replica 1 resumed alone");
  // And the whole ensemble back from its replicas' states.
  std::vector<EngineState> states;
  for (int r = 0; r < 3; ++r) states.push_back(ensemble.save_state(r));
  Engine again(specs, states);
  ensemble.advance(5000);
  again.advance(5000);
  for (int r = 0; r < 3; ++r)
    expect_same(ensemble.snapshot(r), again.snapshot(r),
                "ensemble resumed, replica " + std::to_string(r));
}

TEST(Ensemble, ReplicasSavedAtDifferentStepsGoOnFromTheirOwn) {
  // On a fixed rebuild interval, each replica's rebuilds follow its own step count.
  std::vector<SystemSpec> specs = three();
  for (SystemSpec& s : specs) s.rebuild_every = 7;
  const long at[3] = {5000, 8003, 2001};
  std::vector<std::unique_ptr<Engine>> alone;
  std::vector<EngineState> states;
  for (int r = 0; r < 3; ++r) {
    alone.push_back(std::make_unique<Engine>(specs[r]));
    alone[r]->advance(at[r]);
    states.push_back(alone[r]->save_state());
  }
  Engine together(specs, states);
  for (int r = 0; r < 3; ++r) EXPECT_EQ(together.step_count(r), at[r]);
  together.advance(4000);
  for (int r = 0; r < 3; ++r) {
    alone[r]->advance(4000);
    expect_same(together.snapshot(r), alone[r]->snapshot(), "replica " + std::to_string(r));
    EXPECT_EQ(together.step_count(r), at[r] + 4000);
    EXPECT_EQ(together.rebuild_count(r), alone[r]->rebuild_count());
  }
}

TEST(Ensemble, AFrozenReplicaDoesNotMove) {
  Engine ensemble(three());
  ensemble.advance(2000);
  ensemble.set_active(1, false);
  const GrainSnapshot before = ensemble.snapshot(1);
  const GrainSnapshot other = ensemble.snapshot(0);
  ensemble.advance(3000);
  expect_same(ensemble.snapshot(1), before, "frozen replica");
  EXPECT_NE(ensemble.snapshot(0).position[0][2], other.position[0][2]) << "the others go on";
  // Its clock stood still: thawed, it goes on from its own step as it would alone.
  EXPECT_EQ(ensemble.step_count(1), 2000);
  EXPECT_EQ(ensemble.step_count(0), 5000);
  ensemble.set_active(1, true);
  ensemble.advance(1000);
  Engine alone(three()[1]);
  alone.advance(3000);
  EXPECT_EQ(ensemble.step_count(1), 3000);
  expect_same(ensemble.snapshot(1), alone.snapshot(), "thawed replica");
}

// On a fixed rebuild interval each replica counts its own steps; a frozen one's count stands
// still, so it must not be rebuilt at every step because it was frozen on a due step.
TEST(Ensemble, AFrozenReplicaIsNotRebuiltOnAFixedInterval) {
  std::vector<SystemSpec> specs(2, testing::empty_system());
  for (SystemSpec& s : specs) {
    s.gravity = {0, 0, -9.81};
    s.rebuild_every = 10;
    for (int k = 0; k < 5; ++k)
      s.grains.push_back(testing::grain(k, 0.01, {-0.2 + 0.05 * k, 0, 0}));
  }
  Engine ensemble(specs);
  ensemble.advance(9);  // the next step, the tenth, is due
  ensemble.set_active(1, false);
  ensemble.advance(20);
  EXPECT_EQ(ensemble.rebuild_count(0), 2);
  EXPECT_EQ(ensemble.rebuild_count(1), 0);
  ensemble.set_active(1, true);
  ensemble.advance(1);  // its own tenth step
  EXPECT_EQ(ensemble.rebuild_count(1), 1);
}

// One replica made to blow up in each way the watch knows, the others untouched: it is frozen
// where the watch saw it, advance says so once all the steps are done, and the other two end
// bitwise where they end alone.
TEST(Ensemble, AReplicaThatBlowsUpIsFrozenWhileTheOthersGoOnAsAlone) {
  struct Case {
    const char* what;
    BlowUpCause cause;
    Vec3d position, velocity;  // given to one grain of replica 1
  };
  const double nan = std::nan("");
  // A NaN speed; a grain put almost onto another (a contact at 0.8 of the radius, past
  // max_overlap = 0.5); a grain sent out of the open top of the domain at 20 m/s.
  for (const Case& c :
       {Case{"NaN", BlowUpCause::non_finite, {0.04, 0.04, 0.2}, {nan, 0, 0}},
        Case{"deep contact", BlowUpCause::overlap, {0, 0, 0}, {0, 0, 0}},
        Case{"outside", BlowUpCause::outside_domain, {0.04, 0.04, 0.28}, {0, 0, 20}}}) {
    SCOPED_TRACE(c.what);
    const std::vector<SystemSpec> specs = three();
    Engine ensemble(specs);
    Engine alone0(specs[0]), alone2(specs[2]);
    ensemble.advance(3000);
    alone0.advance(3000);
    alone2.advance(3000);
    const GrainSnapshot s1 = ensemble.snapshot(1);
    const std::int64_t victim = s1.id[7];
    GrainMove move{victim, c.position, c.velocity};
    if (c.cause == BlowUpCause::overlap) {
      // Onto grain 8 of the replica, 0.2 of the smaller radius apart centre to centre.
      const double r = std::min(s1.radius[7], s1.radius[8]);
      move.position = {s1.position[8][0] + 0.2 * r, s1.position[8][1], s1.position[8][2]};
    }
    ensemble.relocate(1, {move});
    std::vector<ReplicaFailure> failed;
    try {
      ensemble.advance(4000);
    } catch (const ReplicaBlowUps& e) {
      failed = e.failures;
    }
    ASSERT_EQ(failed.size(), 1u) << "one replica blew up";
    const ReplicaFailure& f = failed[0];
    EXPECT_EQ(f.replica, 1);
    EXPECT_EQ(f.cause, c.cause) << f.message;
    EXPECT_NE(std::find(f.ids.begin(), f.ids.end(), victim), f.ids.end()) << f.message;
    EXPECT_NE(f.message.find("replica 1"), std::string::npos) << f.message;
    EXPECT_GT(f.step, 3000);
    EXPECT_LT(f.step, 3000 + 200) << "seen within two health checks";
    EXPECT_EQ(f.state.id.size(), s1.id.size());
    // Frozen where it was seen, while the others went on.
    EXPECT_NO_THROW(ensemble.advance(2000));
    alone0.advance(6000);
    alone2.advance(6000);
    expect_same(ensemble.snapshot(0), alone0.snapshot(), "replica 0");
    expect_same(ensemble.snapshot(2), alone2.snapshot(), "replica 2");
    const GrainSnapshot now = ensemble.snapshot(1);
    long moved = 0;
    for (size_t i = 0; i < now.id.size(); ++i)
      for (int a = 0; a < 3; ++a)
        moved += !(now.position[i][a] == f.state.position[i][a] ||
                   (std::isnan(now.position[i][a]) && std::isnan(f.state.position[i][a])));
    EXPECT_EQ(moved, 0) << "the failed replica moved after it was frozen";
    EXPECT_EQ(ensemble.step_count(1), f.step) << "its clock stopped with it";
    EXPECT_EQ(ensemble.step_count(0), 9000);
    EXPECT_THROW(ensemble.set_active(1, true), std::logic_error);
    EXPECT_THROW(ensemble.add_grains(1, newcomers()), SimulationError);
  }
}

// The protocol's small readback (insertion and re-injection) is the snapshot's ids, positions
// and velocities of that replica, to the bit.
TEST(Ensemble, AReplicasKinematicsAreItsSnapshots) {
  Engine ensemble(three());
  ensemble.advance(3000);
  for (int r = 0; r < 3; ++r) {
    const GrainSnapshot s = ensemble.snapshot(r);
    const GrainKinematics k = ensemble.motion(r);
    EXPECT_EQ(k.time, s.time);
    EXPECT_EQ(k.id, s.id);
    EXPECT_EQ(k.position, s.position);
    EXPECT_EQ(k.velocity, s.velocity);
  }
}

TEST(Ensemble, ReplicasMustShareWhatTheArraysShare) {
  std::vector<SystemSpec> specs = three();
  specs[1].domain.max[0] = 0.09;
  try {
    Engine e(specs);
    FAIL() << "replicas with different domains were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("replica 1: the domain"), std::string::npos) << e.what();
  }
  specs = three();
  specs[2].walls.pop_back();
  EXPECT_THROW(Engine e(specs), std::invalid_argument);
  specs = three();
  specs[2].grain_material.friction = 0;
  EXPECT_THROW(Engine e(specs), std::invalid_argument);
}

// A force pass laid out with several vector lanes per grain (run.gather_lanes) sums a grain's
// owned slots, reverse slots and wall features in another order: the same forces and wall
// springs to round-off (three steps on, the states differ by the round-off of the first
// step's sums; on the H200 the springs differed in their last digits). On a host backend the
// lanes run one after the other, on a GPU in parallel. A host backend's default layout also
// runs the pair pass by owner (PairForcesByOwner), so there block 64 with one lane checks that
// pass against the one with a slot per work item.
TEST(LaunchShape, LanesSumTheForcesOfOneThreadPerGrain) {
  const SystemSpec base = hopper(0.03, 9.81, 1e8, 5e-6, 1);
  Engine flowing(base);
  flowing.advance(50000);  // a pile on the floor and its rim, grains falling through
  const EngineState state = flowing.save_state();
  struct Shape {
    int block, lanes;
  };
  for (const Shape shape : {Shape{64, 1}, Shape{64, 4}, Shape{128, 8}, Shape{32, 32}}) {
    SystemSpec s = base;
    s.device_block = shape.block;
    s.gather_lanes = shape.lanes;
    const std::string what =
        "block " + std::to_string(shape.block) + ", lanes " + std::to_string(shape.lanes);
    Engine one(base, state), laned(s, state);
    EXPECT_EQ(laned.launch_shape().lanes, shape.lanes);
    one.advance(3);
    laned.advance(3);
    const GrainSnapshot a = one.snapshot(), b = laned.snapshot();
    ASSERT_EQ(a.id, b.id) << what;
    double f_max = 0, t_max = 0;
    for (size_t i = 0; i < a.id.size(); ++i)
      for (int k = 0; k < 3; ++k) {
        f_max = std::max(f_max, std::abs(a.force[i][k]));
        t_max = std::max(t_max, std::abs(a.torque[i][k]));
      }
    ASSERT_GT(t_max, 0) << "the comparison needs friction torques";
    // A grain sums about 20 terms of at most a few f_max: a few hundred units of round-off.
    const double tol = roundoff(1e-13);
    long off = 0;
    for (size_t i = 0; i < a.id.size(); ++i)
      for (int k = 0; k < 3; ++k) {
        off += std::abs(a.force[i][k] - b.force[i][k]) > tol * f_max;
        off += std::abs(a.torque[i][k] - b.torque[i][k]) > tol * t_max;
      }
    EXPECT_EQ(off, 0) << what << ": force or torque components beyond round-off";
    const auto ca = sorted_pairs(one.contacts()), cb = sorted_pairs(laned.contacts());
    ASSERT_EQ(ca.size(), cb.size()) << what;
    int walls = 0;
    double spring_max = 0;
    for (const ContactRecord& c : ca)
      for (int a = 0; a < 3; ++a)
        if (c.id_b < 0) spring_max = std::max(spring_max, std::abs(c.tangential_spring[a]));
    ASSERT_GT(spring_max, 0) << what << ": the comparison needs loaded wall springs";
    long springs_off = 0;
    for (size_t k = 0; k < ca.size(); ++k) {
      if (ca[k].id_b >= 0) continue;
      ++walls;
      ASSERT_EQ(ca[k].id_a, cb[k].id_a) << what;
      ASSERT_EQ(ca[k].wall, cb[k].wall) << what;
      for (int c = 0; c < 3; ++c)
        springs_off +=
            std::abs(ca[k].tangential_spring[c] - cb[k].tangential_spring[c]) > tol * spring_max;
    }
    EXPECT_EQ(springs_off, 0) << what << ": wall spring components beyond round-off";
    EXPECT_GE(walls, 10) << what << ": the comparison needs wall contacts";
  }
}

// The order of a grain's sums depends on the lane count alone: with lanes, each replica of an
// ensemble still evolves bitwise as it does alone (with the same lanes).
TEST(LaunchShape, WithLanesEveryReplicaStillEvolvesBitwiseAsAlone) {
  std::vector<SystemSpec> specs = three();
  for (SystemSpec& s : specs) {
    s.device_block = 64;
    s.gather_lanes = 4;
  }
  Engine ensemble(specs);
  ensemble.advance(6000);
  for (int r = 0; r < 3; ++r) {
    Engine alone(specs[r]);
    alone.advance(6000);
    expect_same(ensemble.snapshot(r), alone.snapshot(), "replica " + std::to_string(r));
  }
  specs[1].gather_lanes = 8;
  EXPECT_THROW(Engine e(specs), std::invalid_argument) << "replicas share one layout";
}

// Allocations counted through the Kokkos Tools callback while a CountAllocations lives
// (testing::ScopedToolCallback).
long allocations_seen = 0;
Kokkos::Tools::allocateDataFunction chained_allocate = nullptr;
void count_allocation(const Kokkos::Tools::SpaceHandle space, const char* label, const void* ptr,
                      const std::uint64_t size) {
  ++allocations_seen;
  if (chained_allocate) chained_allocate(space, label, ptr, size);
}
struct CountAllocations : testing::ScopedToolCallback<Kokkos::Tools::allocateDataFunction> {
  CountAllocations()
      : ScopedToolCallback(
            &count_allocation, Kokkos::Tools::Experimental::get_callbacks().allocate_data,
            &Kokkos::Tools::Experimental::set_allocate_data_callback, chained_allocate) {}
};

TEST(Ensemble, AFillInBatchesAllocatesAtFewOfThem) {
  // A silo fills in dozens of batches. An array that must grow grows by half again
  // (grown_extent) and the upload stage is kept, so most batches allocate nothing; on a GPU
  // each allocation is a driver call and each free waits for the device. Before, every batch
  // made about 18 (the stage and the per-grain sort and list arrays grown to the count).
  SystemSpec s = testing::empty_system();
  s.domain.min = {0, 0, 0};
  s.domain.max = {0.2, 0.2, 0.62};
  s.max_grain_diameter = 0.01;
  auto batch = [](int k) {
    std::vector<GrainSpec> g;
    for (int i = 0; i < 10; ++i)
      g.push_back(testing::grain(10 * k + i, 0.01, {0.01 + 0.02 * i, 0.1, 0.01 + 0.015 * k}));
    return g;
  };
  s.grains = batch(0);
  Engine eng(s);
  const int batches = 40;
  int allocating = 0;
  {
    const CountAllocations counting;
    for (int k = 1; k < batches; ++k) {
      const long before = allocations_seen;
      eng.add_grains(batch(k));
      eng.advance(10);
      allocating += allocations_seen > before;
    }
  }
  // The counting itself works: the first batches must grow the arrays.
  ASSERT_GT(allocations_seen, 0) << "the allocation callback never fired";
  // Measured 10 of 39: every array follows grown_extent, and each of the two neighbour lists
  // (the last build's is kept for the next) grows at batches of its own.
  EXPECT_LE(allocating, (batches - 1) / 2) << "of " << batches - 1 << " batches";
  // Nothing lost in the moves: every grain where it was put (no forces: 2 cm apart, no g).
  const GrainSnapshot snap = eng.snapshot();
  ASSERT_EQ(snap.id.size(), static_cast<size_t>(10 * batches));
  for (size_t n = 0; n < snap.id.size(); ++n) {
    const long k = snap.id[n] / 10, i = snap.id[n] % 10;
    // To round-off: a fifth of them come back one unit in the last place off.
    EXPECT_NEAR(snap.position[n][0], 0.01 + 0.02 * i, roundoff(1e-15)) << "grain " << snap.id[n];
    EXPECT_NEAR(snap.position[n][2], 0.01 + 0.015 * k, roundoff(1e-15)) << "grain " << snap.id[n];
  }
}

}  // namespace
}  // namespace silodem
