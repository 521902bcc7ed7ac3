#pragma once
// Serial-chain kinematics (forward kinematics, the geometric Jacobian of the tip frame, and the
// position + shaft-axis IK the plant places its arm with) built from a URDF joint table, so the
// controller and the plant read one description of the robot. KDL does the work; its types stay
// in the .cpp (pimpl), this header exposes Eigen only.
#include <Eigen/Core>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace rmis::control {

// One URDF <joint>, as rmis.plant.robot.load_chain returns it: the fixed origin (parent link
// frame to joint frame, xyz then URDF rpy = Rz(yaw) Ry(pitch) Rx(roll)), then, for a movable
// joint, a rotation about `axis` (in the joint frame). Limits in rad and rad/s; a continuous
// joint has infinite position limits.
struct JointSpec {
  std::string name;
  std::string type;  // "revolute", "continuous" or "fixed"
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3d rpy = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  double velocity = std::numeric_limits<double>::infinity();
  std::string child;  // the child link, so fk can stop at a named link ("" if unknown)
};

using Pose = Eigen::Matrix4d;                           // homogeneous transform, base frame
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic>;  // rows [v; w] of the tip origin

struct PoseJacobian {
  Pose pose;
  Jacobian jacobian;
};

// Damped least squares from a seed (the UR has up to eight solutions: the seed picks the branch).
struct IkOptions {
  double tolerance = 1e-10;  // m (position) and rad (shaft axis)
  int max_iterations = 300;
  double damping = 1e-3;  // λ far from the target; it shrinks with the error (Gauss-Newton at the end)
  // Throws std::invalid_argument naming the field (as Ceres's Solver::Options::IsValid reports).
  void validate() const;
};

class Kinematics {
 public:
  // Joints from the base link to the tip link, in chain order. Throws std::invalid_argument
  // (naming "joints[i].<field>") for an unknown or prismatic type, a non-finite origin, a zero
  // axis, or lower > upper; and for a chain without a movable joint.
  explicit Kinematics(const std::vector<JointSpec>& joints);
  ~Kinematics();
  Kinematics(const Kinematics&);
  Kinematics& operator=(const Kinematics&);
  Kinematics(Kinematics&&) noexcept;
  Kinematics& operator=(Kinematics&&) noexcept;

  int n_joints() const;  // movable joints (the length of q)
  const std::vector<std::string>& joint_names() const;
  const Eigen::VectorXd& lower() const;
  const Eigen::VectorXd& upper() const;
  const Eigen::VectorXd& velocity_limit() const;

  // Tip pose in the base frame. q must have n_joints() finite entries ("q: ...").
  Pose fk(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  // Pose of the frame of `link` (a JointSpec::child of the table) in the base frame.
  Pose fk(const Eigen::Ref<const Eigen::VectorXd>& q, const std::string& link) const;
  // The tip pose and the 6 x n geometric Jacobian of the tip origin, both in the base frame.
  void fk_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose, Jacobian& jac) const;
  PoseJacobian fk_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q) const;

  // Joint angles that put the tip at `position` (3, base frame) and, with `axis` (3, any
  // length), its z axis along that direction, the roll about z left free (it stays near q0's).
  // Joints are clamped to their limits. Throws std::invalid_argument naming "position" when the
  // target is not reached within options.tolerance (out of reach, or a singular start), and
  // "position", "axis", "q0" or the option on bad input.
  Eigen::VectorXd ik(const Eigen::Ref<const Eigen::VectorXd>& position,
                     const std::optional<Eigen::VectorXd>& axis,
                     const Eigen::Ref<const Eigen::VectorXd>& q0,
                     const IkOptions& options = IkOptions{}) const;

  // Unchecked versions for the 500 Hz loop: the caller guarantees the size and finiteness.
  void fk_unchecked(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose) const;
  void fk_jacobian_unchecked(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose,
                             Jacobian& jac) const;

 private:
  void check_q(const Eigen::Ref<const Eigen::VectorXd>& q, const char* name = "q") const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rmis::control
