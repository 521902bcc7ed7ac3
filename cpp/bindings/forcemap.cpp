// rmis._core.forcemap: thin bindings of cpp/forcemap/. Logic lives in the C++ sources.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "forcemap/delaunay.hpp"
#include "forcemap/interpolation.hpp"
#include "forcemap/mean_shift.hpp"

namespace py = pybind11;
using namespace rmis;

namespace {

void bind_interpolation(py::module_& m) {
  m.def(
      "interpolate_grid",
      [](const Eigen::Ref<const RowMatrixX>& xy, const Eigen::Ref<const Eigen::VectorXd>& values,
         const Eigen::Ref<const Eigen::VectorXd>& grid_x,
         const Eigen::Ref<const Eigen::VectorXd>& grid_y, const std::string& method, double fill,
         double radius, double pool_fraction, unsigned threads) {
        forcemap::InterpolationOptions o;
        o.method = forcemap::parse_interpolation_method(method);
        o.fill = fill;
        o.radius = radius;
        o.pool_fraction = pool_fraction;
        o.threads = threads;
        return forcemap::interpolate_grid(xy, values, grid_x, grid_y, o);
      },
      py::arg("xy"), py::arg("values"), py::arg("grid_x"), py::arg("grid_y"),
      py::arg("method") = "linear", py::arg("fill") = std::numeric_limits<double>::quiet_NaN(),
      py::arg("radius") = 0.0, py::arg("pool_fraction") = 1.0 / 16.0, py::arg("threads") = 0u,
      py::call_guard<py::gil_scoped_release>(),
      "Interpolate scattered samples (N×2 xy, N values) on the grid (grid_x, grid_y); returns "
      "(len(grid_y), len(grid_x)). method: 'linear' (Delaunay barycentric) or 'mls'.");
  m.def("default_mls_radius", &forcemap::default_mls_radius, py::arg("xy"),
        py::call_guard<py::gil_scoped_release>(),
        "The MLS support radius used when radius=0: 4 × the 95th percentile of the "
        "circumradii of the Delaunay triangles whose circumcentre lies in the samples' convex "
        "hull.");
  m.def(
      "delaunay",
      [](const Eigen::Ref<const RowMatrixX>& xy) {
        if (xy.cols() != 2) invalid("xy", "must have shape (N, 2)");
        const auto t = forcemap::delaunay(Points2(xy));
        Eigen::Matrix<std::int32_t, Eigen::Dynamic, 3, Eigen::RowMajor> tri(t.size(), 3);
        std::copy(t.triangles.begin(), t.triangles.end(), tri.data());
        return tri;
      },
      py::arg("xy"), py::call_guard<py::gil_scoped_release>(),
      "Delaunay triangulation of distinct points (N×2): (T, 3) vertex indices, counter-clockwise.");
}

void bind_mean_shift(py::module_& m) {
  m.def(
      "mean_shift",
      [](const Eigen::Ref<const RowMatrixX>& points, double bandwidth,
         const Eigen::Ref<const RowMatrixX>& seeds, const std::string& kernel, int max_iter,
         double tol, unsigned threads) {
        auto r = forcemap::mean_shift(points, bandwidth, forcemap::parse_mean_shift_kernel(kernel),
                                      seeds, max_iter, tol, threads);
        return std::make_tuple(std::move(r.centers), std::move(r.labels), std::move(r.counts),
                               std::move(r.intensity), std::move(r.n_iter),
                               std::move(r.converged));
      },
      py::arg("points"), py::arg("bandwidth"), py::arg("seeds"), py::arg("kernel") = "gaussian",
      py::arg("max_iter") = 300, py::arg("tol") = 1e-3, py::arg("threads") = 0u,
      py::call_guard<py::gil_scoped_release>(),
      "Mean-shift modes of points (N×d) climbed from seeds (S×d) with bandwidth h; kernel "
      "'gaussian' (exp(-d²/2h²), d <= 3h) or 'flat' (d <= h, scikit-learn's MeanShift). Returns "
      "(centers K×d, labels N, counts K, intensity K, n_iter S, converged S).");
  m.def("bin_seeds", &forcemap::bin_seeds, py::arg("points"), py::arg("bin_size"),
        py::arg("min_bin_freq") = 1, py::call_guard<py::gil_scoped_release>(),
        "scikit-learn's bin seeding: cells round(x / bin_size) holding >= min_bin_freq points, "
        "times bin_size, in order of first appearance; the points if every cell holds one.");
}

}  // namespace

void bind_forcemap(py::module_& m) {
  bind_interpolation(m);
  bind_mean_shift(m);
}
