#pragma once
// Mean-shift clustering of force-map points (seed paper 1, FM-2): the points above the mean force
// are clustered and each mode is a tumour centroid.
//
// With the flat kernel this reproduces scikit-learn's MeanShift (same seeds -> same centres up to
// summation order, same labels); the Gaussian kernel, the paper's choice, follows the same rules
// with weights exp(-d^2 / (2 h^2)) truncated at d <= 3 h.
#include <Eigen/Core>
#include <string>

#include "common/validate.hpp"

namespace rmis::forcemap {

enum class MeanShiftKernel { Gaussian, Flat };

inline constexpr EnumName<MeanShiftKernel> kMeanShiftKernels[] = {
    {MeanShiftKernel::Gaussian, "gaussian"},
    {MeanShiftKernel::Flat, "flat"},
};

// How mean_shift climbs (the bandwidth is part of the data's scale, so an argument of its own).
// The defaults here are the only ones: the binding and the Python wrapper read them from it.
struct MeanShiftOptions {
  MeanShiftKernel kernel = MeanShiftKernel::Gaussian;
  // Each seed climbs until its shift is <= tol * h or it has completed max_iter iterations
  // (scikit-learn's rule, so up to max_iter + 1 means). max_iter >= 0; tol finite, >= 0.
  int max_iter = 300;
  double tol = 1e-3;
  int threads = 0;  // >= 0; 0: hardware_threads(). The result does not depend on it.

  // Throws std::invalid_argument naming the first bad field; mean_shift calls it first.
  void validate() const;
};

struct MeanShiftResult {
  RowMatrixX centers;                        // (K, d) merged modes, by decreasing intensity
  Eigen::VectorXd intensity;                 // (K,) points within h (flat) or kernel weight sum
                                             //      (Gaussian) at each centre's last step
  Eigen::VectorXi labels;                    // (N,) index of the nearest centre
  Eigen::VectorXi counts;                    // (K,) points labelled to each centre
  Eigen::VectorXi n_iter;                    // (S,) iterations each seed completed
  Eigen::Matrix<bool, Eigen::Dynamic, 1> converged;  // (S,) stopped by the tol rule: not by
                                                     // max_iter, not dropped (empty neighbourhood)
};

// points (N, d) and seeds (S, d): N, S >= 1, finite. bandwidth h > 0. Each seed climbs as
// options say; a seed whose neighbourhood (d <= h flat, d <= 3 h Gaussian) becomes empty is
// dropped. Modes equal to the last bit are one candidate; candidates sorted by (intensity,
// coordinates) descending are kept greedily, each kept one removing the others within h.
MeanShiftResult mean_shift(const Eigen::Ref<const RowMatrixX>& points, double bandwidth,
                           const Eigen::Ref<const RowMatrixX>& seeds,
                           const MeanShiftOptions& options = {});

// scikit-learn's bin seeding: each point goes to the grid cell round(x / bin_size) (half to even);
// cells holding >= min_bin_freq points, in order of first appearance, give seeds cell * bin_size,
// computed in float32 as scikit-learn does. When every point has a cell of its own, the points
// themselves are returned.
RowMatrixX bin_seeds(const Eigen::Ref<const RowMatrixX>& points, double bin_size,
                     int min_bin_freq = 1);

namespace detail {
// exp(x) for x <= 0 to about 1 ulp, written so that loops over it vectorise (std::exp does not
// without -ffast-math). Exposed for its test.
double exp_nonpositive(double x);
}  // namespace detail

}  // namespace rmis::forcemap
