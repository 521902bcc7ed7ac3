// rmis._core.control: thin bindings of cpp/control/. Logic lives in the C++ sources.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings/repr.hpp"
#include "control/admittance.hpp"
#include "control/kinematics.hpp"
#include "control/rcm_controller.hpp"
#include "common/validate.hpp"

namespace py = pybind11;
using namespace rmis::control;
using rmis::bindings::fields_repr;

namespace {

// def_readwrite that also records the field's name, so Python can loop over the fields of the
// C++ struct (the single table of names and defaults) instead of listing them again.
template <class T>
class FieldTable {
 public:
  explicit FieldTable(py::class_<T>& cls) : cls_(cls) {}
  template <class V>
  FieldTable& field(const char* name, V T::*member) {
    cls_.def_readwrite(name, member);
    names_.append(name);
    return *this;
  }
  ~FieldTable() { cls_.attr("FIELDS") = py::tuple(names_); }

 private:
  py::class_<T>& cls_;
  py::list names_;
};

void bind_kinematics(py::module_& m) {
  py::class_<JointSpec>(m, "JointSpec",
                        "One URDF joint: origin (xyz, rpy) from the parent link, then a rotation "
                        "about axis. type: 'revolute', 'continuous' or 'fixed'.")
      .def(py::init([](std::string name, std::string type, const Eigen::Vector3d& xyz,
                       const Eigen::Vector3d& rpy, const Eigen::Vector3d& axis, double lower,
                       double upper, double velocity, std::string child) {
             return JointSpec{std::move(name), std::move(type), xyz,      rpy, axis,
                              lower,           upper,           velocity, std::move(child)};
           }),
           py::arg("name"), py::arg("type"), py::arg("xyz"), py::arg("rpy"),
           py::arg("axis") = Eigen::Vector3d::UnitZ().eval(),
           py::arg("lower") = -std::numeric_limits<double>::infinity(),
           py::arg("upper") = std::numeric_limits<double>::infinity(),
           py::arg("velocity") = std::numeric_limits<double>::infinity(),
           py::arg("child") = std::string())
      .def_readonly("name", &JointSpec::name)
      .def_readonly("type", &JointSpec::type)
      .def_readonly("xyz", &JointSpec::xyz)
      .def_readonly("rpy", &JointSpec::rpy)
      .def_readonly("axis", &JointSpec::axis)
      .def_readonly("lower", &JointSpec::lower)
      .def_readonly("upper", &JointSpec::upper)
      .def_readonly("velocity", &JointSpec::velocity)
      .def_readonly("child", &JointSpec::child)
      .def("__repr__", &fields_repr);

  py::class_<PoseJacobian>(m, "PoseJacobian", "Tip pose (4x4) and its 6 x n Jacobian [v; w].")
      .def_readonly("pose", &PoseJacobian::pose)
      .def_readonly("jacobian", &PoseJacobian::jacobian)
      .def("__repr__", &fields_repr);

  py::class_<IkOptions> ik_options(m, "IkOptions",
                                   "Kinematics.ik settings: tolerance (m, rad), iterations, λ.");
  ik_options.def(py::init<>())
      .def("validate", &IkOptions::validate)
      .def("__repr__", &fields_repr);
  FieldTable<IkOptions>(ik_options)
      .field("tolerance", &IkOptions::tolerance)
      .field("max_iterations", &IkOptions::max_iterations)
      .field("damping", &IkOptions::damping);

  py::class_<Kinematics>(m, "Kinematics",
                         "KDL chain of the joints (base link to tip link, chain order).")
      .def(py::init<const std::vector<JointSpec>&>(), py::arg("joints"))
      .def_property_readonly("n_joints", &Kinematics::n_joints)
      .def_property_readonly("joint_names", &Kinematics::joint_names)
      .def_property_readonly("lower", &Kinematics::lower)
      .def_property_readonly("upper", &Kinematics::upper)
      .def_property_readonly("velocity_limit", &Kinematics::velocity_limit)
      .def(
          "fk",
          [](const Kinematics& k, const Eigen::Ref<const Eigen::VectorXd>& q,
             const std::optional<std::string>& link) { return link ? k.fk(q, *link) : k.fk(q); },
          py::arg("q"), py::arg("link") = py::none(),
          "4x4 pose of the tip (or of the frame of `link`) in the base frame.")
      .def("fk_jacobian",
           py::overload_cast<const Eigen::Ref<const Eigen::VectorXd>&>(&Kinematics::fk_jacobian,
                                                                       py::const_),
           py::arg("q"), "Tip pose and 6 x n geometric Jacobian [v; w] of its origin, base frame.")
      .def(
          "ik",
          [](const Kinematics& k, const Eigen::Ref<const Eigen::VectorXd>& position,
             const std::optional<Eigen::VectorXd>& axis,
             const std::optional<Eigen::VectorXd>& q0, const IkOptions& options) {
            if (!q0) rmis::invalid("q0", "is required: it selects the IK branch");
            return k.ik(position, axis, *q0, options);
          },
          py::arg("position"), py::arg("axis") = py::none(), py::arg("q0") = py::none(),
          py::arg("options") = IkOptions{},
          "Joint angles putting the tip at position (base frame) with its z along axis (roll "
          "free), damped least squares from q0. ValueError naming position if not reached.");
}

void bind_admittance(py::module_& m) {
  py::class_<AdmittanceParams> admittance_params(
      m, "AdmittanceParams", "Per-axis M (kg), K (N/m), D (N·s/m; NaN: critically damped).");
  admittance_params.def(py::init<>()).def("__repr__", &fields_repr);
  FieldTable<AdmittanceParams>(admittance_params)
      .field("mass", &AdmittanceParams::mass)
      .field("stiffness", &AdmittanceParams::stiffness)
      .field("damping", &AdmittanceParams::damping);

  py::class_<Admittance>(m, "Admittance",
                         "M ë + D ė + K e = u per axis, zero-order-hold exact at period dt.")
      .def(py::init<const AdmittanceParams&, double>(), py::arg("params"), py::arg("dt"))
      .def("step", &Admittance::step, py::arg("force_error"),
           "Advance one tick with u = F_ext − F_ref held over it; returns e.")
      .def("reset", &Admittance::reset)
      .def_property_readonly("error", &Admittance::error)
      .def_property_readonly("error_rate", &Admittance::error_rate)
      .def_property_readonly("damping", &Admittance::damping)
      .def_property_readonly("dt", &Admittance::dt)
      .def("phi", &Admittance::phi, py::arg("axis"))
      .def("gamma", &Admittance::gamma, py::arg("axis"));
}

void bind_controller(py::module_& m) {
  py::class_<ControllerParams> params(
      m, "ControllerParams",
      "Controller settings; SI units, base frame. FIELDS lists them; see docs/control.md.");
  params.def(py::init<>())
      .def("validate", &ControllerParams::validate, "ValueError naming the first bad field.")
      .def("__repr__", &fields_repr);
  FieldTable<ControllerParams>(params)
      .field("dt", &ControllerParams::dt)
      .field("trocar", &ControllerParams::trocar)
      .field("task_rotation", &ControllerParams::task_rotation)
      .field("admittance", &ControllerParams::admittance)
      .field("force_reference", &ControllerParams::force_reference)
      .field("force_limit", &ControllerParams::force_limit)
      .field("hold_fraction", &ControllerParams::hold_fraction)
      .field("release_fraction", &ControllerParams::release_fraction)
      .field("retract_distance", &ControllerParams::retract_distance)
      .field("retract_speed", &ControllerParams::retract_speed)
      .field("max_tip_speed", &ControllerParams::max_tip_speed)
      .field("tip_speed_limit", &ControllerParams::tip_speed_limit)
      .field("rcm_limit", &ControllerParams::rcm_limit)
      .field("max_offset", &ControllerParams::max_offset)
      .field("min_insertion", &ControllerParams::min_insertion)
      .field("max_insertion", &ControllerParams::max_insertion)
      .field("joint_limit_margin", &ControllerParams::joint_limit_margin)
      .field("ik_max_iterations", &ControllerParams::ik_max_iterations)
      .field("ik_tolerance", &ControllerParams::ik_tolerance)
      .field("ik_damping", &ControllerParams::ik_damping);

  // The names are the C++ ones (mode_name, fault_name), so Python compares with the same words.
  py::enum_<Mode>(m, "Mode", "Controller mode.")
      .value(mode_name(Mode::Idle), Mode::Idle)
      .value(mode_name(Mode::Tracking), Mode::Tracking)
      .value(mode_name(Mode::Retracting), Mode::Retracting)
      .value(mode_name(Mode::Fault), Mode::Fault);
  py::enum_<Fault>(m, "Fault", "Why the controller faulted (none: it did not).")
      .value(fault_name(Fault::None), Fault::None)
      .value(fault_name(Fault::NonFiniteWrench), Fault::NonFiniteWrench)
      .value(fault_name(Fault::NonFiniteJoints), Fault::NonFiniteJoints)
      .value(fault_name(Fault::JointLimit), Fault::JointLimit)
      .value(fault_name(Fault::TipSpeed), Fault::TipSpeed)
      .value(fault_name(Fault::Rcm), Fault::Rcm)
      .value(fault_name(Fault::Ik), Fault::Ik);

  py::class_<ControllerState>(m, "ControllerState", "The controller after a step.")
      .def_readonly("mode", &ControllerState::mode)
      .def_readonly("fault", &ControllerState::fault)
      .def_readonly("fault_reason", &ControllerState::fault_reason)
      .def_readonly("ticks", &ControllerState::ticks)
      .def_readonly("offset", &ControllerState::offset)
      .def_readonly("offset_rate", &ControllerState::offset_rate)
      .def_readonly("tip_command", &ControllerState::tip_command)
      .def_readonly("tip_measured", &ControllerState::tip_measured)
      .def_readonly("force", &ControllerState::force)
      .def_readonly("rcm_error", &ControllerState::rcm_error)
      .def_readonly("rcm_error_command", &ControllerState::rcm_error_command)
      .def_readonly("insertion", &ControllerState::insertion)
      .def_readonly("roll", &ControllerState::roll)
      .def_readonly("tip_speed", &ControllerState::tip_speed)
      .def_readonly("ik_iterations", &ControllerState::ik_iterations)
      .def_readonly("ik_residual", &ControllerState::ik_residual)
      .def_readonly("retractions", &ControllerState::retractions)
      .def_readonly("holding", &ControllerState::holding)
      .def_readonly("q_command", &ControllerState::q_command)
      .def("__repr__", &fields_repr);

  // step is a few microseconds: releasing the GIL would cost more than it frees.
  py::class_<RcmImpedanceController>(m, "RcmImpedanceController",
                                     "RCM-constrained admittance controller; one step per tick.")
      .def(py::init<Kinematics, const ControllerParams&>(), py::arg("kinematics"),
           py::arg("params"))
      .def("step", &RcmImpedanceController::step, py::arg("x_desired"),
           py::arg("wrench_measured"), py::arg("q_measured"), py::arg("roll") = py::none(),
           "One tick: desired tip (3, base frame), measured wrench (6, tip frame), measured "
           "joints (n); roll about the shaft (rad) or None to carry it over. Returns q_command.")
      .def("reset", &RcmImpedanceController::reset,
           "Back to idle (clears a fault); the next step starts from its q_measured.")
      .def("set_force_reference", &RcmImpedanceController::set_force_reference,
           py::arg("force_reference"))
      .def_property_readonly("state", &RcmImpedanceController::state,
                             py::return_value_policy::copy)
      .def_property_readonly("params", &RcmImpedanceController::params,
                             py::return_value_policy::copy)
      .def_property_readonly("kinematics", &RcmImpedanceController::kinematics,
                             py::return_value_policy::copy)
      .def_property_readonly("damping",
                             [](const RcmImpedanceController& c) {
                               return c.admittance().damping();
                             })
      .def_static("roll_reference", &RcmImpedanceController::roll_reference, py::arg("shaft"));
}

}  // namespace

void bind_control(py::module_& m) {
  bind_kinematics(m);
  bind_admittance(m);
  bind_controller(m);
}
