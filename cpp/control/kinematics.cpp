#include "control/kinematics.hpp"

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/frames.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "common/validate.hpp"

namespace rmis::control {

namespace {

KDL::Frame origin_frame(const JointSpec& j) {
  return KDL::Frame(KDL::Rotation::RPY(j.rpy.x(), j.rpy.y(), j.rpy.z()),
                    KDL::Vector(j.xyz.x(), j.xyz.y(), j.xyz.z()));
}

void check_joint(const JointSpec& j, std::size_t i) {
  const std::string at = "joints[" + format_number(i) + "]";
  if (j.type != "revolute" && j.type != "continuous" && j.type != "fixed") {
    if (j.type == "prismatic") invalid(at + ".type", "prismatic joints are not supported");
    invalid(at + ".type", "expected 'revolute', 'continuous' or 'fixed', got '" + j.type + "'");
  }
  require_finite(j.xyz, at + ".xyz");
  require_finite(j.rpy, at + ".rpy");
  if (j.type == "fixed") return;
  require_finite(j.axis, at + ".axis");
  if (!(j.axis.norm() > 1e-12)) invalid(at + ".axis", "must be a non-zero vector");
  if (std::isnan(j.lower) || std::isnan(j.upper) || !(j.lower <= j.upper))
    invalid(at + ".lower", "the limits must satisfy lower <= upper, got [" +
                               format_number(j.lower) + ", " + format_number(j.upper) + "]");
  if (!(j.velocity > 0.0)) invalid(at + ".velocity", "must be > 0 (inf for no limit)");
}

}  // namespace

struct Kinematics::Impl {
  KDL::Chain chain;
  std::vector<std::string> names;
  std::vector<std::string> links;  // segment i's child link
  Eigen::VectorXd lower, upper, velocity;
  // Solvers keep a reference to `chain`, so they are rebuilt whenever the Impl is copied.
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk;
  std::unique_ptr<KDL::ChainJntToJacSolver> jac;
  // Scratch for the hot path: no allocation per call (a Kinematics is not shared by threads).
  mutable KDL::JntArray q;
  mutable KDL::Jacobian j;

  void make_solvers() {
    fk = std::make_unique<KDL::ChainFkSolverPos_recursive>(chain);
    jac = std::make_unique<KDL::ChainJntToJacSolver>(chain);
    q = KDL::JntArray(chain.getNrOfJoints());
    j = KDL::Jacobian(chain.getNrOfJoints());
  }

  Impl() = default;
  Impl(const Impl& o)
      : chain(o.chain),
        names(o.names),
        links(o.links),
        lower(o.lower),
        upper(o.upper),
        velocity(o.velocity) {
    make_solvers();
  }
};

Kinematics::Kinematics(const std::vector<JointSpec>& joints) : impl_(std::make_unique<Impl>()) {
  if (joints.empty()) invalid("joints", "the chain is empty");
  std::vector<double> lo, hi, vel;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const JointSpec& js = joints[i];
    check_joint(js, i);
    const KDL::Frame origin = origin_frame(js);
    // Segments are named after their child link, as kdl_parser names them.
    const std::string segment = js.child.empty() ? js.name : js.child;
    impl_->links.push_back(js.child);
    if (js.type == "fixed") {
      impl_->chain.addSegment(
          KDL::Segment(segment, KDL::Joint(js.name, KDL::Joint::Fixed), origin));
      continue;
    }
    // URDF applies the origin, then the rotation about the axis in the joint frame. KDL rotates
    // about an axis given in the parent frame through the joint origin, then applies f_tip:
    // Rot(R_o a, q) about p_o, followed by T_o, equals T_o Rot(a, q) (kdl_parser's mapping).
    const Eigen::Vector3d a = js.axis.normalized();
    const KDL::Vector axis = origin.M * KDL::Vector(a.x(), a.y(), a.z());
    impl_->chain.addSegment(
        KDL::Segment(segment, KDL::Joint(js.name, origin.p, axis, KDL::Joint::RotAxis), origin));
    impl_->names.push_back(js.name);
    const bool continuous = js.type == "continuous";
    lo.push_back(continuous ? -std::numeric_limits<double>::infinity() : js.lower);
    hi.push_back(continuous ? std::numeric_limits<double>::infinity() : js.upper);
    vel.push_back(js.velocity);
  }
  if (impl_->names.empty()) invalid("joints", "the chain has no movable joint");
  impl_->lower = Eigen::Map<Eigen::VectorXd>(lo.data(), lo.size());
  impl_->upper = Eigen::Map<Eigen::VectorXd>(hi.data(), hi.size());
  impl_->velocity = Eigen::Map<Eigen::VectorXd>(vel.data(), vel.size());
  impl_->make_solvers();
}

Kinematics::~Kinematics() = default;
Kinematics::Kinematics(const Kinematics& o) : impl_(std::make_unique<Impl>(*o.impl_)) {}
Kinematics& Kinematics::operator=(const Kinematics& o) {
  if (this != &o) impl_ = std::make_unique<Impl>(*o.impl_);
  return *this;
}
Kinematics::Kinematics(Kinematics&&) noexcept = default;
Kinematics& Kinematics::operator=(Kinematics&&) noexcept = default;

int Kinematics::n_joints() const { return static_cast<int>(impl_->names.size()); }
const std::vector<std::string>& Kinematics::joint_names() const { return impl_->names; }
const Eigen::VectorXd& Kinematics::lower() const { return impl_->lower; }
const Eigen::VectorXd& Kinematics::upper() const { return impl_->upper; }
const Eigen::VectorXd& Kinematics::velocity_limit() const { return impl_->velocity; }

void Kinematics::check_q(const Eigen::Ref<const Eigen::VectorXd>& q, const char* name) const {
  if (q.size() != n_joints())
    invalid(name, "must have " + format_number(n_joints()) + " joint angles, got " +
                      format_number(q.size()));
  require_finite(q, name);
}

void IkOptions::validate() const {
  require_positive_finite(tolerance, "tolerance");
  require_at_least(max_iterations, 1, "max_iterations");
  require_non_negative_finite(damping, "damping");
}

namespace {
void to_pose(const KDL::Frame& f, Pose& pose) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) pose(r, c) = f.M(r, c);
    pose(r, 3) = f.p(r);
  }
  pose.row(3) << 0.0, 0.0, 0.0, 1.0;
}
}  // namespace

Pose Kinematics::fk(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  check_q(q);
  Pose pose;
  fk_unchecked(q, pose);
  return pose;
}

Pose Kinematics::fk(const Eigen::Ref<const Eigen::VectorXd>& q, const std::string& link) const {
  check_q(q);
  const auto& links = impl_->links;
  const auto it = std::find(links.begin(), links.end(), link);
  if (link.empty() || it == links.end()) invalid("link", "'" + link + "' is not in the chain");
  impl_->q.data = q;
  KDL::Frame f;
  impl_->fk->JntToCart(impl_->q, f, static_cast<int>(it - links.begin()) + 1);
  Pose pose;
  to_pose(f, pose);
  return pose;
}

void Kinematics::fk_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose,
                             Jacobian& jac) const {
  check_q(q);
  fk_jacobian_unchecked(q, pose, jac);
}

PoseJacobian Kinematics::fk_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  PoseJacobian out;
  fk_jacobian(q, out.pose, out.jacobian);
  return out;
}

namespace {

// The shaft-axis error: the rotation taking z onto z_target, as an angular velocity.
Eigen::Vector3d axis_error(const Eigen::Vector3d& z, const Eigen::Vector3d& z_target) {
  const Eigen::Vector3d cross = z.cross(z_target);
  const double s = cross.norm();
  const double angle = std::atan2(s, z.dot(z_target));
  if (s > 1e-15) return cross * (angle / s);
  if (angle <= 1.0) return Eigen::Vector3d::Zero();
  // Exactly opposite: any perpendicular axis turns it round.
  Eigen::Vector3d perp = z.cross(Eigen::Vector3d::UnitX());
  if (perp.norm() < 1e-6) perp = z.cross(Eigen::Vector3d::UnitY());
  return perp / perp.norm() * M_PI;
}

}  // namespace

Eigen::VectorXd Kinematics::ik(const Eigen::Ref<const Eigen::VectorXd>& position,
                               const std::optional<Eigen::VectorXd>& axis,
                               const Eigen::Ref<const Eigen::VectorXd>& q0,
                               const IkOptions& options) const {
  options.validate();
  if (position.size() != 3)
    invalid("position", "must have 3 entries, got " + format_number(position.size()));
  require_finite(position, "position");
  Eigen::Vector3d z_target = Eigen::Vector3d::Zero();
  if (axis) {
    if (axis->size() != 3 || !axis->allFinite() || !(axis->norm() > 0.0))
      invalid("axis", "must be a finite non-zero 3-vector");
    z_target = *axis / axis->norm();
  }
  check_q(q0, "q0");
  const Eigen::Vector3d target = position;
  const int rows = axis ? 6 : 3;
  const double lam0 = options.damping * options.damping;
  Eigen::VectorXd q = q0;
  Pose pose;
  Jacobian jac(6, n_joints());
  Eigen::VectorXd err(rows);
  for (int it = 0; it < options.max_iterations; ++it) {
    fk_jacobian_unchecked(q, pose, jac);
    err.head<3>() = target - pose.topRightCorner<3, 1>();
    if (axis) err.tail<3>() = axis_error(pose.block<3, 1>(0, 2), z_target);
    if (err.head<3>().norm() < options.tolerance &&
        (rows == 3 || err.tail<3>().norm() < options.tolerance))
      return q;
    const auto j = jac.topRows(rows);
    // Damping shrinks near the solution so that the last steps are Gauss-Newton.
    const double lam2 = lam0 * std::min(1.0, err.squaredNorm() * 1e2);
    const Eigen::MatrixXd a =
        j * j.transpose() + lam2 * Eigen::MatrixXd::Identity(rows, rows);
    Eigen::VectorXd dq = j.transpose() * a.partialPivLu().solve(err);
    // A step cap keeps the linearisation honest far from the target.
    const double step = dq.cwiseAbs().maxCoeff();
    if (step > 0.2) dq *= 0.2 / step;
    q = (q + dq).cwiseMax(lower()).cwiseMin(upper());
  }
  invalid("position", "(" + format_number(target[0]) + ", " + format_number(target[1]) + ", " +
                          format_number(target[2]) + ") not reached within " +
                          format_number(options.tolerance) + " after " +
                          format_number(options.max_iterations) +
                          " iterations from q0 (out of reach, or a singular start)");
}

void Kinematics::fk_unchecked(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose) const {
  impl_->q.data = q;
  KDL::Frame f;
  impl_->fk->JntToCart(impl_->q, f);
  to_pose(f, pose);
}

void Kinematics::fk_jacobian_unchecked(const Eigen::Ref<const Eigen::VectorXd>& q, Pose& pose,
                                       Jacobian& jac) const {
  impl_->q.data = q;
  KDL::Frame f;
  impl_->fk->JntToCart(impl_->q, f);
  to_pose(f, pose);
  impl_->jac->JntToJac(impl_->q, impl_->j);
  jac = impl_->j.data;
}

}  // namespace rmis::control
