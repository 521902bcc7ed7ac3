#include "control/rcm_controller.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

#include "common/validate.hpp"

namespace rmis::control {

namespace {

void require_vector(const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Index n,
                    const std::string& name) {
  if (v.size() != n)
    invalid(name, "must have " + format_number(n) + " entries, got " + format_number(v.size()));
}

// Rotation vector (axis × angle) of r; exact for small angles, unlike the skew part of r.
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa{Eigen::Quaterniond(r)};
  double angle = aa.angle();
  Eigen::Vector3d axis = aa.axis();
  if (angle > M_PI) {  // take the short way round
    angle = 2.0 * M_PI - angle;
    axis = -axis;
  }
  return axis * angle;
}

}  // namespace

const char* mode_name(Mode m) {
  switch (m) {
    case Mode::Idle:
      return "idle";
    case Mode::Tracking:
      return "tracking";
    case Mode::Retracting:
      return "retracting";
    case Mode::Fault:
      return "fault";
  }
  return "?";
}

const char* fault_name(Fault f) {
  switch (f) {
    case Fault::None:
      return "none";
    case Fault::NonFiniteWrench:
      return "non_finite_wrench";
    case Fault::NonFiniteJoints:
      return "non_finite_joints";
    case Fault::JointLimit:
      return "joint_limit";
    case Fault::TipSpeed:
      return "tip_speed";
    case Fault::Rcm:
      return "rcm";
    case Fault::Ik:
      return "ik";
  }
  return "?";
}

Eigen::Vector3d RcmImpedanceController::roll_reference(const Eigen::Vector3d& shaft) {
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - shaft.x() * shaft;
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitY() - shaft.y() * shaft;
  return x.normalized();
}

double RcmImpedanceController::line_distance(const Eigen::Vector3d& point,
                                             const Eigen::Vector3d& tip,
                                             const Eigen::Vector3d& axis) {
  return (point - tip).cross(axis).norm();
}

void ControllerParams::validate() const {
  require_positive_finite(dt, "dt");
  require_finite(trocar, "trocar");
  require_finite(force_reference, "force_reference");
  require_finite(task_rotation, "task_rotation");
  if ((task_rotation.transpose() * task_rotation - Eigen::Matrix3d::Identity())
              .cwiseAbs()
              .maxCoeff() > 1e-9 ||
      task_rotation.determinant() < 0.0)
    invalid("task_rotation", "must be a rotation matrix (orthonormal, determinant +1)");
  static_cast<void>(Admittance(admittance, dt));  // names "mass[k]", "stiffness[k]" or "damping[k]"
  require_positive_finite(force_limit, "force_limit");
  if (!(hold_fraction > 0.0 && hold_fraction <= 1.0))
    invalid("hold_fraction", "must be in (0, 1], got " + format_number(hold_fraction));
  if (!(release_fraction >= 0.0 && release_fraction < 1.0))
    invalid("release_fraction", "must be in [0, 1), got " + format_number(release_fraction));
  require_non_negative_finite(retract_distance, "retract_distance");
  require_positive_finite(retract_speed, "retract_speed");
  require_positive_finite(max_tip_speed, "max_tip_speed");
  require_positive_finite(tip_speed_limit, "tip_speed_limit");
  require_positive_finite(rcm_limit, "rcm_limit");
  require_positive_finite(max_offset, "max_offset");
  require_positive_finite(min_insertion, "min_insertion");
  if (std::isnan(max_insertion) || !(max_insertion > min_insertion))
    invalid("max_insertion", "must exceed min_insertion (inf for no limit), got " +
                                 format_number(max_insertion));
  require_non_negative_finite(joint_limit_margin, "joint_limit_margin");
  require_at_least(ik_max_iterations, 1, "ik_max_iterations");
  require_positive_finite(ik_tolerance, "ik_tolerance");
  require_non_negative_finite(ik_damping, "ik_damping");
}

namespace {
const ControllerParams& validated(const ControllerParams& p) {
  p.validate();
  return p;
}
}  // namespace

RcmImpedanceController::RcmImpedanceController(Kinematics kinematics, const ControllerParams& p)
    : kin_(std::move(kinematics)), params_(validated(p)), adm_(p.admittance, p.dt) {
  const int n = kin_.n_joints();
  lo_ = kin_.lower().array() + p.joint_limit_margin;
  hi_ = kin_.upper().array() - p.joint_limit_margin;
  for (int i = 0; i < n; ++i)
    if (lo_[i] > hi_[i])
      invalid("joint_limit_margin", "leaves no room inside the limits of " +
                                        kin_.joint_names()[i]);
  step_max_ = kin_.velocity_limit() * p.dt;
  q_ik_ = Eigen::VectorXd::Zero(n);
  state_.q_command = Eigen::VectorXd::Zero(n);
  jac_.resize(6, n);
}

void RcmImpedanceController::reset() {
  adm_.reset();
  const Eigen::VectorXd q = state_.q_command;
  state_ = ControllerState{};
  state_.q_command = q;
}

void RcmImpedanceController::set_force_reference(
    const Eigen::Ref<const Eigen::VectorXd>& force_reference) {
  require_vector(force_reference, 3, "force_reference");
  require_finite(force_reference, "force_reference");
  params_.force_reference = force_reference;
}

void RcmImpedanceController::fault(Fault f, const std::string& reason) {
  state_.mode = Mode::Fault;
  state_.fault = f;
  state_.fault_reason = reason;
}

void RcmImpedanceController::start(const Eigen::Ref<const Eigen::VectorXd>& q) {
  kin_.fk_unchecked(q, pose_);
  state_.q_command = q;
  q_ik_ = q;
  orientation_ = Eigen::Quaterniond(Eigen::Matrix3d(pose_.topLeftCorner<3, 3>())).normalized();
  state_.tip_command = pose_.topRightCorner<3, 1>();
  tip_prev_ = state_.tip_command;
  adm_.reset();
  state_.mode = Mode::Tracking;
}

// Sensor checks; false after a fault. Leaves the measured pose in state_.
bool RcmImpedanceController::measure(const Eigen::Ref<const Eigen::VectorXd>& wrench,
                                     const Eigen::Ref<const Eigen::VectorXd>& q) {
  const long tick = state_.ticks;
  if (!wrench.allFinite()) {
    fault(Fault::NonFiniteWrench,
          "wrench_measured: non-finite sensor reading (dropout) at tick " + format_number(tick));
    return false;
  }
  const int n = kin_.n_joints();
  for (int i = 0; i < n; ++i) {
    if (q[i] < kin_.lower()[i] || q[i] > kin_.upper()[i]) {
      fault(Fault::JointLimit, "joint limit: " + kin_.joint_names()[i] +
                                   " measured at " + format_number(q[i]) + " rad, outside [" +
                                   format_number(kin_.lower()[i]) + ", " +
                                   format_number(kin_.upper()[i]) + "]");
      return false;
    }
  }
  kin_.fk_unchecked(q, pose_);
  const Eigen::Vector3d tip = pose_.topRightCorner<3, 1>();
  const Eigen::Matrix3d rot = pose_.topLeftCorner<3, 3>();
  state_.tip_measured = tip;
  state_.force = rot * wrench.head<3>();
  state_.tip_speed = (tip - tip_prev_).norm() / params_.dt;
  tip_prev_ = tip;
  state_.rcm_error = line_distance(params_.trocar, tip, rot.col(2));
  if (state_.tip_speed > params_.tip_speed_limit) {
    fault(Fault::TipSpeed, "tip speed: measured " + format_number(state_.tip_speed) +
                               " m/s > limit " + format_number(params_.tip_speed_limit) + " m/s");
    return false;
  }
  if (state_.rcm_error > params_.rcm_limit) {
    fault(Fault::Rcm, "rcm: the shaft passes " + format_number(state_.rcm_error * 1e3) +
                          " mm from the trocar > limit " + format_number(params_.rcm_limit * 1e3) +
                          " mm");
    return false;
  }
  return true;
}

Eigen::Vector3d RcmImpedanceController::clamp_insertion(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d d = x - params_.trocar;
  const double len = d.norm();
  if (len >= params_.min_insertion && len <= params_.max_insertion) return x;
  // Keep the direction (the operator's aim), fix the depth; straight down if x is the trocar.
  const Eigen::Vector3d dir = len > 0.0 ? Eigen::Vector3d(d / len) : -Eigen::Vector3d::UnitZ();
  return params_.trocar +
         dir * std::clamp(len, params_.min_insertion, params_.max_insertion);
}

void RcmImpedanceController::track(const Eigen::Vector3d& x_desired) {
  const Eigen::Matrix3d& r = params_.task_rotation;
  adm_.step(r.transpose() * state_.force - params_.force_reference);
  Eigen::Vector3d e = adm_.error(), v = adm_.error_rate();
  const double en = e.norm();
  if (en > params_.max_offset) {
    // Saturate, and stop the offset from growing further outward (no wind-up).
    const Eigen::Vector3d u = e / en;
    e = u * params_.max_offset;
    v -= std::max(0.0, v.dot(u)) * u;
    adm_.set_state(e, v);
  }
  Eigen::Vector3d target = clamp_insertion(x_desired + r * e);
  state_.holding = state_.force.norm() > params_.hold_fraction * params_.force_limit;
  if (state_.holding) {
    // Near the limit the tip may move sideways but not further in along the shaft.
    const double now = (state_.tip_command - params_.trocar).norm();
    const Eigen::Vector3d d = target - params_.trocar;
    if (d.norm() > now) target = params_.trocar + d * (now / d.norm());
  }
  Eigen::Vector3d delta = target - state_.tip_command;
  const double dmax = params_.max_tip_speed * params_.dt, dn = delta.norm();
  if (dn > dmax) delta *= dmax / dn;
  state_.tip_command += delta;
}

void RcmImpedanceController::retract(const Eigen::Vector3d& x_desired) {
  const Eigen::Vector3d d = state_.tip_command - params_.trocar;
  const double ins = d.norm();
  const double next = std::max(params_.min_insertion, ins - params_.retract_speed * params_.dt);
  state_.tip_command = params_.trocar + d * (next / ins);
  const bool backed_off = retract_start_ - next >= params_.retract_distance ||
                          next <= params_.min_insertion;
  if (backed_off && state_.force.norm() <= params_.release_fraction * params_.force_limit) {
    // Resume from where the tip is: the offset takes up the gap, so tracking restarts smoothly
    // (through the admittance dynamics, or the slew where the offset saturates).
    Eigen::Vector3d e = params_.task_rotation.transpose() * (state_.tip_command - x_desired);
    if (e.norm() > params_.max_offset) e *= params_.max_offset / e.norm();
    adm_.set_state(e, Eigen::Vector3d::Zero());
    state_.mode = Mode::Tracking;
  }
}

Eigen::Quaterniond RcmImpedanceController::aim(const Eigen::Vector3d& tip,
                                               std::optional<double> roll) const {
  const Eigen::Vector3d shaft = (tip - params_.trocar).normalized();
  Eigen::Quaterniond target;
  if (roll) {
    const Eigen::Vector3d x0 = roll_reference(shaft), y0 = shaft.cross(x0);
    const Eigen::Vector3d x = std::cos(*roll) * x0 + std::sin(*roll) * y0;
    Eigen::Matrix3d r;
    r << x, shaft.cross(x), shaft;
    target = Eigen::Quaterniond(r);
  } else {
    // Parallel transport: the smallest rotation taking the last shaft onto the new one.
    const Eigen::Vector3d z_prev = orientation_ * Eigen::Vector3d::UnitZ();
    target = Eigen::Quaterniond::FromTwoVectors(z_prev, shaft) * orientation_;
  }
  return target.normalized();
}

bool RcmImpedanceController::solve_ik(const Eigen::Vector3d& p_target,
                                      const Eigen::Quaterniond& orientation, Eigen::VectorXd& q) {
  const Eigen::Matrix3d r_target = orientation.toRotationMatrix();
  const int n = kin_.n_joints();
  const double lam2 = params_.ik_damping * params_.ik_damping;
  q = q_ik_;
  Eigen::Matrix<double, 6, 1> err;
  double residual = 0.0;
  int it = 0;
  for (;; ++it) {
    kin_.fk_jacobian_unchecked(q, pose_, jac_);
    err.head<3>() = p_target - pose_.topRightCorner<3, 1>();
    err.tail<3>() = rotation_vector(r_target * pose_.topLeftCorner<3, 3>().transpose());
    residual = std::max(err.head<3>().norm(), err.tail<3>().norm());
    if (residual <= params_.ik_tolerance || it == params_.ik_max_iterations) break;
    // Damped least squares; the cap keeps the linearisation honest after a large jump.
    const Eigen::Matrix<double, 6, 6> a =
        jac_ * jac_.transpose() + lam2 * Eigen::Matrix<double, 6, 6>::Identity();
    Eigen::VectorXd dq = jac_.transpose() * a.ldlt().solve(err);
    const double big = dq.cwiseAbs().maxCoeff();
    if (big > 0.3) dq *= 0.3 / big;
    q = (q + dq).cwiseMax(lo_).cwiseMin(hi_);
  }
  state_.ik_iterations = it;
  state_.ik_residual = residual;
  if (residual > params_.ik_tolerance) {
    for (int i = 0; i < n; ++i) {
      if (q[i] <= lo_[i] || q[i] >= hi_[i]) {
        fault(Fault::JointLimit,
              "joint limit: " + kin_.joint_names()[i] +
                  " would pass its limit [" + format_number(lo_[i]) + ", " +
                  format_number(hi_[i]) + "] rad to reach the target");
        return false;
      }
    }
    fault(Fault::Ik, "ik: no solution within " + format_number(params_.ik_tolerance) + " after " +
                         format_number(params_.ik_max_iterations) + " iterations (residual " +
                         format_number(residual) + "); the target may be out of reach or singular");
    return false;
  }
  state_.rcm_error_command =
      line_distance(params_.trocar, pose_.topRightCorner<3, 1>(), pose_.block<3, 1>(0, 2));
  return true;
}

double RcmImpedanceController::joint_overspeed(const Eigen::VectorXd& q) const {
  return ((q - state_.q_command).cwiseAbs().array() / step_max_.array()).maxCoeff();
}

void RcmImpedanceController::command_joints() {
  Eigen::VectorXd delta = q_ik_ - state_.q_command;
  // One scale for all joints keeps the command on the straight joint-space line.
  const double over = joint_overspeed(q_ik_);
  if (over > 1.0) delta /= over;
  state_.q_command += delta;
}

const Eigen::VectorXd& RcmImpedanceController::step(
    const Eigen::Ref<const Eigen::VectorXd>& x_desired,
    const Eigen::Ref<const Eigen::VectorXd>& wrench_measured,
    const Eigen::Ref<const Eigen::VectorXd>& q_measured, std::optional<double> roll) {
  require_vector(x_desired, 3, "x_desired");
  require_finite(x_desired, "x_desired");
  require_vector(wrench_measured, 6, "wrench_measured");
  require_vector(q_measured, kin_.n_joints(), "q_measured");
  if (roll && !std::isfinite(*roll)) invalid("roll", "must be finite, or None for a free roll");
  if (state_.mode == Mode::Fault) {
    ++state_.ticks;
    return state_.q_command;  // hold
  }
  if (!q_measured.allFinite()) {
    if (state_.mode == Mode::Idle)
      invalid("q_measured", "non-finite on the first step: there is no pose to hold");
    fault(Fault::NonFiniteJoints,
          "q_measured: non-finite joint reading at tick " + format_number(state_.ticks));
    ++state_.ticks;
    return state_.q_command;
  }
  if (state_.mode == Mode::Idle) start(q_measured);
  const bool ok = measure(wrench_measured, q_measured);
  ++state_.ticks;
  if (!ok) return state_.q_command;

  const Eigen::Vector3d xd = x_desired;
  const Eigen::Vector3d tip_before = state_.tip_command;
  if (state_.mode == Mode::Tracking && state_.force.norm() > params_.force_limit) {
    state_.mode = Mode::Retracting;
    state_.holding = false;
    retract_start_ = (state_.tip_command - params_.trocar).norm();
    ++state_.retractions;
  }
  if (state_.mode == Mode::Retracting)
    retract(xd);
  else
    track(xd);

  Eigen::Quaterniond target = aim(state_.tip_command, roll);
  Eigen::VectorXd q;
  if (!solve_ik(state_.tip_command, target, q)) return state_.q_command;
  const double over = joint_overspeed(q);
  if (over > 1.0) {
    // The joints cannot follow this tick's tip step: shorten the step instead, so the command
    // stays on the RCM rather than cutting across it on a rate-limited joint-space line.
    state_.tip_command = tip_before + (state_.tip_command - tip_before) / over;
    target = aim(state_.tip_command, roll);
    if (!solve_ik(state_.tip_command, target, q)) return state_.q_command;
  }
  q_ik_ = q;
  orientation_ = target;
  command_joints();

  state_.offset = adm_.error();
  state_.offset_rate = adm_.error_rate();
  state_.insertion = (state_.tip_command - params_.trocar).norm();
  const Eigen::Vector3d shaft = orientation_ * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d x_axis = orientation_ * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x0 = roll_reference(shaft);
  state_.roll = std::atan2(x_axis.dot(shaft.cross(x0)), x_axis.dot(x0));
  return state_.q_command;
}

}  // namespace rmis::control
