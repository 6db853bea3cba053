#include "analysis_cli.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "analysis.hpp"
#include "csv_table.hpp"
#include "output.hpp"
#include "shipped_files.hpp"

namespace silodem {

namespace {

// JSON has no infinity: an unbounded error is written as null.
nlohmann::json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

// The fit's parameters; --json adds alpha_err (free alpha) and the residuals.
nlohmann::json fit_record(const LawFit& f) {
  return {{"A", f.A},
          {"A_err", f.A_err},
          {"B", f.B},
          {"B_err", f.B_err},
          // The same errors times sqrt(chi2/dof), for a fit whose scatter exceeds its errors.
          {"A_err_scaled", f.A_err_scaled},
          {"B_err_scaled", f.B_err_scaled},
          {"cov_AB", f.cov_AB},  // for a confidence band of the law
          {"alpha", f.alpha},
          {"chi2_per_dof", f.chi2_per_dof},
          {"n_points", f.n_points}};
}

// The points fitted although short of their target: a warning that names each.
void warn_incomplete(const char* who, const std::vector<std::string>& incomplete) {
  if (incomplete.empty()) return;
  std::fprintf(stderr,
               "%s: warning: %zu point%s short of its target (fewer counted avalanches than "
               "asked, or a replica failed), fitted with the error of what it counted: %s\n",
               who, incomplete.size(), incomplete.size() == 1 ? "" : "s",
               fmt::format("{}", fmt::join(incomplete, ", ")).c_str());
}

}  // namespace

int run_fit_command(const FitOptions& o) {
  if (o.dim != 2 && o.dim != 3)
    throw AnalysisError(
        fmt::format("--dim {}: allowed values are 2 (quasi-2D, alpha = 2) and "
                    "3 (3D, alpha = 3)",
                    o.dim));
  std::vector<std::string> left_out, incomplete;
  int table_dim = 0;
  const std::vector<LawPoint> pts =
      read_law_points(o.points_csv, &left_out, &table_dim, &incomplete);
  const int dim = fit_dimension(o.points_csv, table_dim, o.dim, o.dim_given);
  const double alpha = o.alpha > 0 ? o.alpha : dim;
  if (!left_out.empty())
    std::fprintf(stderr, "silodem fit: %zu point%s left out: %s\n", left_out.size(),
                 left_out.size() == 1 ? "" : "s",
                 fmt::format("{}", fmt::join(left_out, ", ")).c_str());
  warn_incomplete("silodem fit", incomplete);
  const LawFit f =
      o.free_alpha ? fit_scaling_law_free_alpha(pts, alpha) : fit_scaling_law(pts, alpha);
  if (o.json) {
    nlohmann::json j = fit_record(f);
    if (f.free_alpha) {
      j["alpha_err"] = f.alpha_err;
      j["alpha_err_scaled"] = f.alpha_err_scaled;
    }
    j["residuals"] = f.residual;
    j["points_left_out"] = left_out;
    j["points_incomplete"] = incomplete;
    std::printf("%s\n", j.dump(2).c_str());
    return 0;
  }
  std::printf("ln(<s>+1) = A (pi2 - 1)^alpha + B sqrt(pi3), weighted least squares, %d points\n",
              f.n_points);
  std::printf("  A     = %.6g +- %.2g (+- %.2g scaled by sqrt(chi2/dof))\n", f.A, f.A_err,
              f.A_err_scaled);
  std::printf("  B     = %.6g +- %.2g (+- %.2g scaled by sqrt(chi2/dof))\n", f.B, f.B_err,
              f.B_err_scaled);
  if (f.free_alpha)
    std::printf("  alpha = %.6g +- %.2g (+- %.2g scaled; fitted; %s %d for dim %d)\n", f.alpha,
                f.alpha_err, f.alpha_err_scaled,
                std::fabs(f.alpha - dim) <= 2 * f.alpha_err ? "consistent with" : "NOT", dim, dim);
  else
    std::printf("  alpha = %g (fixed)\n", f.alpha);
  std::printf("  corr(A, B) = %.3f\n", f.cov_AB / (f.A_err * f.B_err));
  std::printf("  chi2/dof = %.4g (%d degrees of freedom)%s\n", f.chi2_per_dof, f.dof,
              f.chi2_per_dof > 1 + 3 * std::sqrt(2.0 / f.dof)
                  ? ": more scatter than the standard errors allow"
                  : "");
  std::printf("%-24s %10s %12s %12s %12s %10s\n", "point", "pi2", "pi3", "<s>", "residual", "pull");
  for (size_t i = 0; i < pts.size(); ++i)
    std::printf("%-24s %10.4g %12.4g %12.4g %12.4g %10.3g\n", pts[i].label.c_str(), pts[i].pi2,
                pts[i].pi3, pts[i].mean_avalanche, f.residual[i], f.pull[i]);
  return 0;
}

int run_plot_command(const std::string& dir, int dim, bool dim_given) {
  if (dim != 2 && dim != 3)
    throw AnalysisError(fmt::format("--dim {}: allowed values are 2 and 3", dim));
  namespace fs = std::filesystem;
  const std::string points = dir + "/points.csv";
  const std::string fit_json = dir + "/fit.json";
  const bool sweep = fs::exists(points);
  if (!sweep && !fs::exists(dir + "/avalanches.csv"))
    throw AnalysisError(fmt::format(
        "{}: neither a sweep directory (points.csv) nor a silo run directory (avalanches.csv)",
        dir));
  if (sweep) {
    std::remove(fit_json.c_str());
    try {
      std::vector<std::string> left_out, incomplete;
      int table_dim = 0;
      const std::vector<LawPoint> pts = read_law_points(points, &left_out, &table_dim, &incomplete);
      dim = fit_dimension(points, table_dim, dim, dim_given);
      if (!left_out.empty())
        std::fprintf(stderr, "silodem plot: %zu point%s left out of the fit: %s\n", left_out.size(),
                     left_out.size() == 1 ? "" : "s",
                     fmt::format("{}", fmt::join(left_out, ", ")).c_str());
      warn_incomplete("silodem plot", incomplete);
      write_json_atomically(fit_json, fit_record(fit_scaling_law(pts, dim)));
    } catch (const AnalysisError& e) {
      std::fprintf(stderr, "silodem plot: no fit drawn: %s\n", e.what());
    }
  }
  const ScriptResult plotted =
      run_shipped_script("plots/plot_sweep.py", {dir, "--dim", std::to_string(dim)});
  if (!plotted.ok) {
    std::fprintf(stderr, "silodem plot: the plotting script failed (%s): %s\n",
                 plotted.command.c_str(), plotted.error.c_str());
    return 1;
  }
  return 0;
}

int run_convert_jn_command(const ConvertJnOptions& o) {
  if (!o.csv.empty()) {
    const NumericTable t = read_numeric_csv(o.csv, {"J", "N"}, {"J", "N"});
    const bool with_err = t.has("J_err");
    // Printed once every row has converted: an error on a later row leaves no partial table.
    std::string table =
        fmt::format("J,N{},mean_avalanche,mean_avalanche_err\n", with_err ? ",J_err" : "");
    for (size_t i = 0; i < t.rows(); ++i) {
      const double J = t.column.at("J")[i], N = t.column.at("N")[i];
      const double e = with_err ? t.column.at("J_err")[i] : 0.0;
      // Blank is unknown; anything else must be a number.
      if (with_err && std::isnan(e) && !t.text.at("J_err")[i].empty())
        throw AnalysisError(
            fmt::format("{}:{}: column 'J_err' = '{}' is not a number (leave it "
                        "blank for an unknown error)",
                        o.csv, t.line[i], t.text.at("J_err")[i]));
      AvalancheFromJ a;
      try {
        a = convert_jn(J, N, std::isnan(e) ? 0.0 : e);
      } catch (const AnalysisError& err) {
        throw AnalysisError(fmt::format("{}:{}: {}", o.csv, t.line[i], err.what()));
      }
      // A blank J_err, or none, is an unknown error, not an exact J.
      if (!with_err || std::isnan(e))
        a.mean_avalanche_err = std::numeric_limits<double>::quiet_NaN();
      table += fmt::format("{:.17g},{:.17g}{},{:.17g},{:.17g}\n", J, N,
                           with_err ? fmt::format(",{:.17g}", e) : "", a.mean_avalanche,
                           a.mean_avalanche_err);
    }
    std::fputs(table.c_str(), stdout);
    return 0;
  }
  if (!o.J_given || !o.N_given)
    throw AnalysisError("convert-jn needs --J and --N (or --csv FILE with columns J, N[, J_err])");
  AvalancheFromJ a = convert_jn(o.J, o.N, o.J_err_given ? o.J_err : 0.0);
  if (!o.J_err_given) a.mean_avalanche_err = std::numeric_limits<double>::quiet_NaN();
  if (o.json) {
    std::printf("%s\n", nlohmann::json{{"mean_avalanche", a.mean_avalanche},
                                       {"mean_avalanche_err", number_or_null(a.mean_avalanche_err)}}
                            .dump(2)
                            .c_str());
  } else {
    if (o.J_err_given)
      std::printf("J(N = %g) = %g -> <s> = %.6g +- %.3g\n", o.N, o.J, a.mean_avalanche,
                  a.mean_avalanche_err);
    else
      std::printf("J(N = %g) = %g -> <s> = %.6g (error unknown: give --J-err)\n", o.N, o.J,
                  a.mean_avalanche);
  }
  return 0;
}

}  // namespace silodem
