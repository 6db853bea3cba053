// The protocol state machine on a scripted fake of the device: every edge, the caps, the
// statistics.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>

#include "host/protocol.hpp"

namespace silodem {
namespace {

// A device whose crossings happen at scripted steps, whose kinetic energy is a scripted
// function of the step, and which fits at most `room` grains.
class FakeDevice : public ProtocolDevice {
 public:
  double dt = 1e-3;
  long now = 0;
  long grains = 0;
  long room = 1 << 30;
  std::vector<long> crossings;  // steps of downward crossings, sorted
  std::function<double(long)> ke = [](long) { return 0.0; };
  bool open = false, perturbing = false;
  std::vector<std::pair<long, bool>> perturb_log;  // (step, active)
  long open_step = -1;
  long advanced_chunks = 0;
  long align = 1;  // every chunk must end on a multiple of this
  std::vector<Avalanche> clogs;

  long step() const override { return now; }
  double timestep() const override { return dt; }
  void advance(long n) override {
    ASSERT_GT(n, 0);
    now += n;
    ++advanced_chunks;
    ASSERT_EQ(now % align, 0) << "a chunk ended off the grid";
  }
  SiloCounters counters() const override {
    SiloCounters c;
    for (long s : crossings)
      if (s <= now) {
        ++c.crossings_down;
        c.last_crossing_step = s;
      }
    return c;
  }
  double kinetic_energy() const override { return ke(now); }
  std::function<double(long)> orifice_ke = [](long) { return 1.0; };
  double orifice_kinetic_energy() const override { return orifice_ke(now); }
  long grain_count() const override { return grains; }
  long insert(long count) override {
    const long n = std::min(count, room - grains);
    grains += n;
    return n;
  }
  void set_orifice_open(bool o) override {
    open = o;
    open_step = now;
  }
  void set_perturbation(bool a) override {
    perturbing = a;
    perturb_log.push_back({now, a});
  }
  // The k-th perturbation to end (from 1) reports k / 100 r, 10 k weights and k mm.
  PerturbationRecord perturbation_record() const override {
    const long k = std::count_if(perturb_log.begin(), perturb_log.end(),
                                 [](const std::pair<long, bool>& e) { return !e.second; });
    return {true, 0.01 * k, 10.0 * k, 1e-3 * k};
  }
  void reinject() override {}
  std::vector<std::pair<long, double>> gravity_log;  // (step, g)
  void set_gravity(double g) override { gravity_log.push_back({now, g}); }
  void on_clog(const Avalanche& a) override { clogs.push_back(a); }
  std::string motion;  // what describe_kinetic_energy says
  std::string describe_kinetic_energy() const override { return motion; }

  // Crossings every `every` steps in [from, to).
  void flow(long from, long to, long every) {
    for (long s = from; s < to; s += every) crossings.push_back(s);
    std::sort(crossings.begin(), crossings.end());
  }
};

ProtocolParams params() {
  ProtocolParams p;
  p.avalanches = 3;
  p.t_wait = 0.1;    // 100 steps
  p.t_pert = 0.05;   // 50 steps
  p.t_relax = 0.02;  // 20 steps
  p.grain_count = 100;
  p.fill_batch = 30;
  p.fill_interval = 0.01;  // 10 steps
  p.settle_kinetic_energy = 1e-9;
  p.settle_check_interval = 0.005;
  p.check_interval = 0.004;
  p.max_avalanche_time = 5;
  return p;
}

void run_to_end(Protocol& proto, long guard = 100000) {
  while (proto.advance() && --guard > 0) {
  }
  ASSERT_GT(guard, 0) << "protocol did not finish";
}

// Early clog confirmation: the avalanche is the same, found as soon as the grains over the
// orifice are at rest (and no grain has crossed for a check interval), not t_wait later;
// while they still move, the protocol waits t_wait as before.
TEST(Protocol, AnEnsemblesStatesAreDescribedInProtocolOrder) {
  const nlohmann::json states = {{"relax", 1}, {"flow", 2}, {"fill", 3}, {"blown_up", 1}};
  EXPECT_EQ(describe_states(states), "fill 3, flow 2, relax 1, blown_up 1");
  EXPECT_EQ(describe_states(nlohmann::json::object()), "");
  EXPECT_EQ(describe_states(nlohmann::json()), "");  // an older progress.json has none
}

TEST(Protocol, EarlyClogConfirmationOnceTheOrificeIsAtRest) {
  for (bool at_rest : {true, false}) {
    FakeDevice dev;
    dev.ke = [](long s) { return s < 200 ? 1.0 : 1e-12; };
    ProtocolParams p = params();
    p.early_clog_kinetic_energy = 1e-6;
    Protocol proto(p, dev);
    while (proto.state() != ProtocolState::flow) proto.advance();
    const long t0 = dev.open_step;
    dev.flow(t0 + 10, t0 + 70, 5);  // 12 crossings, last at t0 + 65
    // The grains over the orifice come to rest 30 steps after the last crossing (or never).
    dev.orifice_ke = [&](long s) { return at_rest && s >= t0 + 95 ? 1e-8 : 1e-3; };
    while (dev.clogs.empty()) proto.advance();
    EXPECT_EQ(dev.clogs[0].size, 12);
    EXPECT_DOUBLE_EQ(dev.clogs[0].t_clog, (t0 + 65) * dev.dt);
    if (at_rest) {
      // At the first check (4 steps apart) at or after rest, 30 of the 100 steps of t_wait.
      EXPECT_GE(dev.now, t0 + 95);
      EXPECT_LT(dev.now, t0 + 95 + 4);
      EXPECT_EQ(proto.early_clogs(), 1);
    } else {
      EXPECT_EQ(dev.now, t0 + 65 + 100);
      EXPECT_EQ(proto.early_clogs(), 0);
    }
  }
}

TEST(Protocol, FullCycleThroughEveryState) {
  FakeDevice dev;
  // Settles at step 200; the orifice opens at the first settle check after that.
  dev.ke = [](long s) { return s < 200 ? 1.0 : 1e-12; };
  Protocol proto(params(), dev);
  EXPECT_EQ(proto.state(), ProtocolState::fill);
  while (proto.state() == ProtocolState::fill) proto.advance();
  EXPECT_EQ(dev.grains, 100);  // four batches of at most 30
  EXPECT_EQ(proto.state(), ProtocolState::settle);
  while (proto.state() == ProtocolState::settle) proto.advance();
  EXPECT_EQ(proto.state(), ProtocolState::flow);
  EXPECT_TRUE(dev.open);
  const long t0 = dev.open_step;
  EXPECT_GE(t0, 200);
  EXPECT_EQ(t0 % 5, 0);  // at a settle check
  // Avalanche 0: 12 grains, then a clog. Every later window gets its own crossings.
  dev.flow(t0 + 10, t0 + 70, 5);  // 12 crossings, last at t0 + 65
  while (dev.clogs.empty()) proto.advance();
  const Avalanche a0 = dev.clogs[0];
  EXPECT_EQ(a0.size, 12);
  EXPECT_FALSE(a0.counted);  // the first avalanche after the first opening
  EXPECT_DOUBLE_EQ(a0.t_start, t0 * dev.dt);
  EXPECT_DOUBLE_EQ(a0.t_clog, (t0 + 65) * dev.dt);
  EXPECT_NEAR(a0.flow_rate, 12 / (65 * dev.dt), 1e-9);
  EXPECT_EQ(dev.now, t0 + 65 + 100);  // confirmed exactly t_wait after the last crossing
  EXPECT_EQ(proto.state(), ProtocolState::perturb);
  ASSERT_EQ(dev.perturb_log.size(), 1u);
  EXPECT_TRUE(dev.perturb_log[0].second);
  // Perturbation: 50 steps; relaxation: 20; then counting resumes.
  const long p0 = dev.now;
  while (proto.state() == ProtocolState::perturb) proto.advance();
  EXPECT_EQ(dev.now, p0 + 50);
  EXPECT_FALSE(dev.perturbing);
  EXPECT_EQ(proto.state(), ProtocolState::relax);
  // Crossings during relaxation are not counted.
  dev.flow(p0 + 55, p0 + 65, 2);
  while (proto.state() == ProtocolState::relax) proto.advance();
  EXPECT_EQ(dev.now, p0 + 70);
  EXPECT_EQ(proto.state(), ProtocolState::flow);
  const long f1 = dev.now;
  dev.flow(f1 + 1, f1 + 31, 3);  // 10 crossings
  while (dev.clogs.size() < 2) proto.advance();
  EXPECT_EQ(dev.clogs[1].size, 10);
  EXPECT_TRUE(dev.clogs[1].counted);
  EXPECT_DOUBLE_EQ(dev.clogs[1].t_start, f1 * dev.dt);
  // Two more counted avalanches of 4 and 7, then DONE without a further perturbation.
  while (proto.state() != ProtocolState::flow) proto.advance();
  dev.flow(dev.now + 1, dev.now + 9, 2);
  while (dev.clogs.size() < 3) proto.advance();
  while (proto.state() != ProtocolState::flow) proto.advance();
  dev.flow(dev.now + 1, dev.now + 15, 2);
  run_to_end(proto);
  EXPECT_EQ(proto.state(), ProtocolState::done);
  ASSERT_EQ(proto.avalanches().size(), 4u);
  EXPECT_EQ(proto.avalanches()[2].size, 4);
  EXPECT_EQ(proto.avalanches()[3].size, 7);
  EXPECT_EQ(proto.counted(), 3);
  EXPECT_TRUE(proto.stop_reason().empty());
  EXPECT_EQ(dev.perturb_log.size(), 6u);  // on/off after avalanches 0, 1, 2; none after 3
  // Simulated time by state adds up to the whole run; CLOG holds t_wait per avalanche.
  const auto t = proto.state_time();
  double sum = 0;
  for (double v : t) sum += v;
  EXPECT_NEAR(sum, dev.now * dev.dt, 1e-12);
  EXPECT_NEAR(t[static_cast<int>(ProtocolState::clog)], 4 * 0.1, 1e-12);
  EXPECT_NEAR(t[static_cast<int>(ProtocolState::perturb)], 3 * 0.05, 1e-12);
  EXPECT_NEAR(t[static_cast<int>(ProtocolState::relax)], 3 * 0.02, 1e-12);
}

// On a grid of 8 steps every chunk ends on the grid and each wait ends at the first grid step
// at or after its time; the avalanches are those of the exact protocol, since no grain
// crosses while a clog waits to be confirmed.
TEST(Protocol, OnAGridEveryWaitEndsAtTheNextGridStep) {
  auto grid = [](long s) { return (s + 7) / 8 * 8; };
  FakeDevice dev;
  dev.align = 8;
  dev.ke = [](long s) { return s < 200 ? 1.0 : 1e-12; };
  ProtocolParams p = params();
  p.align_steps = 8;
  Protocol proto(p, dev);
  while (proto.state() == ProtocolState::fill) proto.advance();
  EXPECT_EQ(dev.grains, 100);
  while (proto.state() == ProtocolState::settle) proto.advance();
  const long t0 = dev.open_step;
  EXPECT_GE(t0, 200);
  dev.flow(t0 + 10, t0 + 70, 5);  // 12 crossings, last at t0 + 65
  while (dev.clogs.empty()) proto.advance();
  EXPECT_EQ(dev.clogs[0].size, 12);
  EXPECT_DOUBLE_EQ(dev.clogs[0].t_clog, (t0 + 65) * dev.dt);
  EXPECT_EQ(dev.now, grid(t0 + 65 + 100));  // t_wait, rounded up to the grid
  const long p0 = dev.now;
  while (proto.state() == ProtocolState::perturb) proto.advance();
  EXPECT_EQ(dev.now, grid(p0 + 50));  // t_pert
  const long r0 = dev.now;
  while (proto.state() == ProtocolState::relax) proto.advance();
  EXPECT_EQ(dev.now, grid(r0 + 20));  // t_relax
  const long f1 = dev.now;
  dev.flow(f1 + 1, f1 + 31, 3);  // 10 crossings
  while (dev.clogs.size() < 2) proto.advance();
  EXPECT_EQ(dev.clogs[1].size, 10);
  EXPECT_DOUBLE_EQ(dev.clogs[1].t_start, f1 * dev.dt);
  EXPECT_EQ(dev.now, grid(f1 + 28 + 100));
  // The time by state still adds up to the whole run.
  const auto t = proto.state_time();
  double sum = 0;
  for (double v : t) sum += v;
  EXPECT_NEAR(sum, dev.now * dev.dt, 1e-12);
}

TEST(Protocol, ClogDuringRelaxationRecordsAnEmptyAvalanche) {
  FakeDevice dev;
  ProtocolParams p = params();
  p.t_relax = 0.3;  // longer than t_wait: the silo can clog again before counting resumes
  p.avalanches = 2;
  p.count_first = true;
  Protocol proto(p, dev);
  while (proto.state() != ProtocolState::flow) proto.advance();
  dev.flow(dev.now + 1, dev.now + 20, 4);
  while (proto.state() != ProtocolState::relax) proto.advance();
  const long r0 = dev.now;
  dev.flow(r0 + 10, r0 + 11, 1);  // one grain falls during relaxation, then nothing
  while (proto.state() == ProtocolState::relax) proto.advance();
  ASSERT_EQ(proto.avalanches().size(), 2u);
  const Avalanche& a = proto.avalanches()[1];
  EXPECT_EQ(a.size, 0);
  EXPECT_DOUBLE_EQ(a.t_clog, (r0 + 10) * dev.dt);
  EXPECT_EQ(dev.now, r0 + 10 + 100);
  EXPECT_EQ(proto.state(), ProtocolState::done);
}

TEST(Protocol, FlowThatNeverClogsStopsAtTheCap) {
  FakeDevice dev;
  ProtocolParams p = params();
  p.max_avalanche_time = 2.0;
  Protocol proto(p, dev);
  while (proto.state() != ProtocolState::flow) proto.advance();
  const long f0 = dev.now;
  dev.flow(f0 + 1, f0 + 100000, 7);  // never a gap of t_wait
  run_to_end(proto);
  EXPECT_EQ(proto.state(), ProtocolState::done);
  EXPECT_TRUE(proto.avalanches().empty());
  EXPECT_EQ(dev.now, f0 + 2000);
  EXPECT_NE(proto.stop_reason().find("max_avalanche_time"), std::string::npos)
      << proto.stop_reason();
}

TEST(Protocol, SettleThatNeverEndsIsAnError) {
  FakeDevice dev;
  dev.ke = [](long) { return 1.0; };
  ProtocolParams p = params();
  p.settle_max_time = 0.5;
  Protocol proto(p, dev);
  try {
    run_to_end(proto);
    FAIL() << "no error";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("settle_max_time"), std::string::npos);
  }
  EXPECT_EQ(proto.state(), ProtocolState::done);
  // The error says where the energy is, as the device tells it.
  dev.now = 0;
  dev.motion = "most of it is held by grain 42";
  Protocol again(p, dev);
  try {
    run_to_end(again);
    FAIL() << "no error";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("1e-09 J: most of it is held by grain 42. Fix: raise "
                                         "protocol.settle_kinetic_energy"),
              std::string::npos)
        << e.what();
  }
}

// protocol.settle_timeout = "open": at the cap the orifice opens on the unsettled pile, the
// protocol goes on as after a settle, and the record of why survives a checkpoint.
TEST(Protocol, SettleCapOpensTheOrificeWhenAsked) {
  ProtocolParams p = params();
  p.settle_max_time = 0.5;  // 500 steps
  p.settle_open_at_cap = true;
  p.avalanches = 1;
  p.count_first = true;
  FakeDevice dev;
  dev.ke = [](long) { return 1.0; };
  dev.motion = "most of it is held by grain 42";
  Protocol proto(p, dev);
  while (proto.state() == ProtocolState::fill) proto.advance();
  const long settle_start = dev.now;
  dev.flow(settle_start + 510, settle_start + 540, 3);  // 10 grains
  while (proto.state() == ProtocolState::settle) proto.advance();
  EXPECT_EQ(proto.state(), ProtocolState::flow);
  EXPECT_TRUE(dev.open);
  // At the first settle check (every 5 steps) at or past the cap.
  EXPECT_GE(dev.open_step, settle_start + 500);
  EXPECT_LE(dev.open_step, settle_start + 505);
  EXPECT_NE(proto.unsettled().find("still 1 J after protocol.settle_max_time = 0.5 s"),
            std::string::npos)
      << proto.unsettled();
  EXPECT_NE(proto.unsettled().find("grain 42"), std::string::npos) << proto.unsettled();
  EXPECT_EQ(proto.settle_end_kinetic_energy(), 1.0);
  Protocol restored(p, dev);
  restored.restore(proto.save());
  EXPECT_EQ(restored.unsettled(), proto.unsettled());
  EXPECT_EQ(restored.settle_end_kinetic_energy(), 1.0);
  // A checkpoint written before these keys: past the settle means it settled, energy unknown.
  nlohmann::json old = proto.save();
  old.erase("unsettled");
  old.erase("settle_end_kinetic_energy");
  Protocol from_old(p, dev);
  from_old.restore(old);
  EXPECT_TRUE(from_old.unsettled().empty());
  EXPECT_TRUE(std::isnan(from_old.settle_end_kinetic_energy()));
  run_to_end(restored);
  ASSERT_EQ(restored.avalanches().size(), 1u);
  EXPECT_EQ(restored.avalanches()[0].size, 10);
  EXPECT_TRUE(restored.stop_reason().empty()) << restored.stop_reason();
  // A pile that comes to rest before the cap opens as before, with nothing recorded.
  FakeDevice calm;
  calm.ke = [](long s) { return s < 100 ? 1.0 : 0.0; };
  Protocol settled(p, calm);
  while (settled.state() != ProtocolState::flow) settled.advance();
  EXPECT_TRUE(settled.unsettled().empty());
  EXPECT_EQ(settled.settle_end_kinetic_energy(), 0.0);
}

TEST(Protocol, FillWithoutRoomIsAnError) {
  FakeDevice dev;
  dev.room = 70;
  ProtocolParams p = params();
  p.fill_max_time = 1.0;
  Protocol proto(p, dev);
  try {
    run_to_end(proto);
    FAIL() << "no error";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("70 of 100"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("grain_count"), std::string::npos);
  }
}

// protocol.fill_gravity: the fill alone runs under it, the scene's gravity from the settle on,
// and a protocol restored from a checkpoint sets the one of its state again (the engine comes
// back with the scene's).
TEST(Protocol, FillGravityHoldsWhileFillingOnly) {
  ProtocolParams p = params();
  p.fill_gravity = 9.8;
  p.gravity = 980;
  FakeDevice dev;
  dev.ke = [](long s) { return s < 100 ? 1.0 : 0.0; };
  Protocol proto(p, dev);
  proto.advance();
  ASSERT_EQ(dev.gravity_log.size(), 1u);
  EXPECT_EQ(dev.gravity_log[0], std::make_pair(0L, 9.8));
  const nlohmann::json in_fill = proto.save();
  while (proto.state() == ProtocolState::fill) proto.advance();
  ASSERT_EQ(dev.gravity_log.size(), 2u);
  EXPECT_EQ(dev.gravity_log[1].second, 980);
  EXPECT_EQ(dev.grains, p.grain_count);  // switched once the last batch was in
  while (proto.state() != ProtocolState::flow) proto.advance();
  const nlohmann::json in_flow = proto.save();
  run_to_end(proto);
  EXPECT_EQ(dev.gravity_log.size(), 2u);

  for (const auto& [saved, g] : {std::make_pair(in_fill, 9.8), std::make_pair(in_flow, 980.0)}) {
    FakeDevice again;
    Protocol resumed(p, again);
    resumed.restore(saved);
    resumed.advance();
    ASSERT_FALSE(again.gravity_log.empty());
    EXPECT_EQ(again.gravity_log[0].second, g);
  }
  // Without it, gravity is never touched.
  FakeDevice plain;
  plain.ke = dev.ke;
  Protocol untouched(params(), plain);
  run_to_end(untouched);
  EXPECT_TRUE(plain.gravity_log.empty());
}

TEST(Protocol, SaveAndRestoreContinueExactly) {
  // Two protocols on identical devices; one is saved and restored into a fresh object
  // mid-run. Both must take the same chunks and record the same avalanches.
  auto script = [](FakeDevice& d) {
    d.ke = [](long s) { return s < 100 ? 1.0 : 0.0; };
    for (long k = 0; k < 40; ++k) d.flow(300 + 400 * k, 300 + 400 * k + 11 * (k % 5 + 1), 3);
  };
  ProtocolParams p = params();
  p.avalanches = 6;
  FakeDevice a, b;
  script(a);
  script(b);
  Protocol pa(p, a);
  run_to_end(pa);
  auto pb = std::make_unique<Protocol>(p, b);
  for (int k = 0; k < 57; ++k) pb->advance();
  const nlohmann::json saved = pb->save();
  pb = std::make_unique<Protocol>(p, b);
  pb->restore(saved);
  run_to_end(*pb);
  ASSERT_EQ(pa.avalanches().size(), pb->avalanches().size());
  for (size_t k = 0; k < pa.avalanches().size(); ++k) {
    EXPECT_EQ(pa.avalanches()[k].size, pb->avalanches()[k].size);
    EXPECT_EQ(pa.avalanches()[k].t_clog, pb->avalanches()[k].t_clog);
  }
  EXPECT_EQ(a.now, b.now);
  EXPECT_EQ(a.advanced_chunks, b.advanced_chunks);
}

// Each avalanche but the first carries the record of the perturbation that started it (a
// clog during relaxation too), and a protocol saved and restored at any chunk, in the middle
// of a perturbation or of a relaxation, records the same.
TEST(Protocol, EachAvalancheCarriesThePerturbationThatStartedIt) {
  auto script = [](FakeDevice& d) {
    d.ke = [](long s) { return s < 100 ? 1.0 : 0.0; };
    for (long k = 0; k < 40; ++k) d.flow(300 + 400 * k, 300 + 400 * k + 11 * (k % 5 + 1), 3);
  };
  ProtocolParams p = params();
  p.avalanches = 5;
  p.t_relax = 0.2;  // longer than t_wait: some relaxations clog again (size 0)
  FakeDevice a;
  script(a);
  Protocol pa(p, a);
  run_to_end(pa);
  const std::vector<Avalanche>& all = pa.avalanches();
  ASSERT_GE(all.size(), 6u);
  EXPECT_FALSE(all[0].perturbation.measured);
  bool empty_one = false;
  for (size_t k = 1; k < all.size(); ++k) {
    const PerturbationRecord& r = all[k].perturbation;
    ASSERT_TRUE(r.measured) << "avalanche " << k;
    EXPECT_EQ(r.max_overlap_r, 0.01 * k);
    EXPECT_EQ(r.max_force_weights, 10.0 * k);
    EXPECT_EQ(r.mean_rise_m, 1e-3 * k);
    empty_one = empty_one || all[k].size == 0;
  }
  EXPECT_TRUE(empty_one) << "no relaxation clogged again: the script misses that case";
  long chunks = 0;
  {
    FakeDevice c;
    script(c);
    Protocol pc(p, c);
    while (pc.advance()) ++chunks;
  }
  for (long at = 1; at < chunks; at += 7) {
    FakeDevice b;
    script(b);
    auto pb = std::make_unique<Protocol>(p, b);
    for (long k = 0; k < at; ++k) pb->advance();
    const nlohmann::json saved = pb->save();
    pb = std::make_unique<Protocol>(p, b);
    pb->restore(saved);
    run_to_end(*pb);
    ASSERT_EQ(pb->avalanches().size(), all.size()) << "restored after " << at << " chunks";
    for (size_t k = 0; k < all.size(); ++k) {
      const PerturbationRecord &x = all[k].perturbation, &y = pb->avalanches()[k].perturbation;
      EXPECT_EQ(x.measured, y.measured) << k << ", restored after " << at;
      EXPECT_EQ(x.max_overlap_r, y.max_overlap_r) << k << ", restored after " << at;
      EXPECT_EQ(x.max_force_weights, y.max_force_weights) << k << ", restored after " << at;
      EXPECT_EQ(x.mean_rise_m, y.mean_rise_m) << k << ", restored after " << at;
    }
  }
}

TEST(Statistics, AgainstHandComputedValues) {
  std::vector<Avalanche> v;
  auto add = [&](long size, double duration, bool counted) {
    Avalanche a;
    a.size = size;
    a.duration = duration;
    a.counted = counted;
    v.push_back(a);
  };
  add(100, 1.0, false);  // the first one: recorded, not counted
  add(3, 0.5, true);
  add(5, 1.0, true);
  add(10, 2.0, true);
  add(2, 0.25, true);
  const AvalancheStatistics s = statistics(v);
  EXPECT_EQ(s.n, 4);
  EXPECT_DOUBLE_EQ(s.mean, 5.0);
  // Sample variance: (4 + 0 + 25 + 9) / 3 = 38/3.
  EXPECT_NEAR(s.std, std::sqrt(38.0 / 3.0), 1e-14);
  EXPECT_NEAR(s.stderr_, std::sqrt(38.0 / 3.0) / 2.0, 1e-14);
  // Grains over seconds of flow (20 / 3.75), not the mean of the avalanches' own rates
  // ((6 + 5 + 5 + 8) / 4 = 6): a long avalanche weighs by its duration.
  EXPECT_NEAR(s.mean_flow_rate, 20.0 / 3.75, 1e-14);
  v[0].counted = true;  // count_first
  EXPECT_DOUBLE_EQ(statistics(v).mean, 24.0);
  // One counted avalanche has no scatter to estimate an error from: unknown, not 0.
  v.resize(2);
  v[0].counted = false;
  const AvalancheStatistics one = statistics(v);
  EXPECT_EQ(one.n, 1);
  EXPECT_EQ(one.mean, 3.0);
  EXPECT_TRUE(std::isnan(one.std) && std::isnan(one.stderr_));
  EXPECT_EQ(mean_with_error(one.mean, one.stderr_, one.n), "3 (1 avalanche: no error)");
  EXPECT_EQ(mean_with_error(s.mean, s.stderr_, s.n), "5 +- 1.8");
}

}  // namespace
}  // namespace silodem
