// A sweep's points.csv pools what every replica counted: finished, blown up, failed or
// interrupted. The replicas' files are written here by hand (as the runs leave them), so that
// each case is exact and cheap; tests/cli/check_cli.py (sweep) makes a real blow-up.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "host/analysis.hpp"
#include "host/csv_table.hpp"
#include "host/sweep.hpp"

namespace silodem {
namespace {

namespace fs = std::filesystem;

struct Replica {
  enum Kind { finished, blown_up, failed, interrupted } kind = finished;
  std::vector<long> counted;  // sizes of its counted avalanches (its first, uncounted, added)
};

class SweepTables : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) / "silodem_sweep_tables";
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // Four points that vary pi2 and pi3 together (the fit needs both), three replicas of three
    // avalanches each: a target of 9 per point.
    std::ofstream(dir_ / "sweep.toml") << fmt::format(
        "[sweep]\nbase = \"{}/tests/cli/tiny_silo.toml\"\nreplicas = 3\n"
        "avalanches_per_point = 9\n[[axis]]\n"
        "keys = [\"scene.orifice_diameter\", \"scene.gravity\"]\n"
        "values = [[0.02, 98.1], [0.025, 150], [0.03, 120], [0.035, 130]]\n",
        SILODEM_SOURCE_DIR);
    plan_ = load_sweep((dir_ / "sweep.toml").string(), {});
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path replica(size_t k, int r) const {
    return dir_ / "out" / "points" / fmt::format("p{:04d}", k) / fmt::format("r{}", r);
  }

  // What a run leaves: avalanches.csv (with the avalanches counted so far), then the file that
  // says how it ended.
  void write(size_t k, int r, const Replica& rep, long blowup_says = -1) const {
    const fs::path d = replica(k, r);
    fs::remove_all(d);  // a replica written again is only what it says now
    fs::create_directories(d);
    std::ofstream csv(d / "avalanches.csv");
    csv << "index,size,t_start,t_clog,duration,flow_rate,counted\n";
    csv << "0,17,0.1,0.2,0.1,170,false\n";  // the first, not counted: never pooled
    for (size_t i = 0; i < rep.counted.size(); ++i)
      csv << fmt::format("{},{},1,2,0.5,{},true\n", i + 1, rep.counted[i], 2.0 * rep.counted[i]);
    csv.close();
    const double pi2 = plan_.points[k].pi2, pi3 = plan_.points[k].pi3;
    switch (rep.kind) {
      case Replica::finished:
        std::ofstream(d / "summary.json") << fmt::format(
            R"({{"complete": true, "wall_seconds": 1.5, "simulated_time": 3.0, "pi2": {:.17g},
                "pi3": {:.17g}, "backend": "OpenMP", "n_avalanches": {}}})",
            pi2, pi3, rep.counted.size());
        break;
      case Replica::blown_up:
        std::ofstream(d / "blowup.json")
            << fmt::format(R"({{"cause": "overlap", "step": 1234, "avalanches_counted": {}}})",
                           blowup_says >= 0 ? blowup_says : static_cast<long>(rep.counted.size()));
        break;
      case Replica::failed:
        std::ofstream(d / "failed.json") << R"({"exit_status": 1})";
        std::ofstream(d / "checkpoint.h5") << "";
        break;
      case Replica::interrupted:
        std::ofstream(d / "checkpoint.h5") << "";
        break;
    }
  }

  NumericTable table() const {
    write_sweep_tables(plan_, (dir_ / "out").string());
    return read_numeric_csv((dir_ / "out" / "points.csv").string(), {}, {});
  }

  fs::path dir_;
  SweepPlan plan_;
};

// Mean and standard error computed here, apart from the program's statistics.
struct Expected {
  double n = 0, mean = 0, stderr_ = 0;
};
Expected expected(const std::vector<Replica>& reps) {
  std::vector<double> x;
  for (const Replica& r : reps)
    for (long s : r.counted) x.push_back(static_cast<double>(s));
  Expected e;
  e.n = static_cast<double>(x.size());
  for (double v : x) e.mean += v / e.n;
  double ss = 0;
  for (double v : x) ss += (v - e.mean) * (v - e.mean);
  e.stderr_ = std::sqrt(ss / (e.n - 1) / e.n);
  return e;
}

TEST_F(SweepTables, FailedReplicasKeepWhatTheyCountedAndTheFitWarnsOfThePoint) {
  std::mt19937_64 rng(33);
  std::geometric_distribution<long> sizes(0.05);  // <s> about 19, as in a clogging silo
  auto draw = [&](int n) {
    std::vector<long> v;
    for (int i = 0; i < n; ++i) v.push_back(sizes(rng));
    return v;
  };
  // Point 0: every replica finished its share. Point 1: replica 1 blew up after 2 of its 3.
  // Point 2: one blew up before its first counted avalanche, one failed (exit status) after 1,
  // one was interrupted after 2. Point 3: every replica blew up with nothing counted.
  const std::vector<std::vector<Replica>> points = {
      {{Replica::finished, draw(3)}, {Replica::finished, draw(3)}, {Replica::finished, draw(3)}},
      {{Replica::finished, draw(3)}, {Replica::blown_up, draw(2)}, {Replica::finished, draw(3)}},
      {{Replica::blown_up, {}}, {Replica::failed, draw(1)}, {Replica::interrupted, draw(2)}},
      {{Replica::blown_up, {}}, {Replica::blown_up, {}}, {Replica::blown_up, {}}}};
  for (size_t k = 0; k < points.size(); ++k)
    for (int r = 0; r < 3; ++r) write(k, r, points[k][r]);
  const NumericTable t = table();
  ASSERT_EQ(t.rows(), 4u);
  auto col = [&](const char* c, size_t k) { return t.column.at(c).at(k); };
  const double want_done[] = {3, 2, 0, 0}, want_failed[] = {0, 1, 2, 3},
               from_failed[] = {0, 2, 1, 0};
  for (size_t k = 0; k < 4; ++k) {
    SCOPED_TRACE(fmt::format("point {}", k));
    const Expected e = expected(points[k]);
    EXPECT_EQ(col("n_avalanches", k), e.n);
    EXPECT_EQ(col("avalanches_target", k), 9);
    EXPECT_EQ(col("replicas_done", k), want_done[k]);
    EXPECT_EQ(col("replicas_failed", k), want_failed[k]);
    EXPECT_EQ(col("n_avalanches_failed", k), from_failed[k]);
    EXPECT_EQ(col("complete", k), k == 0 ? 1 : 0);
    if (e.n > 0) {
      EXPECT_NEAR(col("mean_avalanche", k), e.mean, 1e-12 * e.mean);
      EXPECT_NEAR(col("stderr_avalanche", k), e.stderr_, 1e-12 * e.stderr_);
      // Each avalanche lasted 0.5 s: the pooled flow rate is the sizes over the durations.
      EXPECT_NEAR(col("mean_flow_rate", k), e.mean / 0.5, 1e-12 * e.mean);
    } else {
      EXPECT_TRUE(std::isnan(col("mean_avalanche", k)));
    }
    // From the point's scene where no replica finished (points 2 and 3).
    EXPECT_NEAR(col("pi2", k), plan_.points[k].pi2, 1e-15);
    EXPECT_NEAR(col("pi3", k), 1500 * t.column.at("scene.gravity")[k] * 0.01 / 1e8, 1e-18);
  }
  // The fit takes the three points with avalanches, warns of the two short ones by line, and
  // says why the fourth cannot enter.
  std::vector<std::string> left_out, incomplete;
  const std::string csv = (dir_ / "out" / "points.csv").string();
  const std::vector<LawPoint> pts = read_law_points(csv, &left_out, nullptr, &incomplete);
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_NEAR(pts[1].mean_avalanche, expected(points[1]).mean, 1e-12 * pts[1].mean_avalanche);
  ASSERT_EQ(incomplete.size(), 2u);
  EXPECT_EQ(incomplete[0], csv + ":3 (complete = 0: 8 of 9 counted avalanches, 1 replica failed)");
  EXPECT_EQ(incomplete[1], csv + ":4 (complete = 0: 3 of 9 counted avalanches, 2 replicas failed)");
  ASSERT_EQ(left_out.size(), 1u);
  EXPECT_NE(left_out[0].find(csv + ":5 (complete = 0, no counted avalanche"), std::string::npos)
      << left_out[0];
  const LawFit f = fit_scaling_law(pts, 2);
  EXPECT_EQ(f.n_points, 3);
}

// A finished point's files must agree; so must a blown-up replica's list and its blowup.json,
// or the point would pool a list cut short without a trace.
TEST_F(SweepTables, ABlownUpReplicaWhoseListIsCutShortIsRefused) {
  for (size_t k = 0; k < 4; ++k)
    for (int r = 0; r < 3; ++r) write(k, r, {Replica::finished, {5, 7, 9}});
  write(1, 2, {Replica::blown_up, {4}}, 3);
  try {
    table();
    ADD_FAILURE() << "pooled a list shorter than its blowup.json says";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find((replica(1, 2) / "avalanches.csv").string() + ": 1 counted avalanches, "
                                                                      "but its blowup.json says 3"),
              std::string::npos)
        << what;
  }
}

// Every replica finished, but one stopped short of its share (a flow that never clogged): the
// point is short of its 9 and says so, pooled all the same.
TEST_F(SweepTables, APointShortOfItsTargetIsIncomplete) {
  for (size_t k = 0; k < 4; ++k)
    for (int r = 0; r < 3; ++r) write(k, r, {Replica::finished, {5, 7, 9}});
  write(2, 0, {Replica::finished, {6}});
  const NumericTable t = table();
  EXPECT_EQ(t.column.at("complete")[2], 0);
  EXPECT_EQ(t.column.at("n_avalanches")[2], 7);
  EXPECT_EQ(t.column.at("replicas_failed")[2], 0);
  EXPECT_EQ(t.column.at("complete")[1], 1);
}

}  // namespace
}  // namespace silodem
