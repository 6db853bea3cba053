// The analysis of SPEC section 5: the scaling-law fit over a table of points and the
// conversion of a clogging probability J(N) into a mean avalanche size.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace silodem {

struct AnalysisError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// One point of a sweep: Pi2 = D/d, Pi3 = rho g d / E, <s> and its standard error.
struct LawPoint {
  double pi2 = 0, pi3 = 0, mean_avalanche = 0, stderr_avalanche = 0;
  std::string label;  // for messages: "points.csv:7"
};

// ln(<s> + 1) = A (Pi2 - 1)^alpha + B sqrt(Pi3), by weighted least squares. The weight of a
// point is 1/sigma^2 with sigma = stderr / (<s> + 1), the standard error of ln(<s> + 1) to
// first order. The standard errors are those of the weights as given (not rescaled by
// chi2/dof, which is reported so that a poor fit shows); the *_err_scaled beside them are
// those errors times sqrt(chi2/dof), the errors if the scatter about the fit, not the points'
// own errors, measured how far each point may lie from the law.
struct LawFit {
  double A = 0, A_err = 0, B = 0, B_err = 0;
  double alpha = 0, alpha_err = 0;  // alpha_err = 0 when alpha was fixed
  double A_err_scaled = 0, B_err_scaled = 0, alpha_err_scaled = 0;
  double cov_AB = 0;
  double chi2 = 0, chi2_per_dof = 0;
  int n_points = 0, dof = 0;
  bool free_alpha = false;
  std::vector<double> residual;  // ln(<s>+1) - fit, per point, in the input's order
  std::vector<double> pull;      // residual / sigma
};

// Fixed exponent (2 for quasi-2D silos, 3 for 3D).
LawFit fit_scaling_law(const std::vector<LawPoint>& points, double alpha);
// The exponent fitted too, starting from `alpha_start`: Gauss-Newton on (A, B, alpha), the
// covariance from its Jacobian at the optimum.
LawFit fit_scaling_law_free_alpha(const std::vector<LawPoint>& points, double alpha_start);

// Points from a CSV with the columns pi2, pi3, mean_avalanche, stderr_avalanche (a sweep's
// points.csv as it is; other columns are ignored). Rows that cannot be weighed are left out,
// `left_out` gets their file:line and why: no counted avalanche (mean_avalanche = nan), or no
// standard error (nan: one avalanche; 0: all of one size). Where the table has a `complete`
// column (a sweep's), a row other than complete = 1 (short of its avalanches, or a replica
// failed) is still fitted with the error of what it counted; `incomplete` gets its file:line
// and what it lacks (from the columns n_avalanches, avalanches_target, replicas_failed where
// the table has them), for a warning.
// A sweep's table also says the silo's dimension (column `dim`, 2 or 3, the same in every
// row): *table_dim gets it, or 0 for a table without the column.
std::vector<LawPoint> read_law_points(const std::string& csv_path,
                                      std::vector<std::string>* left_out = nullptr,
                                      int* table_dim = nullptr,
                                      std::vector<std::string>* incomplete = nullptr);
// The dimension to fit with: the table's, unless the user named one; a named one that is not
// the table's is an error (alpha would belong to the other geometry).
int fit_dimension(const std::string& csv_path, int table_dim, int dim, bool dim_given);

// J(N), the probability that a clog forms before N grains have passed, to <s>, assuming a
// constant probability p that a grain passes without clogging: J = 1 - p^N, <s> = p/(1-p).
// J = 0 (no clog in N grains) has no finite <s> and is refused; J = 1 gives <s> = 0 and, for
// N > 1 with a J_err, an infinite error (the slope diverges there).
struct AvalancheFromJ {
  double mean_avalanche = 0, mean_avalanche_err = 0;
};
AvalancheFromJ convert_jn(double J, double N, double J_err = 0);

}  // namespace silodem
