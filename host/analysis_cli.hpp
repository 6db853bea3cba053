// `silodem fit` and `silodem convert-jn` (SPEC section 5).
#pragma once

#include <string>

namespace silodem {

struct FitOptions {
  std::string points_csv;
  int dim = 2;              // alpha = 2 (quasi-2D) or 3 (3D)
  bool dim_given = false;   // else a sweep table's own dim column decides
  double alpha = 0;         // > 0: this exponent instead of the dimension's
  bool free_alpha = false;  // fit the exponent too
  bool json = false;
};
int run_fit_command(const FitOptions& o);

// `silodem plot DIR`: fits DIR/points.csv (into DIR/fit.json, when it has enough complete
// points) and draws the sweep's figures with silo/plots/plot_sweep.py into DIR/plots/; for a
// run's directory (avalanches.csv, no points.csv), its avalanche-size distribution and arch.
int run_plot_command(const std::string& dir, int dim, bool dim_given);

struct ConvertJnOptions {
  double J = 0, N = 0, J_err = 0;
  bool J_given = false, N_given = false;  // set from the command line: any value is checked
  bool J_err_given = false;               // without it the error is unknown, not zero
  std::string csv;  // columns J, N and optionally J_err; a CSV with two columns more to stdout
  bool json = false;
};
int run_convert_jn_command(const ConvertJnOptions& o);

}  // namespace silodem
