// The scaling-law fit against synthetic data of known parameters and noise, and the J(N)
// conversion against values computed by hand.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <tuple>

#include "host/analysis.hpp"
#include "host/csv_table.hpp"

namespace silodem {
namespace {

// A 2D-like sweep: pi2 from 1.5 to 4, pi3 from 2e-6 to 6e-4 (SPEC 3), ln(<s>+1) drawn around
// the law with a known standard error that varies from point to point.
std::vector<LawPoint> synthetic(double A, double B, double alpha, std::mt19937_64& rng,
                                bool noise = true) {
  std::normal_distribution<double> gauss(0, 1);
  std::vector<LawPoint> pts;
  int k = 0;
  for (double pi2 : {1.5, 2.0, 2.5, 3.0, 3.5, 4.0})
    for (double pi3 : {2e-6, 1e-5, 5e-5, 2e-4, 6e-4}) {
      const double sigma = 0.03 + 0.01 * (k++ % 7);  // of ln(<s>+1)
      const double y =
          A * std::pow(pi2 - 1, alpha) + B * std::sqrt(pi3) + (noise ? sigma * gauss(rng) : 0.0);
      const double s = std::expm1(y);
      pts.push_back({pi2, pi3, s, sigma * (s + 1), ""});
    }
  return pts;
}

struct Pulls {
  double mean = 0, std = 0;
};
Pulls pulls_of(const std::vector<double>& z) {
  Pulls p;
  for (double v : z) p.mean += v / z.size();
  for (double v : z) p.std += (v - p.mean) * (v - p.mean) / (z.size() - 1);
  p.std = std::sqrt(p.std);
  return p;
}

TEST(Fit, ExactDataGivesBackTheParameters) {
  std::mt19937_64 rng(1);
  const LawFit f = fit_scaling_law(synthetic(0.5, 40, 2, rng, false), 2);
  EXPECT_NEAR(f.A, 0.5, 1e-10);
  EXPECT_NEAR(f.B, 40, 1e-7);
  EXPECT_LT(f.chi2, 1e-12);
  EXPECT_EQ(f.n_points, 30);
  EXPECT_EQ(f.dof, 28);
}

// A sweep whose two axes move together: sqrt(pi3) proportional to (pi2 - 1)^2 but for parts
// in 1e6. Exact data still give A and B back. The weighted design matrix then has a condition
// number of about 1e6, which the normal equations square to about 1e12: through them this
// fit was refused as singular ("cannot separate A from B"). QR solves it, to all but about
// six of the sixteen digits.
TEST(Fit, NearlyProportionalColumnsKeepTheirDigits) {
  std::vector<LawPoint> pts;
  for (int k = 0; k < 30; ++k) {
    const double pi2 = 1.5 + 2.5 * k / 29.0;
    const double x1 = (pi2 - 1) * (pi2 - 1);
    const double x2 = 1e-2 * x1 * (1 + 1e-6 * std::sin(1.7 * k));
    const double sigma = 0.03 + 0.01 * (k % 7);
    const double y = 0.5 * x1 + 40 * x2;
    const double s = std::expm1(y);
    pts.push_back({pi2, x2 * x2, s, sigma * (s + 1), ""});
  }
  const LawFit f = fit_scaling_law(pts, 2);
  EXPECT_NEAR(f.A, 0.5, 0.5 * 1e-8);
  EXPECT_NEAR(f.B, 40, 40 * 1e-8);
  EXPECT_LT(f.chi2, 1e-10);
  // The errors say how ill-determined the pair is: large, and strongly anticorrelated.
  EXPECT_GT(f.A_err, 1e3 * 0.5);
  EXPECT_LT(f.cov_AB / (f.A_err * f.B_err), -0.999999);
}

// Over 400 noisy data sets the estimates scatter about the truth by their own standard errors:
// the pulls (estimate - truth) / error have mean 0 and standard deviation 1. With 400 sets the
// mean of a pull is known to 0.05 and its standard deviation to 0.035; the bounds are 4 and
// 3.5 of those. chi2/dof averages 1 (to 0.013 over 400 sets of 28 degrees of freedom).
TEST(Fit, StandardErrorsMatchTheScatterOfTheEstimates) {
  std::mt19937_64 rng(2026);
  std::vector<double> zA, zB, chi;
  for (int set = 0; set < 400; ++set) {
    const LawFit f = fit_scaling_law(synthetic(0.5, 40, 2, rng), 2);
    zA.push_back((f.A - 0.5) / f.A_err);
    zB.push_back((f.B - 40) / f.B_err);
    chi.push_back(f.chi2_per_dof);
  }
  for (const auto& [name, z] : {std::pair{"A", zA}, std::pair{"B", zB}}) {
    const Pulls p = pulls_of(z);
    EXPECT_NEAR(p.mean, 0, 0.2) << name;
    EXPECT_NEAR(p.std, 1, 0.12) << name;
  }
  EXPECT_NEAR(pulls_of(chi).mean, 1, 0.06);
}

// The scaled errors are the errors times sqrt(chi2/dof), against a fit done here apart: the
// 2x2 weighted normal equations solved by hand, chi2 from their own residuals. Agreement to
// 1e-9 (the program solves by QR, this by the normal equations of a well-conditioned design);
// the product itself to the last bits.
TEST(Fit, ScaledErrorsAreTheErrorsTimesTheRootOfChi2PerDof) {
  std::mt19937_64 rng(77);
  const std::vector<LawPoint> pts = synthetic(0.5, 40, 2, rng);
  const LawFit f = fit_scaling_law(pts, 2);
  double s00 = 0, s01 = 0, s11 = 0, t0 = 0, t1 = 0;
  for (const LawPoint& q : pts) {
    const double sigma = q.stderr_avalanche / (q.mean_avalanche + 1);
    const double w = 1 / (sigma * sigma), x0 = std::pow(q.pi2 - 1, 2), x1 = std::sqrt(q.pi3);
    const double y = std::log1p(q.mean_avalanche);
    s00 += w * x0 * x0;
    s01 += w * x0 * x1;
    s11 += w * x1 * x1;
    t0 += w * x0 * y;
    t1 += w * x1 * y;
  }
  const double det = s00 * s11 - s01 * s01;
  const double A = (s11 * t0 - s01 * t1) / det, B = (s00 * t1 - s01 * t0) / det;
  double chi2 = 0;
  for (const LawPoint& q : pts) {
    const double sigma = q.stderr_avalanche / (q.mean_avalanche + 1);
    const double r =
        std::log1p(q.mean_avalanche) - A * std::pow(q.pi2 - 1, 2) - B * std::sqrt(q.pi3);
    chi2 += r * r / (sigma * sigma);
  }
  const double dof = static_cast<double>(pts.size()) - 2;
  const double A_scaled = std::sqrt(s11 / det * chi2 / dof);
  const double B_scaled = std::sqrt(s00 / det * chi2 / dof);
  EXPECT_NEAR(f.chi2, chi2, 1e-9 * chi2);
  EXPECT_NEAR(f.A_err_scaled, A_scaled, 1e-9 * A_scaled);
  EXPECT_NEAR(f.B_err_scaled, B_scaled, 1e-9 * B_scaled);
  EXPECT_DOUBLE_EQ(f.A_err_scaled, f.A_err * std::sqrt(f.chi2_per_dof));
  EXPECT_DOUBLE_EQ(f.B_err_scaled, f.B_err * std::sqrt(f.chi2_per_dof));
  EXPECT_EQ(f.alpha_err_scaled, 0);  // alpha fixed: no error to scale
  // Free alpha: the same rule for all three.
  const LawFit g = fit_scaling_law_free_alpha(pts, 2);
  for (const auto& [name, err, scaled] :
       {std::tuple{"A", g.A_err, g.A_err_scaled}, std::tuple{"B", g.B_err, g.B_err_scaled},
        std::tuple{"alpha", g.alpha_err, g.alpha_err_scaled}}) {
    EXPECT_GT(err, 0) << name;
    EXPECT_DOUBLE_EQ(scaled, err * std::sqrt(g.chi2 / g.dof)) << name;
  }
}

// Errors that are k times too large (or too small) leave the estimates alone, multiply the
// errors by k and divide chi2/dof by k^2, exactly: the scaled errors do not move. Over many
// data sets whose errors are stated k = 2 times too small, chi2/dof averages k^2 = 4 (each
// set's chi2/dof has a standard deviation of k^2 sqrt(2/28) = 1.07: over 300 sets the mean is
// known to 0.062, the bound is 4 of those), and the scaled errors give the scatter of the
// estimates where the stated ones are k times too small (pulls of standard deviation 1, or
// sqrt(28/26) for the t distribution that a fitted scale gives: bound 0.15 about 1).
TEST(Fit, ErrorsOffByAFactorMoveChi2AndNotTheScaledErrors) {
  std::mt19937_64 rng(78);
  const std::vector<LawPoint> pts = synthetic(0.5, 40, 2, rng);
  for (double k : {0.25, 3.0}) {
    std::vector<LawPoint> scaled = pts;
    for (LawPoint& q : scaled) q.stderr_avalanche *= k;
    const LawFit a = fit_scaling_law(pts, 2), b = fit_scaling_law(scaled, 2);
    EXPECT_NEAR(b.A, a.A, 1e-12 * std::fabs(a.A)) << k;
    EXPECT_NEAR(b.B, a.B, 1e-10 * std::fabs(a.B)) << k;
    EXPECT_NEAR(b.A_err, k * a.A_err, 1e-12 * k * a.A_err) << k;
    EXPECT_NEAR(b.chi2_per_dof, a.chi2_per_dof / (k * k), 1e-12 * a.chi2_per_dof / (k * k)) << k;
    EXPECT_NEAR(b.A_err_scaled, a.A_err_scaled, 1e-12 * a.A_err_scaled) << k;
    EXPECT_NEAR(b.B_err_scaled, a.B_err_scaled, 1e-12 * a.B_err_scaled) << k;
  }
  const double k = 2;
  std::vector<double> chi, zA, zA_stated, zB;
  for (int set = 0; set < 300; ++set) {
    std::vector<LawPoint> q = synthetic(0.5, 40, 2, rng);
    for (LawPoint& p : q) p.stderr_avalanche /= k;
    const LawFit f = fit_scaling_law(q, 2);
    chi.push_back(f.chi2_per_dof);
    zA.push_back((f.A - 0.5) / f.A_err_scaled);
    zB.push_back((f.B - 40) / f.B_err_scaled);
    zA_stated.push_back((f.A - 0.5) / f.A_err);
  }
  EXPECT_NEAR(pulls_of(chi).mean, k * k, 0.25);
  EXPECT_NEAR(pulls_of(zA).std, 1, 0.15);
  EXPECT_NEAR(pulls_of(zB).std, 1, 0.15);
  EXPECT_NEAR(pulls_of(zA_stated).std, k, 0.25);  // the stated errors are k times too small
}

TEST(Fit, FreeExponentIsRecovered) {
  std::mt19937_64 rng(3);
  const LawFit exact = fit_scaling_law_free_alpha(synthetic(0.5, 40, 2.5, rng, false), 2);
  EXPECT_NEAR(exact.alpha, 2.5, 1e-8);
  EXPECT_NEAR(exact.A, 0.5, 1e-8);
  EXPECT_NEAR(exact.B, 40, 1e-5);
  // Noisy: the exponent's pull over 200 sets (bounds as above, for 200 sets: 4 and 3.5 times
  // 0.07 and 0.05, the linearised error being a little optimistic for a nonlinear parameter).
  std::vector<double> za;
  for (int set = 0; set < 200; ++set) {
    const LawFit f = fit_scaling_law_free_alpha(synthetic(0.5, 40, 2, rng), 2);
    za.push_back((f.alpha - 2) / f.alpha_err);
  }
  const Pulls p = pulls_of(za);
  EXPECT_NEAR(p.mean, 0, 0.28);
  EXPECT_NEAR(p.std, 1, 0.18);
}

TEST(Fit, BadPointsAreRefusedByName) {
  std::mt19937_64 rng(4);
  auto pts = synthetic(0.5, 40, 2, rng);
  auto message = [](const std::vector<LawPoint>& q) {
    try {
      fit_scaling_law(q, 2);
    } catch (const AnalysisError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  auto bad = pts;
  bad[3].pi2 = 1.0;
  bad[3].label = "points.csv:5";
  EXPECT_NE(message(bad).find("points.csv:5: pi2 = 1"), std::string::npos) << message(bad);
  bad = pts;
  bad[0].stderr_avalanche = 0;
  EXPECT_NE(message(bad).find("stderr_avalanche = 0"), std::string::npos);
  EXPECT_NE(message({pts[0], pts[1]}).find("at least 3 points"), std::string::npos);
  bad = pts;
  for (auto& q : bad) q.pi3 = 0;  // B undetermined
  EXPECT_NE(message(bad).find("cannot separate A from B"), std::string::npos);
}

TEST(Fit, ReadsAPointsTableByColumnName) {
  const std::string path = ::testing::TempDir() + "/points.csv";
  std::ofstream(path) << "D,pi2,pi3,mean_avalanche,stderr_avalanche,backend\n"
                         "0.02,2,1e-5,10,1,OpenMP\n0.03,3,4e-4,50,4,Cuda\n\n";
  const auto pts = read_law_points(path);
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_DOUBLE_EQ(pts[1].pi3, 4e-4);
  EXPECT_EQ(pts[1].label, path + ":3");
  std::ofstream(path) << "pi2,pi3,mean_avalanche,stderr_avalanche\n2,1e-5,ten,1\n";
  try {
    read_law_points(path);
    ADD_FAILURE() << "accepted a text cell";
  } catch (const CsvError& e) {
    EXPECT_NE(std::string(e.what()).find(":2: column 'mean_avalanche' = 'ten'"), std::string::npos)
        << e.what();
  }
  std::ofstream(path) << "pi2,pi3,mean\n2,1e-5,10\n";
  EXPECT_THROW(read_law_points(path), CsvError);
}

// <s> = q/(1-q), q = (1-J)^(1/N), at values where q is a round number.
TEST(ConvertJN, HandComputedValues) {
  EXPECT_DOUBLE_EQ(convert_jn(0.5, 1).mean_avalanche, 1.0);                      // q = 1/2
  EXPECT_NEAR(convert_jn(0.2, 1).mean_avalanche, 4.0, 1e-12);                    // q = 4/5
  EXPECT_NEAR(convert_jn(0.75, 2).mean_avalanche, 1.0, 1e-12);                   // q = 1/2
  EXPECT_NEAR(convert_jn(1 - std::pow(0.9, 100), 100).mean_avalanche, 9, 1e-9);  // q = 0.9
  // A tiny J keeps its digits: <s> = (1-J)/J for N = 1.
  EXPECT_NEAR(convert_jn(1e-12, 1).mean_avalanche / (1e12 - 1), 1, 1e-9);
  // Many grains, small J: <s> = (N/J)(1 - J/2) - 1/2 + O(J), from 1/(1-e^-x) = 1/x + 1/2 + x/12.
  EXPECT_NEAR(convert_jn(1e-3, 1e4).mean_avalanche / (1e4 / 1e-3 * (1 - 5e-4)), 1, 1e-6);
}

TEST(ConvertJN, ErrorIsTheSlopeTimesTheErrorOfJ) {
  for (auto [J, N] : {std::pair{0.3, 50.0}, std::pair{0.7, 100.0}, std::pair{0.95, 10.0}}) {
    const double h = 1e-6;
    const double slope =
        (convert_jn(J + h, N).mean_avalanche - convert_jn(J - h, N).mean_avalanche) / (2 * h);
    EXPECT_NEAR(convert_jn(J, N, 0.01).mean_avalanche_err / (0.01 * std::fabs(slope)), 1, 1e-6)
        << "J = " << J << ", N = " << N;
  }
}

// J/N below 1e-154: (1 - q)^2 underflows in double, while <s> ~ N/J and its error
// ~ J_err N / J^2 are still in range (J_err = 0: exactly 0, not 0 x infinity).
TEST(ConvertJN, TinyJKeepsItsErrorInRange) {
  const AvalancheFromJ a = convert_jn(1e-200, 10, 1e-201);
  EXPECT_NEAR(a.mean_avalanche / 1e201, 1.0, 1e-12);
  EXPECT_NEAR(a.mean_avalanche_err / 1e200, 1.0, 1e-12);  // 1e-201 x 10 / 1e-400
  const AvalancheFromJ b = convert_jn(1e-300, 5, 0);
  EXPECT_NEAR(b.mean_avalanche / 5e300, 1.0, 1e-12);
  EXPECT_EQ(b.mean_avalanche_err, 0.0);
  try {
    convert_jn(1e-320, 1e300, 0);
    ADD_FAILURE() << "an <s> of 1e620 was returned";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("10^620.0, beyond the range"), std::string::npos)
        << e.what();
  }
}

TEST(ConvertJN, LimitsAndBadInput) {
  try {
    convert_jn(0, 100);
    ADD_FAILURE() << "J = 0 accepted";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("infinite"), std::string::npos) << e.what();
  }
  EXPECT_EQ(convert_jn(1, 100).mean_avalanche, 0.0);
  EXPECT_TRUE(std::isinf(convert_jn(1, 100, 0.01).mean_avalanche_err));
  EXPECT_DOUBLE_EQ(convert_jn(1, 1, 0.01).mean_avalanche_err, 0.01);  // slope 1/J^2 = 1
  EXPECT_THROW(convert_jn(1.2, 10), AnalysisError);
  EXPECT_THROW(convert_jn(-0.1, 10), AnalysisError);
  EXPECT_THROW(convert_jn(0.5, 0.5), AnalysisError);
  EXPECT_THROW(convert_jn(0.5, 10, -1), AnalysisError);
}

}  // namespace
}  // namespace silodem
