#include "forcemap/mean_shift.hpp"

#include <gtest/gtest.h>

#include "expect_invalid.hpp"

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

using rmis::RowMatrixX;
using namespace rmis::forcemap;
using Index = Eigen::Index;

namespace {

RowMatrixX col(std::initializer_list<double> v) {
  RowMatrixX m(static_cast<Index>(v.size()), 1);
  Index i = 0;
  for (double x : v) m(i++, 0) = x;
  return m;
}

// Grid points (spacing s) inside discs of radius r around each centre: symmetric about every
// centre, so each isolated disc's mode is exactly its centre.
RowMatrixX discs(const std::vector<std::array<double, 2>>& centres, double r, double s) {
  std::vector<std::array<double, 2>> pts;
  const int m = static_cast<int>(std::floor(r / s));
  for (const auto& c : centres)
    for (int i = -m; i <= m; ++i)
      for (int j = -m; j <= m; ++j)
        if ((i * s) * (i * s) + (j * s) * (j * s) <= r * r)
          pts.push_back({c[0] + i * s, c[1] + j * s});
  RowMatrixX p(static_cast<Index>(pts.size()), 2);
  for (Index i = 0; i < p.rows(); ++i) p.row(i) << pts[i][0], pts[i][1];
  return p;
}

RowMatrixX random_blobs(Index n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  const double c[3][2] = {{0.0, 0.0}, {6.0, 1.0}, {2.0, 7.0}};
  RowMatrixX p(n, 2);
  for (Index i = 0; i < n; ++i) {
    const auto& ci = c[i % 3];
    p.row(i) << ci[0] + g(rng), ci[1] + g(rng);
  }
  return p;
}

// mean_shift with its options spelled out positionally, as most tests vary one or two of them.
MeanShiftResult shift(const RowMatrixX& points, double bandwidth, MeanShiftKernel kernel,
                      const RowMatrixX& seeds, int max_iter = 300, double tol = 1e-3,
                      int threads = 0) {
  MeanShiftOptions o;
  o.kernel = kernel;
  o.max_iter = max_iter;
  o.tol = tol;
  o.threads = threads;
  return mean_shift(points, bandwidth, seeds, o);
}

using rmis::test::expect_throws_naming;

TEST(MeanShift, FlatHandCheckedOneDimensional) {
  // h = 1.5. Seed 0: {0,1} -> 0.5; {0,1,2} (2 is at exactly 1.5: included) -> 1; shift 0.
  // Seeds 10, 11: {10,11} -> 10.5.
  const RowMatrixX p = col({0, 1, 2, 10, 11});
  const MeanShiftResult r = shift(p, 1.5, MeanShiftKernel::Flat, p, 300, 1e-3, 1);
  ASSERT_EQ(r.centers.rows(), 2);
  EXPECT_EQ(r.centers(0, 0), 1.0);
  EXPECT_EQ(r.centers(1, 0), 10.5);
  EXPECT_EQ(r.intensity[0], 3.0);
  EXPECT_EQ(r.intensity[1], 2.0);
  EXPECT_EQ(r.labels, (Eigen::VectorXi(5) << 0, 0, 0, 1, 1).finished());
  EXPECT_EQ(r.counts, (Eigen::VectorXi(2) << 3, 2).finished());
  EXPECT_EQ(r.n_iter, (Eigen::VectorXi(5) << 2, 0, 2, 1, 1).finished());
  EXPECT_TRUE(r.converged.all());
}

TEST(MeanShift, MaxIterCountsCompletedIterationsLikeScikitLearn) {
  const RowMatrixX p = col({0, 1, 2, 10, 11});
  // max_iter = 0: one mean is still taken (0 -> 0.5), then the loop stops unconverged.
  MeanShiftResult r = shift(p, 1.5, MeanShiftKernel::Flat, col({0}), 0, 1e-3, 1);
  ASSERT_EQ(r.centers.rows(), 1);
  EXPECT_EQ(r.centers(0, 0), 0.5);
  EXPECT_FALSE(r.converged[0]);
  EXPECT_EQ(r.n_iter[0], 0);
  r = shift(p, 1.5, MeanShiftKernel::Flat, col({0}), 1, 1e-3, 1);
  EXPECT_EQ(r.centers(0, 0), 1.0);
  EXPECT_EQ(r.n_iter[0], 1);
  // A huge tol stops after the first mean.
  r = shift(p, 1.5, MeanShiftKernel::Flat, col({0}), 300, 1.0, 1);
  EXPECT_EQ(r.centers(0, 0), 0.5);
  EXPECT_TRUE(r.converged[0]);
}

TEST(MeanShift, SeedWithNoNeighbourIsDropped) {
  const RowMatrixX p = col({0, 1, 2, 10, 11});
  const MeanShiftResult r = shift(p, 1.5, MeanShiftKernel::Flat, col({100, 10}), 300, 1e-3, 1);
  ASSERT_EQ(r.centers.rows(), 1);
  EXPECT_EQ(r.centers(0, 0), 10.5);
  EXPECT_FALSE(r.converged[0]);
  EXPECT_TRUE(r.converged[1]);
  EXPECT_EQ(r.counts[0], 5);  // every point is labelled, orphans to the nearest centre
  expect_throws_naming(
      [&] { shift(p, 1.5, MeanShiftKernel::Flat, col({100, -50}), 300, 1e-3, 1); }, "seeds");
}

TEST(MeanShift, EqualIntensityOrdersByLargerCoordinatesFirst) {
  const RowMatrixX p = col({0, 3});
  const MeanShiftResult r = shift(p, 1.0, MeanShiftKernel::Flat, p, 300, 1e-3, 1);
  ASSERT_EQ(r.centers.rows(), 2);
  EXPECT_EQ(r.centers(0, 0), 3.0);
  EXPECT_EQ(r.centers(1, 0), 0.0);
  EXPECT_EQ(r.labels, (Eigen::VectorXi(2) << 1, 0).finished());
}

TEST(MeanShift, NearbyModesMergeIntoTheMoreIntense) {
  // Candidates within h of each other: the more intense one stays, whatever the seed order.
  const RowMatrixX p = col({-0.1, 0, 0.1, 1.85, 1.95});
  const MeanShiftResult r = shift(p, 1.0, MeanShiftKernel::Flat, p, 300, 1e-3, 1);
  ASSERT_EQ(r.centers.rows(), 2);  // with h = 1 they are separate
  // h = 2, one step: seed 1.95 sees 4 points (mean 0.975), seed 0 all 5 (mean 0.76); 0.76
  // is kept though it comes second, and 0.975, within h of it, is removed.
  const MeanShiftResult m = shift(p, 2.0, MeanShiftKernel::Flat, col({1.95, 0}), 0, 1e-3, 1);
  ASSERT_EQ(m.centers.rows(), 1);
  EXPECT_NEAR(m.centers(0, 0), (-0.1 + 0 + 0.1 + 1.85 + 1.95) / 5, 1e-12);
  EXPECT_EQ(m.intensity[0], 5.0);
  EXPECT_EQ(m.counts[0], 5);
}

TEST(MeanShift, GaussianWeightsAreTruncatedAtThreeBandwidths) {
  const double w = std::exp(-4.5);
  // A point at exactly 3 h is in (<=): the first mean from 0 is 3 w / (1 + w).
  MeanShiftResult r = shift(col({0, 3}), 1.0, MeanShiftKernel::Gaussian, col({0}), 0, 1e-3, 1);
  EXPECT_NEAR(r.centers(0, 0), 3 * w / (1 + w), 1e-15);
  EXPECT_NEAR(r.intensity[0], 1 + w, 1e-15);
  // Just beyond 3 h it has no pull at all.
  r = shift(col({0, 3.0001}), 1.0, MeanShiftKernel::Gaussian, col({0}), 300, 1e-3, 1);
  EXPECT_EQ(r.centers(0, 0), 0.0);
  EXPECT_TRUE(r.converged[0]);
}

TEST(MeanShift, GaussianFindsTheDiscCentres) {
  const std::vector<std::array<double, 2>> c = {{0, 0}, {12, 1}, {3, 11}};
  const RowMatrixX p = discs(c, 2.0, 0.1);
  const double h = 1.5;
  for (const bool bins : {true, false}) {
    const RowMatrixX seeds = bins ? bin_seeds(p, h, 1) : p;
    const MeanShiftResult r = shift(p, h, MeanShiftKernel::Gaussian, seeds, 300, 1e-4, 0);
    ASSERT_EQ(r.centers.rows(), 3);
    int found = 0;
    for (const auto& ci : c)
      for (Index k = 0; k < 3; ++k)
        if (std::hypot(r.centers(k, 0) - ci[0], r.centers(k, 1) - ci[1]) < 1e-3 * h) ++found;
    EXPECT_EQ(found, 3);
    EXPECT_EQ(r.counts.sum(), p.rows());
    EXPECT_EQ(r.counts.minCoeff(), r.counts.maxCoeff());  // equal discs, equal clusters
  }
}

TEST(MeanShift, SameAnswerForEveryThreadCount) {
  const RowMatrixX p = random_blobs(3000, 11u);
  for (const auto kernel : {MeanShiftKernel::Flat, MeanShiftKernel::Gaussian}) {
    const RowMatrixX seeds = bin_seeds(p, 0.5, 1);
    const MeanShiftResult a = shift(p, 1.0, kernel, seeds, 300, 1e-3, 1);
    for (int t : {2, 3, 8, 0}) {
      const MeanShiftResult b = shift(p, 1.0, kernel, seeds, 300, 1e-3, t);
      EXPECT_EQ(a.centers, b.centers) << t;  // bitwise
      EXPECT_EQ(a.intensity, b.intensity);
      EXPECT_EQ(a.labels, b.labels);
      EXPECT_EQ(a.counts, b.counts);
      EXPECT_EQ(a.n_iter, b.n_iter);
      EXPECT_EQ(a.converged, b.converged);
    }
  }
}

TEST(MeanShift, LabelsAreNearestCentreAndCountsAddUp) {
  const RowMatrixX p = random_blobs(1500, 4u);
  const MeanShiftResult r = shift(p, 0.8, MeanShiftKernel::Flat, p, 300, 1e-3, 0);
  ASSERT_GE(r.centers.rows(), 3);
  Eigen::VectorXi counts = Eigen::VectorXi::Zero(r.centers.rows());
  for (Index i = 0; i < p.rows(); ++i) {
    Index best = 0;
    (r.centers.rowwise() - p.row(i)).rowwise().squaredNorm().minCoeff(&best);
    EXPECT_EQ(r.labels[i], best);
    ++counts[best];
  }
  EXPECT_EQ(counts, r.counts);
  // Kept centres are more than h apart.
  for (Index a = 0; a < r.centers.rows(); ++a)
    for (Index b = a + 1; b < r.centers.rows(); ++b)
      EXPECT_GT((r.centers.row(a) - r.centers.row(b)).norm(), 0.8);
  EXPECT_EQ(r.n_iter.size(), p.rows());
}

TEST(BinSeeds, RoundsHalfToEvenKeepsFirstAppearanceOrderAndFrequency) {
  // 0.5 -> 0, 1.5 -> 2, 2.5 -> 2, 3.4 -> 3, -0.4 -> -0 (= 0), 2.2 -> 2
  const RowMatrixX p = col({2.5, 0.5, 1.5, 3.4, -0.4, 2.2});
  RowMatrixX s = bin_seeds(p, 1.0, 1);
  EXPECT_EQ(s, col({2, 0, 3}));
  s = bin_seeds(p, 1.0, 2);
  EXPECT_EQ(s, col({2, 0}));
  // bin_size 0.5: keys 5, 1, 3, 7, -1, 4, each a bin of its own, so none holds 2 points.
  expect_throws_naming([&] { bin_seeds(p, 0.5, 2); }, "min_bin_freq");
  EXPECT_EQ(bin_seeds(p, 0.5, 1), p);
  // Seeds are cells scaled by bin_size.
  EXPECT_EQ(bin_seeds(col({0.1, 0.2, 3.0}), 2.0, 1), col({0, 4}));
  // Every point in a bin of its own: the points themselves are the seeds.
  const RowMatrixX q = col({0.1, 1.2, 2.3});
  EXPECT_EQ(bin_seeds(q, 1.0, 1), q);
  // Seeds are float32 products, scikit-learn's: 0.0121 / 0.004 -> cell 3 -> 3f * 0.004f.
  EXPECT_EQ(bin_seeds(col({0.0121, 0.0122}), 0.004, 1)(0, 0),
            static_cast<double>(3.0f * static_cast<float>(0.004)));
  EXPECT_NE(bin_seeds(col({0.0121, 0.0122}), 0.004, 1)(0, 0), 3 * 0.004);
  // Two dimensions: cells are whole rows.
  RowMatrixX p2(4, 2);
  p2 << 0.1, 0.9, 0.2, 1.1, 0.1, 2.0, 1.9, 0.9;
  RowMatrixX want(3, 2);
  want << 0, 1, 0, 2, 2, 1;
  EXPECT_EQ(bin_seeds(p2, 1.0, 1), want);
}

TEST(MeanShift, BadInputThrowsNamingTheArgument) {
  const RowMatrixX p = random_blobs(20, 1u);
  const auto F = MeanShiftKernel::Flat;
  expect_throws_naming([&] { shift(RowMatrixX(0, 2), 1.0, F, p, 300, 1e-3); }, "points");
  expect_throws_naming([&] { shift(RowMatrixX(3, 0), 1.0, F, RowMatrixX(3, 0)); }, "points");
  for (double bad : {std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    RowMatrixX q = p;
    q(3, 1) = bad;
    expect_throws_naming([&] { shift(q, 1.0, F, p); }, "points");
    expect_throws_naming([&] { shift(p, 1.0, F, q); }, "seeds");
    expect_throws_naming([&] { shift(p, bad, F, p); }, "bandwidth");
    expect_throws_naming([&] { shift(p, 1.0, F, p, 300, bad); }, "tol");
    expect_throws_naming([&] { bin_seeds(q, 1.0); }, "points");
    expect_throws_naming([&] { bin_seeds(p, bad); }, "bin_size");
  }
  for (double bad : {0.0, -1.0, 1e-300, 1e300})
    expect_throws_naming([&] { shift(p, bad, F, p); }, "bandwidth");
  expect_throws_naming([&] { shift(p, 1.0, F, RowMatrixX(0, 2)); }, "seeds");
  expect_throws_naming([&] { shift(p, 1.0, F, RowMatrixX::Zero(4, 3)); }, "seeds");
  expect_throws_naming([&] { shift(p, 1.0, F, p, -1); }, "max_iter");
  expect_throws_naming([&] { shift(p, 1.0, F, p, 300, -1e-3); }, "tol");
  expect_throws_naming([&] { shift(p, 1.0, static_cast<MeanShiftKernel>(7), p); }, "kernel");
  expect_throws_naming([&] { bin_seeds(p, 0.0); }, "bin_size");
  expect_throws_naming([&] { bin_seeds(p, 1.0, 0); }, "min_bin_freq");
  expect_throws_naming([&] { bin_seeds(col({1e300}), 1e-300); }, "bin_size");
  expect_throws_naming([&] { shift(p, 1.0, F, p, 300, 1e-3, -1); }, "threads");
}

TEST(MeanShiftOptions, DefaultsAreValidAndBadFieldsAreNamed) {
  MeanShiftOptions o;
  EXPECT_EQ(o.kernel, MeanShiftKernel::Gaussian);
  EXPECT_EQ(o.max_iter, 300);
  EXPECT_EQ(o.tol, 1e-3);
  EXPECT_EQ(o.threads, 0);
  o.validate();
  const RowMatrixX p = random_blobs(20, 1u);
  // The default options are what mean_shift uses without any.
  const MeanShiftResult a = mean_shift(p, 1.0, p), b = mean_shift(p, 1.0, p, o);
  EXPECT_EQ(a.centers, b.centers);
  auto bad = [](auto change) {
    MeanShiftOptions q;
    change(q);
    return q;
  };
  expect_throws_naming([&] { bad([](auto& q) { q.max_iter = -1; }).validate(); }, "max_iter: ");
  expect_throws_naming([&] { bad([](auto& q) { q.tol = -1.0; }).validate(); }, "tol: ");
  expect_throws_naming([&] { bad([](auto& q) { q.tol = INFINITY; }).validate(); }, "tol: ");
  expect_throws_naming([&] { bad([](auto& q) { q.threads = -2; }).validate(); }, "threads: ");
  expect_throws_naming(
      [&] { bad([](auto& q) { q.kernel = static_cast<MeanShiftKernel>(9); }).validate(); },
      "kernel: ");
}

TEST(MeanShiftExp, MatchesStdExpToAFewUlp) {
  double worst = 0.0;
  for (int i = 0; i <= 200000; ++i) {
    const double x = -5.0 * i / 200000.0;
    worst = std::max(worst, std::abs(detail::exp_nonpositive(x) / std::exp(x) - 1.0));
  }
  for (double x = -700.0; x < 0.0; x += 0.37)
    worst = std::max(worst, std::abs(detail::exp_nonpositive(x) / std::exp(x) - 1.0));
  EXPECT_LT(worst, 1e-15);
  EXPECT_EQ(detail::exp_nonpositive(0.0), 1.0);
  EXPECT_GE(detail::exp_nonpositive(-1e9), 0.0);  // clamped, never NaN or garbage
}

}  // namespace
