// rmis._core.forcemap: thin bindings of cpp/forcemap/. Logic lives in the C++ sources; the
// option structs' defaults live in their C++ declarations and are read from there by Python.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings/repr.hpp"
#include "forcemap/delaunay.hpp"
#include "forcemap/interpolation.hpp"
#include "forcemap/mean_shift.hpp"

namespace py = pybind11;
using namespace rmis;
using rmis::bindings::fields_repr;

namespace {

// A py::enum_ whose members are the C++ name table's strings, so that Python converts an
// option string with Enum.__members__[name] and no second list of names exists.
template <class E, std::size_t N>
void bind_enum(py::module_& m, const char* name, const EnumName<E> (&table)[N], const char* doc) {
  py::enum_<E> e(m, name, doc);
  for (const auto& entry : table) e.value(entry.name, entry.value);
}

void bind_interpolation(py::module_& m) {
  using forcemap::InterpolationOptions;
  bind_enum(m, "InterpolationMethod", forcemap::kInterpolationMethods,
            "linear: barycentric on the Delaunay triangulation (scipy's griddata). mls: moving "
            "least squares, quadratic basis, compact bell weight (1 - r²/R²)⁴.");
  py::class_<InterpolationOptions>(m, "InterpolationOptions",
                                   "How interpolate_grid works; a default-constructed one holds "
                                   "the defaults.")
      .def(py::init<>())
      .def_readwrite("method", &InterpolationOptions::method)
      .def_readwrite("fill", &InterpolationOptions::fill,
                     "Value of the nodes outside the samples' convex hull.")
      .def_readwrite("radius", &InterpolationOptions::radius,
                     "MLS support radius (m); 0 picks default_mls_radius(xy).")
      .def_readwrite("threads", &InterpolationOptions::threads,
                     "Worker threads, 0 for all (RMIS_NUM_THREADS or the CPUs available); the "
                     "result does not depend on it.")
      .def_readwrite("pool_fraction", &InterpolationOptions::pool_fraction,
                     "MLS pools samples in cells of pool_fraction × radius; 0: the exact sum.")
      .def("validate", &InterpolationOptions::validate,
           "Raise ValueError naming the first bad field.")
      .def("__repr__", &fields_repr);

  m.def("interpolate_grid", &forcemap::interpolate_grid, py::arg("xy"), py::arg("values"),
        py::arg("grid_x"), py::arg("grid_y"),
        py::arg_v("options", InterpolationOptions{}, "InterpolationOptions()"),
        py::call_guard<py::gil_scoped_release>(),
        "Interpolate scattered samples (N×2 xy, N values) on the grid (grid_x, grid_y); returns "
        "(len(grid_y), len(grid_x)).");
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
  using forcemap::MeanShiftOptions;
  using forcemap::MeanShiftResult;
  bind_enum(m, "MeanShiftKernel", forcemap::kMeanShiftKernels,
            "gaussian: exp(-d²/2h²) truncated at d <= 3h (the seed paper's). flat: d <= h "
            "(scikit-learn's MeanShift).");
  py::class_<MeanShiftOptions>(m, "MeanShiftOptions",
                               "How mean_shift climbs; a default-constructed one holds the "
                               "defaults.")
      .def(py::init<>())
      .def_readwrite("kernel", &MeanShiftOptions::kernel)
      .def_readwrite("max_iter", &MeanShiftOptions::max_iter,
                     "Iterations per seed before it stops unconverged (>= 0).")
      .def_readwrite("tol", &MeanShiftOptions::tol,
                     "A seed stops when its shift is <= tol × bandwidth.")
      .def_readwrite("threads", &MeanShiftOptions::threads,
                     "Worker threads, 0 for all (RMIS_NUM_THREADS or the CPUs available); the "
                     "result does not depend on it.")
      .def("validate", &MeanShiftOptions::validate,
           "Raise ValueError naming the first bad field.")
      .def("__repr__", &fields_repr);

  // Read-only views of the result's arrays; they keep the result alive.
  py::class_<MeanShiftResult>(m, "MeanShiftResult", "What mean_shift found.")
      .def_readonly("centers", &MeanShiftResult::centers,
                    "(K, d) merged modes, by decreasing intensity.")
      .def_readonly("labels", &MeanShiftResult::labels, "(N,) index of each point's centre.")
      .def_readonly("counts", &MeanShiftResult::counts, "(K,) points labelled to each centre.")
      .def_readonly("intensity", &MeanShiftResult::intensity,
                    "(K,) points within h (flat) or kernel weight sum (Gaussian) at each mode.")
      .def_readonly("n_iter", &MeanShiftResult::n_iter, "(S,) iterations each seed completed.")
      .def_readonly("converged", &MeanShiftResult::converged,
                    "(S,) the seed stopped by the tol rule.")
      .def("__repr__", &fields_repr);

  m.def("mean_shift", &forcemap::mean_shift, py::arg("points"), py::arg("bandwidth"),
        py::arg("seeds"), py::arg_v("options", MeanShiftOptions{}, "MeanShiftOptions()"),
        py::call_guard<py::gil_scoped_release>(),
        "Mean-shift modes of points (N×d) climbed from seeds (S×d) with bandwidth h.");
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
