#include "analysis.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>

#include "csv_table.hpp"

namespace silodem {

namespace {

struct Prepared {
  Eigen::VectorXd y, sigma;
};

Prepared prepare(const std::vector<LawPoint>& pts, int parameters) {
  const int n = static_cast<int>(pts.size());
  if (n < parameters + 1)
    throw AnalysisError(fmt::format(
        "the fit has {} parameters and needs at least {} points to leave a degree of freedom; "
        "got {}",
        parameters, parameters + 1, n));
  Prepared p{Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    const LawPoint& q = pts[i];
    const std::string at = q.label.empty() ? fmt::format("point {}", i + 1) : q.label;
    if (!(q.pi2 > 1))
      throw AnalysisError(
          fmt::format("{}: pi2 = {}: must be > 1 (the law has (pi2 - 1)^alpha)", at, q.pi2));
    if (!(q.pi3 >= 0)) throw AnalysisError(fmt::format("{}: pi3 = {}: must be >= 0", at, q.pi3));
    if (!(q.mean_avalanche >= 0))
      throw AnalysisError(
          fmt::format("{}: mean_avalanche = {}: must be >= 0", at, q.mean_avalanche));
    if (!(q.stderr_avalanche > 0) || !std::isfinite(q.stderr_avalanche))
      throw AnalysisError(fmt::format(
          "{}: stderr_avalanche = {}: must be a finite number > 0 (it sets the weight; a point "
          "of one avalanche has none)",
          at, q.stderr_avalanche));
    p.y(i) = std::log1p(q.mean_avalanche);
    p.sigma(i) = q.stderr_avalanche / (q.mean_avalanche + 1);
  }
  return p;
}

void finish(LawFit& f, const std::vector<LawPoint>& pts, const Prepared& p, int parameters) {
  const int n = static_cast<int>(pts.size());
  f.n_points = n;
  f.dof = n - parameters;
  f.chi2 = 0;
  f.residual.resize(n);
  f.pull.resize(n);
  for (int i = 0; i < n; ++i) {
    const double model = f.A * std::pow(pts[i].pi2 - 1, f.alpha) + f.B * std::sqrt(pts[i].pi3);
    f.residual[i] = p.y(i) - model;
    f.pull[i] = f.residual[i] / p.sigma(i);
    f.chi2 += f.pull[i] * f.pull[i];
  }
  f.chi2_per_dof = f.chi2 / f.dof;
  const double scale = std::sqrt(f.chi2_per_dof);
  f.A_err_scaled = f.A_err * scale;
  f.B_err_scaled = f.B_err * scale;
  f.alpha_err_scaled = f.alpha_err * scale;
}

// A least-squares problem's design (or Jacobian) matrix, factorised by QR with column pivoting.
// Its columns count as dependent when proportional to 1e-10 or better.
Eigen::ColPivHouseholderQR<Eigen::MatrixXd> factorise(const Eigen::MatrixXd& X) {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(X.rows(), X.cols());
  qr.setThreshold(1e-10);
  qr.compute(X);
  return qr;
}

// (X^T X)^-1 from the factorisation, without forming X^T X: X P = Q R, so the inverse is
// P R^-1 R^-T P^T.
Eigen::MatrixXd covariance(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr) {
  const int k = static_cast<int>(qr.cols());
  const Eigen::MatrixXd R = qr.matrixR().topLeftCorner(k, k).triangularView<Eigen::Upper>();
  const Eigen::MatrixXd r_inv = R.inverse();
  return qr.colsPermutation() * (r_inv * r_inv.transpose()) * qr.colsPermutation().transpose();
}

// Weighted least squares of the linear problem at fixed alpha, by a QR factorisation of the
// weighted design matrix X. The normal equations X^T X would square its condition number, and
// the two columns, (pi2 - 1)^alpha and sqrt(pi3), are close to proportional when a sweep moves
// pi2 and pi3 together: there they lost digits that QR keeps.
LawFit linear_fit(const std::vector<LawPoint>& pts, const Prepared& p, double alpha) {
  const int n = static_cast<int>(pts.size());
  Eigen::MatrixXd X(n, 2);
  for (int i = 0; i < n; ++i) {
    X(i, 0) = std::pow(pts[i].pi2 - 1, alpha) / p.sigma(i);
    X(i, 1) = std::sqrt(pts[i].pi3) / p.sigma(i);
  }
  const Eigen::VectorXd yw = p.y.cwiseQuotient(p.sigma);
  const auto qr = factorise(X);
  if (qr.rank() < 2)
    throw AnalysisError(
        "the points cannot separate A from B: vary both pi2 and pi3 (the columns (pi2-1)^alpha "
        "and sqrt(pi3) are proportional or zero)");
  const Eigen::Vector2d beta = qr.solve(yw);
  const Eigen::MatrixXd cov = covariance(qr);
  LawFit f;
  f.A = beta(0);
  f.B = beta(1);
  f.A_err = std::sqrt(cov(0, 0));
  f.B_err = std::sqrt(cov(1, 1));
  f.cov_AB = cov(0, 1);
  f.alpha = alpha;
  finish(f, pts, p, 2);
  return f;
}

}  // namespace

LawFit fit_scaling_law(const std::vector<LawPoint>& pts, double alpha) {
  if (!(alpha > 0) || !std::isfinite(alpha))
    throw AnalysisError(fmt::format("alpha = {}: must be a finite number > 0", alpha));
  return linear_fit(pts, prepare(pts, 2), alpha);
}

LawFit fit_scaling_law_free_alpha(const std::vector<LawPoint>& pts, double alpha_start) {
  const Prepared p = prepare(pts, 3);
  const int n = static_cast<int>(pts.size());
  // Start from the linear fit at the starting exponent; damped Gauss-Newton on all three.
  LawFit f = linear_fit(pts, p, alpha_start);
  Eigen::Vector3d theta(f.A, f.B, alpha_start);
  auto chi2_of = [&](const Eigen::Vector3d& t) {
    double c = 0;
    for (int i = 0; i < n; ++i) {
      const double r =
          (p.y(i) - t(0) * std::pow(pts[i].pi2 - 1, t(2)) - t(1) * std::sqrt(pts[i].pi3)) /
          p.sigma(i);
      c += r * r;
    }
    return c;
  };
  auto jacobian = [&](const Eigen::Vector3d& t, Eigen::MatrixXd& J, Eigen::VectorXd& r) {
    J.resize(n, 3);
    r.resize(n);
    for (int i = 0; i < n; ++i) {
      const double u = pts[i].pi2 - 1, pw = std::pow(u, t(2));
      J(i, 0) = pw / p.sigma(i);
      J(i, 1) = std::sqrt(pts[i].pi3) / p.sigma(i);
      J(i, 2) = t(0) * pw * std::log(u) / p.sigma(i);
      r(i) = (p.y(i) - t(0) * pw - t(1) * std::sqrt(pts[i].pi3)) / p.sigma(i);
    }
  };
  double chi2 = chi2_of(theta), lambda = 1e-3;
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
  bool converged = false;
  for (int it = 0; it < 200 && !converged; ++it) {
    jacobian(theta, J, r);
    const Eigen::Matrix3d JtJ = J.transpose() * J;
    const Eigen::Vector3d g = J.transpose() * r;
    for (int tries = 0; tries < 30; ++tries) {
      Eigen::Matrix3d M = JtJ;
      M.diagonal() *= 1 + lambda;
      const Eigen::Vector3d step = M.ldlt().solve(g);
      const Eigen::Vector3d next = theta + step;
      const double c = next(2) > 0 ? chi2_of(next) : std::numeric_limits<double>::infinity();
      if (c <= chi2) {
        converged = chi2 - c <= 1e-12 * (1 + chi2) && step.norm() <= 1e-10 * (1 + theta.norm());
        theta = next;
        chi2 = c;
        lambda = std::max(lambda / 10, 1e-12);
        break;
      }
      lambda *= 10;
      if (tries == 29) converged = true;  // no step lowers chi2: at the minimum to round-off
    }
  }
  jacobian(theta, J, r);
  const auto qr = factorise(J);
  if (qr.rank() < 3 || !(theta(0) != 0))
    throw AnalysisError(
        "the exponent cannot be fitted: A is zero or the points do not vary pi2 enough "
        "(fit at fixed alpha instead)");
  const Eigen::MatrixXd cov = covariance(qr);
  LawFit out;
  out.free_alpha = true;
  out.A = theta(0);
  out.B = theta(1);
  out.alpha = theta(2);
  out.A_err = std::sqrt(cov(0, 0));
  out.B_err = std::sqrt(cov(1, 1));
  out.alpha_err = std::sqrt(cov(2, 2));
  out.cov_AB = cov(0, 1);
  finish(out, pts, p, 3);
  return out;
}

int fit_dimension(const std::string& csv_path, int table_dim, int dim, bool dim_given) {
  if (table_dim == 0) return dim;
  if (dim_given && dim != table_dim)
    throw AnalysisError(fmt::format(
        "--dim {}: {} is a table of {} silos (column dim = {}); leave --dim out, or use --alpha "
        "for another exponent",
        dim, csv_path, table_dim == 3 ? "3D" : "quasi-2D", table_dim));
  return table_dim;
}

std::vector<LawPoint> read_law_points(const std::string& csv_path,
                                      std::vector<std::string>* left_out, int* table_dim,
                                      std::vector<std::string>* incomplete) {
  const std::vector<std::string> cols = {"pi2", "pi3", "mean_avalanche", "stderr_avalanche"};
  // One read; the four columns are checked here, since a sweep's rows without a counted
  // avalanche hold nan.
  const NumericTable t = read_numeric_csv(csv_path, cols, {});
  const bool sweep = t.has("complete");
  if (table_dim) *table_dim = 0;
  if (t.has("dim"))
    for (size_t i = 0; i < t.rows(); ++i) {
      const double d = t.column.at("dim")[i];
      if (!(d == 2 || d == 3) || (i > 0 && d != t.column.at("dim")[0]))
        throw CsvError(
            fmt::format("{}:{}: column 'dim' = '{}': must be 2 or 3, the same in every "
                        "row (one geometry per fit)",
                        csv_path, t.line[i], t.text.at("dim")[i]));
      if (table_dim) *table_dim = static_cast<int>(d);
    }
  auto is_nan_text = [](const std::string& s) { return s.empty() || s == "nan" || s == "NaN"; };
  std::vector<LawPoint> pts;
  for (size_t i = 0; i < t.rows(); ++i) {
    const std::string at = fmt::format("{}:{}", csv_path, t.line[i]);
    const bool short_of_target = sweep && t.column.at("complete")[i] != 1;
    const std::string marked = short_of_target ? "complete = 0, " : "";
    // Nothing counted, nothing to fit: every replica stopped (or blew up) before its first
    // counted avalanche.
    if (std::isnan(t.column.at("mean_avalanche")[i]) &&
        is_nan_text(t.text.at("mean_avalanche")[i])) {
      if (left_out)
        left_out->push_back(fmt::format(
            "{} ({}no counted avalanche: mean_avalanche = nan cannot enter the fit)", at, marked));
      continue;
    }
    // No error, no weight: a point of one avalanche (nan), or whose avalanches were all of one
    // size (0). Left out by name rather than stopping the fit of all the others.
    const double e = t.column.at("stderr_avalanche")[i];
    const std::string& e_text = t.text.at("stderr_avalanche")[i];
    if ((std::isnan(e) && is_nan_text(e_text)) || e == 0) {
      if (left_out)
        left_out->push_back(fmt::format(
            "{} ({}stderr_avalanche = {}: {})", at, marked, e_text.empty() ? "blank" : e_text,
            std::isnan(e) ? "unknown, fewer than two avalanches" : "no scatter among its sizes"));
      continue;
    }
    for (const std::string& c : cols)
      if (!std::isfinite(t.column.at(c)[i]))
        throw CsvError(fmt::format("{}:{}: column '{}' = '{}' is not a finite number", csv_path,
                                   t.line[i], c, t.text.at(c)[i]));
    if (short_of_target && incomplete) {
      // What it lacks, as far as the table says.
      std::string what;
      auto text = [&](const char* c) { return t.has(c) ? t.text.at(c)[i] : std::string(); };
      if (!text("n_avalanches").empty())
        what += text("avalanches_target").empty()
                    ? fmt::format(": {} counted avalanches", text("n_avalanches"))
                    : fmt::format(": {} of {} counted avalanches", text("n_avalanches"),
                                  text("avalanches_target"));
      if (t.has("replicas_failed") && t.column.at("replicas_failed")[i] > 0)
        what +=
            fmt::format("{} {} replica{} failed", what.empty() ? ":" : ",", text("replicas_failed"),
                        t.column.at("replicas_failed")[i] == 1 ? "" : "s");
      incomplete->push_back(fmt::format("{} (complete = 0{})", at, what));
    }
    pts.push_back({t.column.at("pi2")[i], t.column.at("pi3")[i], t.column.at("mean_avalanche")[i],
                   t.column.at("stderr_avalanche")[i], at});
  }
  if (pts.empty())
    throw AnalysisError(fmt::format(
        "{}: no points{}", csv_path,
        t.rows() > 0 ? " with a counted avalanche and a standard error > 0" : " (only a header)"));
  return pts;
}

AvalancheFromJ convert_jn(double J, double N, double J_err) {
  if (!(J >= 0 && J <= 1))
    throw AnalysisError(fmt::format("J = {}: must lie in [0, 1] (a probability)", J));
  if (!(N >= 1) || !std::isfinite(N))
    throw AnalysisError(fmt::format("N = {}: must be a finite number of grains >= 1", N));
  if (!(J_err >= 0) || !std::isfinite(J_err))
    throw AnalysisError(fmt::format("J_err = {}: must be a finite number >= 0", J_err));
  if (J == 0)
    throw AnalysisError(fmt::format(
        "J = 0: no clog within N = {} grains means p = 1 and an infinite <s>; a measured J of 0 "
        "gives only a lower bound (<s> of order N or more)",
        N));
  AvalancheFromJ a;
  if (J == 1) {
    // p = 0: every run clogged at once. The slope d<s>/dJ diverges for N > 1.
    a.mean_avalanche = 0;
    a.mean_avalanche_err =
        J_err == 0 ? 0 : (N > 1 ? std::numeric_limits<double>::infinity() : J_err);  // N = 1: 1/J^2
    return a;
  }
  // q = (1-J)^(1/N) in logarithms, so that J of 1e-12 keeps its digits: <s> = q/(1-q).
  const double ln_q = std::log1p(-J) / N;
  const double one_minus_q = -std::expm1(ln_q);
  const double q = std::exp(ln_q);
  a.mean_avalanche = q / one_minus_q;
  if (!std::isfinite(a.mean_avalanche))
    throw AnalysisError(
        fmt::format("J = {}, N = {}: <s> is about N/J = 10^{:.1f}, beyond the range of a double", J,
                    N, std::log10(N) - std::log10(J)));
  // d<s>/dJ = d<s>/dq dq/dJ = 1/(1-q)^2 * (-q / (N (1-J))) = <s> / ((1-q) N (1-J)), in
  // logarithms: (1-q)^2 underflows for J/N below 1e-154 while the error itself does not.
  a.mean_avalanche_err = J_err == 0
                             ? 0.0
                             : std::exp(std::log(J_err) + std::log(a.mean_avalanche) -
                                        std::log(one_minus_q) - std::log(N) - std::log1p(-J));
  return a;
}

}  // namespace silodem
