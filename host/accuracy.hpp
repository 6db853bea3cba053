// `silodem accuracy`: run time against error over a grid of solver settings, for the
// materials and gravity of a scene (issue 4).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "kernels/system.hpp"

namespace silodem {

// One point of the settings grid.
struct AccuracySetting {
  double dt_over_rayleigh = 0.1;
  std::string precision = "double";  // the build's device scalar (Runtime::precision())
  double skin = 0.2;                 // grain diameters
  long rebuild_every = 0;            // 0: on displacement; N: every N steps (SystemSpec)
};

// One measured case at one setting.
struct AccuracyRow {
  std::string name;
  AccuracySetting setting;
  double wall_seconds = 0;
  double value = 0;         // what was measured (restitution, height, packing fraction, ...)
  double error = 0;         // against error_kind's reference
  double error_stderr = 0;  // statistical error of `error` (the silo cases), 0 where exact
  std::string error_kind;   // "relative_to_analytic", "relative_to_finest", "absolute_to_finest"
  bool macro = false;       // a many-grain case (its error decides the recommendation)
  bool blew_up = false;     // the blow-up watch stopped it; error is infinite
};

// The grains, walls and gravity the cases are built from: taken from a scene.
struct AccuracyScene {
  double grain_diameter = 0.01;
  Material grain, wall;
  double gravity = 9.81;        // magnitude, along -z
  double height = 0.65;         // fall height for the expected impact speed
  double orifice_diameter = 0;  // slot of the <s> case; 0: 3 grain diameters
};

struct AccuracyOptions {
  bool quick = false;
  long avalanches = 0;  // per setting in the <s> case; 0: 8 with quick, 40 without
  bool verbose = true;
};

struct AccuracyReport {
  std::vector<AccuracyRow> rows;
  AccuracySetting recommended;        // among the rows rebuilt on displacement
  double dt_limit_over_rayleigh = 0;  // largest step of the stability scan that ran clean
  double rayleigh_time = 0;
  std::vector<std::string> notes;  // what the recommendation rests on
  // What each case's error is checked against: a fixed tolerance for the micro cases; for the
  // macro cases twice the seed-to-seed spread of the reference setting (their statistical
  // error: a chaotic pile differs from run to run by more than any step effect below it).
  std::map<std::string, double> tolerance;
  std::map<std::string, double> seed_spread;  // macro cases: standard deviation over seeds
};

// A closed box nx * 1.2 d wide (walls: the floor first, then the four sides) and nx * nx * nz
// grains of diameter d on a jittered lattice above its floor, to rain down into a column.
// Sets domain, grains and walls of `s`; returns the box width.
double rain_column(SystemSpec& s, double d, int nx, int nz, unsigned seed);
// Packing fraction of the column's middle: grain centres from 2 d above the floor to 2 d below
// the top grain.
double middle_packing_fraction(const GrainSnapshot& g, double d, double side);

// Fixed tolerances of the micro cases (relative, or of the overlap for rim_rest).
double accuracy_tolerance(const std::string& case_name);

AccuracyReport run_accuracy(const AccuracyScene& scene, const AccuracyOptions& options);

// DIR/accuracy.csv, DIR/recommended.json.
void write_accuracy(const std::string& dir, const AccuracyReport& report);

// `silodem accuracy [SCENE] --out DIR [--quick]`: the scene's grains (the built-in quasi-2D
// silo when none is given), the report, then silo/plots/plot_accuracy.py for the plot.
// Returns the exit status.
int run_accuracy_command(const std::string& scene_path, const std::vector<std::string>& overrides,
                         const std::string& out_dir, bool quick, bool quiet);

}  // namespace silodem
