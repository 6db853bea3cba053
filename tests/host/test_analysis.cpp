// The scaling-law fit against synthetic data of known parameters and noise, and the J(N)
// conversion against values computed by hand.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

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
