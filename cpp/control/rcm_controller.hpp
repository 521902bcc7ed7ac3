#pragma once
// Remote-centre-of-motion (RCM) constrained, position-based impedance controller of a tool that
// enters the body through a trocar, one call per control tick (500 Hz in the seed paper).
//
// Per tick: the admittance offsets the desired tip by e (M ë + D ė + K e = F_ext − F_ref); the
// commanded tip slews toward x_desired + e no faster than max_tip_speed; the shaft is aimed from
// the trocar through that point (so the RCM holds by construction) with the roll carried over
// from the previous tick by parallel transport unless given; a damped Newton IK, warm-started
// from the previous solution, turns the pose into joint targets; the joint command is
// rate-limited to the joint speed limits, so it never jumps.
//
// Safety: a measured force above hold_fraction × force_limit stops the advance (the commanded
// insertion along the shaft may not grow); above force_limit the tip retracts along the shaft
// until the force is below release_fraction × force_limit and the tip has backed off
// retract_distance. A non-finite sensor reading, a joint outside its limits (measured, or needed
// by the IK), a measured tip speed above tip_speed_limit, a measured RCM error above rcm_limit or
// an IK failure latch a fault: the command then holds the last one until reset().
//
// Frames: positions are in the robot base frame; the wrench is in the tip (sensor) frame as the
// sensor reports it, and the controller turns it with the measured tip orientation; the
// admittance runs along the axes of a task frame (task_rotation, default the base frame).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <optional>
#include <string>

#include "control/admittance.hpp"
#include "control/kinematics.hpp"

namespace rmis::control {

struct ControllerParams {
  double dt = 0.002;                                     // s, control period
  Eigen::Vector3d trocar = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  // Orientation of the task frame in the base frame: the admittance runs per task axis, and
  // force_reference and the offset e are task-frame vectors.
  Eigen::Matrix3d task_rotation = Eigen::Matrix3d::Identity();
  AdmittanceParams admittance;                                // per task-frame axis
  Eigen::Vector3d force_reference = Eigen::Vector3d::Zero();  // N, desired force on the probe
  double force_limit = 2.0;       // N: |F| above it retracts
  double hold_fraction = 0.9;     // above this × force_limit the insertion may not increase
  double release_fraction = 0.5;  // retract until |F| <= this × force_limit ...
  double retract_distance = 1e-3;  // ... and the tip has backed off at least this far (m)
  double retract_speed = 0.02;     // m/s along the shaft, toward the trocar
  double max_tip_speed = 0.02;     // m/s: slew of the commanded tip
  double tip_speed_limit = 0.1;    // m/s: a faster measured tip is a fault
  double rcm_limit = 1e-3;         // m: a larger measured RCM error is a fault
  double max_offset = 0.01;        // m: |e| saturates here
  double min_insertion = 5e-3;     // m: the tip stays at least this far beyond the trocar
  double max_insertion = std::numeric_limits<double>::infinity();  // m
  double joint_limit_margin = 0.0;  // rad: the IK keeps this far inside the joint limits
  int ik_max_iterations = 50;
  double ik_tolerance = 1e-10;  // m and rad
  double ik_damping = 1e-4;     // damped least squares λ

  // Throws std::invalid_argument naming the first bad field ("force_limit: ..."), as Ceres's
  // Solver::Options::IsValid reports; the controller calls it on construction.
  void validate() const;
};

enum class Mode { Idle, Tracking, Retracting, Fault };
enum class Fault { None, NonFiniteWrench, NonFiniteJoints, JointLimit, TipSpeed, Rcm, Ik };

const char* mode_name(Mode m);
const char* fault_name(Fault f);

struct ControllerState {
  Mode mode = Mode::Idle;
  Fault fault = Fault::None;
  std::string fault_reason;       // empty unless mode == Fault
  long ticks = 0;                 // steps taken since reset
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();       // admittance e (m, task frame)
  Eigen::Vector3d offset_rate = Eigen::Vector3d::Zero();  // ė (m/s, task frame)
  Eigen::Vector3d tip_command = Eigen::Vector3d::Zero();  // commanded tip (m)
  Eigen::Vector3d tip_measured = Eigen::Vector3d::Zero();  // FK of q_measured (m)
  Eigen::Vector3d force = Eigen::Vector3d::Zero();        // measured force, base frame (N)
  double rcm_error = 0.0;            // measured: trocar to the shaft line of q_measured (m)
  double rcm_error_command = 0.0;    // the same for the IK solution (m)
  double insertion = 0.0;            // commanded tip's distance beyond the trocar (m)
  double roll = 0.0;                 // commanded roll about the shaft (rad), see roll_reference
  double tip_speed = 0.0;            // measured (m/s)
  int ik_iterations = 0;
  double ik_residual = 0.0;  // max(position error m, orientation error rad) of the IK solution
  long retractions = 0;      // force-limit events since reset
  bool holding = false;      // the advance is stopped (|F| above hold_fraction × force_limit)
  Eigen::VectorXd q_command;
};

class RcmImpedanceController {
 public:
  // Throws std::invalid_argument naming the parameter (e.g. "force_limit: ...").
  RcmImpedanceController(Kinematics kinematics, const ControllerParams& params);

  // One tick. x_desired (3) base frame; wrench_measured (6) [F; T] in the tip frame;
  // q_measured (n). Wrong sizes and a non-finite x_desired or roll throw; non-finite sensor
  // readings fault. Returns the joint command (n).
  const Eigen::VectorXd& step(const Eigen::Ref<const Eigen::VectorXd>& x_desired,
                              const Eigen::Ref<const Eigen::VectorXd>& wrench_measured,
                              const Eigen::Ref<const Eigen::VectorXd>& q_measured,
                              std::optional<double> roll = std::nullopt);

  // Back to Idle: the next step starts from its q_measured; clears a fault and the admittance.
  void reset();
  void set_force_reference(const Eigen::Ref<const Eigen::VectorXd>& force_reference);

  const ControllerState& state() const { return state_; }
  const ControllerParams& params() const { return params_; }
  const Kinematics& kinematics() const { return kin_; }
  const Admittance& admittance() const { return adm_; }

  // Roll is measured about the shaft from this reference: base x projected onto the plane
  // normal to the shaft (base y when the shaft runs along x).
  static Eigen::Vector3d roll_reference(const Eigen::Vector3d& shaft);
  // Distance from `point` to the line through `tip` along unit `axis`.
  static double line_distance(const Eigen::Vector3d& point, const Eigen::Vector3d& tip,
                              const Eigen::Vector3d& axis);

 private:
  bool measure(const Eigen::Ref<const Eigen::VectorXd>& wrench,
               const Eigen::Ref<const Eigen::VectorXd>& q);
  void start(const Eigen::Ref<const Eigen::VectorXd>& q);
  void track(const Eigen::Vector3d& x_desired);
  void retract(const Eigen::Vector3d& x_desired);
  Eigen::Vector3d clamp_insertion(const Eigen::Vector3d& x) const;
  Eigen::Quaterniond aim(const Eigen::Vector3d& tip, std::optional<double> roll) const;
  bool solve_ik(const Eigen::Vector3d& tip, const Eigen::Quaterniond& orientation,
                Eigen::VectorXd& q);
  double joint_overspeed(const Eigen::VectorXd& q) const;
  void command_joints();
  void fault(Fault f, const std::string& reason);

  Kinematics kin_;
  ControllerParams params_;
  Admittance adm_;
  ControllerState state_;
  Eigen::VectorXd lo_, hi_, step_max_;  // IK bounds and per-tick joint step limits
  Eigen::VectorXd q_ik_;                // last IK solution (the warm start)
  Eigen::Quaterniond orientation_;      // last commanded tip orientation
  Eigen::Vector3d tip_prev_ = Eigen::Vector3d::Zero();
  double retract_start_ = 0.0;  // insertion when the current retraction began
  // Scratch for the hot path.
  mutable Pose pose_;
  Jacobian jac_;
};

}  // namespace rmis::control
