// `silodem sweep`: a base silo scene, axes over any of its keys and replicas per point; every
// run is a child `silodem run` (or `silodem resume`) in its own directory, so a sweep killed
// at any moment resumes by rerunning the same command (issue 6).
#pragma once

#include <string>
#include <vector>

namespace silodem {

struct SweepAxis {
  std::string key;                  // a scene key, as for --set: "scene.orifice_diameter"
  std::vector<std::string> values;  // TOML literals
  // The [[axis]] table it came from ("axis[2]"). An axis over several keys (keys = [...]) gives
  // one SweepAxis per key, all with the same `where`; they advance together, as one axis of
  // the product, so that a sweep can take chosen combinations (g, E, rho) instead of a grid.
  std::string where;
  // Replicas of the points at each value (one axis at most); empty: sweep.replicas. Points
  // whose avalanches last longer get more replicas, so that an ensemble's members finish
  // together instead of waiting for one point's long serial chain.
  std::vector<int> replicas;
};

struct SweepPlan {
  std::string source;              // the sweep file
  std::string base_path;           // the base scene, absolute
  std::vector<std::string> fixed;  // [sweep.set]: overrides for every point
  // The points are the Cartesian product of the [[axis]] tables, the last fastest (the keys of
  // one table move together).
  std::vector<SweepAxis> axes;
  int replicas = 1;    // per point, unless an axis gives them per value
  int dim = 2;         // of the base scene: 2 (silo_quasi2d) or 3 (silo3d)
  long base_seed = 1;  // replica r of point k runs with seed base_seed + 1000 k + r
  // > 0: the counted avalanches of each point, shared by its replicas (the first ones get one
  // more where they do not divide evenly); 0: each replica runs protocol.avalanches.
  long avalanches_per_point = 0;
  // One entry per point: the axis values and the full override list (without the seed and the
  // replica's share of the avalanches).
  struct Point {
    std::vector<std::string> values;
    std::vector<std::string> overrides;
    int replicas = 1;
    // From the point's scene, so that the table and --dry-run need no finished run: its
    // counted avalanches over all its replicas (the target that `complete` is judged by), its
    // groups (a point whose replicas all blew up has no summary.json to read them from), and
    // its settle threshold in J and over N m g d.
    long avalanches_target = 0;
    double pi2 = 0, pi3 = 0;
    double settle_kinetic_energy = 0, settle_per_weight = 0;
  };
  std::vector<Point> points;

  size_t run_count() const;
  // What replica r of point k runs: the point's overrides, its seed and its avalanches.
  std::vector<std::string> run_overrides(size_t point, int replica) const;
  // Its share of avalanches_per_point (0 when that is not set).
  long avalanches_of(size_t point, int replica) const;
};

// Reads and checks a sweep file: every point's scene is parsed (so a bad key or value fails
// here, naming the point), and must be a silo scene.
SweepPlan load_sweep(const std::string& path, const std::vector<std::string>& extra_overrides);

// The plan in words: base, replicas, seeds, and one line per point.
std::string describe_sweep(const SweepPlan& plan);

struct SweepOptions {
  std::string out_dir;
  int jobs = 1;                  // runs at a time (child processes)
  int threads_per_job = 0;       // OMP_NUM_THREADS of each child; 0: cores / jobs
  double checkpoint_every = 60;  // wall seconds, passed to each run
  bool quiet = false;
  // > 0: runs go, up to this many at a time, into one ensemble (silodem ensemble): one child
  // process and one set of device arrays for many runs, for a GPU. Its members checkpoint and
  // resume as single runs do.
  int ensemble = 0;
  // Wall seconds between the lines on how each running ensemble stands (its progress.json).
  double progress_every = 30;
  std::string self;  // the silodem executable
};

// The ranks of an MPI launch (mpirun -n K silodem sweep ...): MPI is initialised only when
// the process was started by an MPI launcher (and the build has MPI); otherwise one rank.
// Run k (counting the runs over points, then their replicas) belongs to rank k mod K; rank 0
// writes the tables.
class SweepRanks {
 public:
  SweepRanks(int& argc, char**& argv, bool join);
  ~SweepRanks();
  SweepRanks(const SweepRanks&) = delete;
  SweepRanks& operator=(const SweepRanks&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }
  void barrier() const;
  int max(int v) const;  // over all ranks
  // Started by an MPI launcher with several ranks, in a build without MPI: every rank would
  // run every point, so run_sweep refuses.
  int launched_without_mpi() const { return launched_without_mpi_; }

 private:
  int rank_ = 0, size_ = 1;
  bool mpi_ = false;
  int launched_without_mpi_ = 0;  // the launcher's rank count
};

// Runs (or resumes) every replica of every point, then writes DIR/points.csv and
// DIR/sweep.h5. Exit status: 0 all complete; 3 some point stopped early (its row says
// so); 1 a run failed (blew up, or exited with an error: DIR/points/pK/rR/failed.json says
// how, until a rerun of the sweep runs it again); 130/143 interrupted (rerun the same command
// to resume).
int run_sweep(const SweepPlan& plan, const SweepOptions& options,
              const SweepRanks* ranks = nullptr);

// Only the gathering: DIR/points.csv and DIR/sweep.h5. Each point pools the counted avalanches
// of every replica that has an avalanches.csv: finished, blown up (blowup.json) or failed
// (failed.json) with the avalanches it counted before it stopped, or interrupted with those
// of its last checkpoint. complete = 1 only for a point that reached its target with every
// replica finished and none failed.
void write_sweep_tables(const SweepPlan& plan, const std::string& out_dir);

}  // namespace silodem
