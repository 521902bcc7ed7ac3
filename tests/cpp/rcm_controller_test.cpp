#include "control/rcm_controller.hpp"

#include <gtest/gtest.h>

#include "expect_invalid.hpp"

#include <Eigen/Geometry>
#include <cmath>

#include "chain_fixture.hpp"

using namespace rmis::control;

namespace {

// The plant's IK seed: elbow up, wrist down, tool pointing down.
const double kHome[6] = {0.0, -1.36, 1.76, -1.97, -M_PI / 2, 0.0};

// The UR5e + tool from the fixture, a home pose, and a trocar `insertion` up the shaft from the
// tip, so the controller starts exactly on its RCM.
struct Rig {
  std::vector<JointSpec> joints;
  Eigen::VectorXd q0 = Eigen::Map<const Eigen::VectorXd>(kHome, 6);
  Eigen::Vector3d tip0, shaft0;
  ControllerParams params;

  explicit Rig(double insertion = 0.1) : joints(rmis::test::load_chain_fixture().joints) {
    const Pose t = Kinematics(joints).fk(q0);
    tip0 = t.topRightCorner<3, 1>();
    shaft0 = t.block<3, 1>(0, 2);
    params.trocar = tip0 - insertion * shaft0;
  }
  RcmImpedanceController make() const { return RcmImpedanceController(Kinematics(joints), params); }
};

// A perfect servo (q_measured = last command) and, optionally, a horizontal tissue plane below
// which the tip feels k (z_surface - z) upward; the wrench is reported in the tip frame.
struct Loop {
  RcmImpedanceController& c;
  Kinematics kin;
  Eigen::VectorXd q;
  double z_surface = -std::numeric_limits<double>::infinity();
  double k_env = 0.0;
  Eigen::Vector3d extra_force = Eigen::Vector3d::Zero();  // base frame

  Loop(RcmImpedanceController& ctrl, const Eigen::VectorXd& q0)
      : c(ctrl), kin(ctrl.kinematics()), q(q0) {}

  Eigen::Vector3d force_base() const {
    const Pose t = kin.fk(q);
    Eigen::Vector3d f = extra_force;
    const double pen = z_surface - t(2, 3);
    if (pen > 0.0) f.z() += k_env * pen;
    return f;
  }
  Eigen::Matrix<double, 6, 1> wrench() const {
    const Pose t = kin.fk(q);
    Eigen::Matrix<double, 6, 1> w = Eigen::Matrix<double, 6, 1>::Zero();
    w.head<3>() = t.topLeftCorner<3, 3>().transpose() * force_base();
    return w;
  }
  const Eigen::VectorXd& step(const Eigen::Vector3d& xd, std::optional<double> roll = {}) {
    q = c.step(xd, wrench(), q, roll);
    return q;
  }
  Eigen::Vector3d tip() const { return kin.fk(q).topRightCorner<3, 1>(); }
  double rcm() const {
    const Pose t = kin.fk(q);
    return RcmImpedanceController::line_distance(c.params().trocar, t.topRightCorner<3, 1>(),
                                                 t.block<3, 1>(0, 2));
  }
};


}  // namespace

using rmis::test::expect_throws_naming;

TEST(RcmController, IkConvergesToTheCommandedTipOnTheRcm) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  const Eigen::Vector3d target = rig.tip0 + Eigen::Vector3d(0.004, -0.003, -0.002);
  for (int i = 0; i < 400; ++i) {
    loop.step(target);
    ASSERT_EQ(c.state().mode, Mode::Tracking) << c.state().fault_reason;
    EXPECT_LE(c.state().ik_residual, c.params().ik_tolerance);
    EXPECT_LE(c.state().ik_iterations, 5);
  }
  EXPECT_LE((loop.tip() - target).norm(), 1e-9);
  EXPECT_LE((c.state().tip_command - target).norm(), 1e-12);
  EXPECT_LE(loop.rcm(), 1e-9);
}

TEST(RcmController, RcmErrorStaysBelowATenthOfAMillimetreAlongASweep) {
  Rig rig;
  rig.params.max_tip_speed = 0.05;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  // A 20 mm x 16 mm raster a few mm below the start, at 10 mm/s.
  double worst = 0.0, worst_track = 0.0;
  const double dt = rig.params.dt, v = 0.01;
  Eigen::Vector3d xd = rig.tip0;
  const Eigen::Vector3d start = rig.tip0 + Eigen::Vector3d(-0.01, -0.008, -0.003);
  for (int i = 0; i < 300; ++i) loop.step(start);  // get there first
  xd = start;
  for (int line = 0; line < 5; ++line) {
    const double dir = line % 2 ? -1.0 : 1.0;
    for (int i = 0; i < 1000; ++i) {  // 10 mm/s for 2 s = 20 mm
      xd.x() += dir * v * dt;
      loop.step(xd);
      ASSERT_EQ(c.state().mode, Mode::Tracking) << c.state().fault_reason;
      worst = std::max(worst, loop.rcm());
      worst_track = std::max(worst_track, (loop.tip() - xd).norm());
    }
    for (int i = 0; i < 400; ++i) {  // step over 4 mm in y
      xd.y() += v * dt;
      loop.step(xd);
      worst = std::max(worst, loop.rcm());
    }
  }
  EXPECT_LE(worst, 1e-4);
  EXPECT_LE(worst, 1e-9);  // with a perfect servo the RCM is exact to the IK tolerance
  EXPECT_LE(worst_track, 1e-9);
  EXPECT_LE(c.state().rcm_error_command, 1e-9);
}

TEST(RcmController, RollIsFreeByParallelTransportOrFollowsTheGivenAngle) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.step(rig.tip0);
  const double roll0 = c.state().roll;
  // A free roll: along a curved move the tool never spins about its shaft (parallel transport:
  // each tick's rotation has no component along the shaft).
  Eigen::Matrix3d r_prev = c.kinematics().fk(loop.q).topLeftCorner<3, 3>();
  double worst_twist = 0.0, turned = 0.0;
  for (int i = 0; i < 1000; ++i) {
    const double a = i * 0.002 * 2.0;
    loop.step(rig.tip0 + 0.008 * Eigen::Vector3d(std::sin(a), 1.0 - std::cos(a), 0.0));
    const Eigen::Matrix4d t = c.kinematics().fk(loop.q);
    const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
    const Eigen::AngleAxisd step(Eigen::Quaterniond(r * r_prev.transpose()));
    worst_twist = std::max(worst_twist, std::abs(step.angle() * step.axis().dot(r.col(2))));
    turned += step.angle();
    r_prev = r;
  }
  EXPECT_GT(turned, 0.05);  // the shaft did swing
  EXPECT_LE(worst_twist, 1e-9);
  EXPECT_NE(c.state().roll, roll0);  // the roll angle drifts (holonomy), the spin does not
  // Then a commanded roll, reached through the joint rate limit.
  for (int i = 0; i < 500; ++i) loop.step(rig.tip0, 0.7);
  EXPECT_NEAR(c.state().roll, 0.7, 1e-9);
  const Pose t = c.kinematics().fk(loop.q);
  const Eigen::Vector3d x0 = RcmImpedanceController::roll_reference(t.block<3, 1>(0, 2));
  EXPECT_NEAR(std::acos(std::clamp(t.block<3, 1>(0, 0).dot(x0), -1.0, 1.0)), 0.7, 1e-8);
  EXPECT_LE(loop.rcm(), 1e-9);
}

TEST(RcmController, JointCommandsNeverJump) {
  Rig rig;
  for (auto& j : rig.joints)
    if (j.type != "fixed") j.velocity = 0.02;  // rad/s: slower than the tip slew demands
  auto c = rig.make();
  Loop loop(c, rig.q0);
  const Eigen::Vector3d target = rig.tip0 + Eigen::Vector3d(0.0, 0.008, -0.004);
  const double step_max = 0.02 * rig.params.dt * (1.0 + 1e-12);
  double worst_rcm = 0.0;
  Eigen::VectorXd prev = rig.q0;
  for (int i = 0; i < 6000; ++i) {
    loop.step(target);
    ASSERT_EQ(c.state().mode, Mode::Tracking) << c.state().fault_reason;
    EXPECT_LE((loop.q - prev).cwiseAbs().maxCoeff(), step_max) << "tick " << i;
    prev = loop.q;
    worst_rcm = std::max(worst_rcm, loop.rcm());
  }
  EXPECT_LE((loop.tip() - target).norm(), 1e-9);
  // The tip step is shortened to what the joints can follow, so the RCM still holds.
  EXPECT_LE(worst_rcm, 1e-4);
}

TEST(RcmController, AdmittanceOffsetsTheTipByTheAnalyticStepResponse) {
  Rig rig;
  rig.params.max_tip_speed = 1.0;  // keep the slew out of the way
  rig.params.max_offset = 1.0;
  rig.params.admittance.stiffness = Eigen::Vector3d(400.0, 400.0, 400.0);
  rig.params.admittance.mass = Eigen::Vector3d(1.0, 1.0, 1.0);
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.extra_force = Eigen::Vector3d(0.8, 0.0, -0.4);  // base frame, as the world pushes
  const double wn = 20.0, dt = rig.params.dt;
  double worst = 0.0;
  for (int i = 1; i <= 500; ++i) {
    loop.step(rig.tip0);
    const double t = i * dt, shape = 1.0 - (1.0 + wn * t) * std::exp(-wn * t);
    const Eigen::Vector3d want = loop.extra_force / 400.0 * shape;
    worst = std::max(worst, (c.state().offset - want).norm());
    EXPECT_LE((c.state().tip_command - (rig.tip0 + c.state().offset)).norm(), 1e-15);
  }
  EXPECT_LE(worst, 1e-12);
  EXPECT_LE((loop.tip() - rig.tip0 - loop.extra_force / 400.0).norm(), 1e-6);
}

TEST(RcmController, AdmittanceAxesAreTheTaskFrames) {
  Rig rig;
  rig.params.max_tip_speed = 1.0;
  // Task frame turned 30 degrees about z; stiff along task x, soft along task y.
  const double a = M_PI / 6;
  rig.params.task_rotation = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  rig.params.admittance.stiffness = Eigen::Vector3d(800.0, 200.0, 400.0);
  rig.params.force_reference = Eigen::Vector3d(0.0, 0.0, 0.0);
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.extra_force = Eigen::Vector3d(0.4, 0.0, 0.0);  // base x
  for (int i = 0; i < 2000; ++i) loop.step(rig.tip0);
  const Eigen::Vector3d f_task = rig.params.task_rotation.transpose() * loop.extra_force;
  const Eigen::Vector3d e_want(f_task.x() / 800.0, f_task.y() / 200.0, 0.0);
  EXPECT_LE((c.state().offset - e_want).norm(), 1e-9);
  EXPECT_LE((loop.tip() - rig.tip0 - rig.params.task_rotation * e_want).norm(), 1e-9);
}

TEST(RcmController, ForceReferenceIsTrackedOnACompliantAxis) {
  Rig rig;
  rig.params.admittance.stiffness = Eigen::Vector3d(400.0, 400.0, 0.0);
  rig.params.admittance.damping = Eigen::Vector3d(NAN, NAN, 40.0);
  rig.params.force_reference = Eigen::Vector3d(0.0, 0.0, 0.3);
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.z_surface = rig.tip0.z() - 0.002;
  loop.k_env = 150.0;
  for (int i = 0; i < 3000; ++i) loop.step(rig.tip0);
  EXPECT_NEAR(loop.force_base().z(), 0.3, 1e-6);
  EXPECT_EQ(c.state().mode, Mode::Tracking);
}

TEST(RcmController, NearTheForceLimitTheAdvanceStops) {
  Rig rig;
  rig.params.force_limit = 1.0;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.z_surface = rig.tip0.z() - 0.002;
  loop.k_env = 300.0;
  // The operator pushes 30 mm into a 300 N/m tissue: 9 N if nothing stopped it.
  double peak = 0.0, max_rise = 0.0, f_prev = 0.0;
  int held = 0;
  for (int i = 0; i < 4000; ++i) {
    const double s = std::min(1.0, i / 1500.0);
    const double ins_before = c.state().insertion;
    loop.step(rig.tip0 + Eigen::Vector3d(0.0, 0.0, -0.032 * s));
    const double f = loop.force_base().norm();
    peak = std::max(peak, f);
    max_rise = std::max(max_rise, f - f_prev);
    f_prev = f;
    ASSERT_EQ(c.state().mode, Mode::Tracking) << c.state().fault_reason;
    if (c.state().holding) {
      ++held;
      EXPECT_LE(c.state().insertion, ins_before + 1e-15);  // no further in
    }
  }
  EXPECT_GT(held, 1000);
  EXPECT_EQ(c.state().retractions, 0);
  EXPECT_GE(peak, 0.9 * rig.params.force_limit);
  EXPECT_LE(peak, 0.9 * rig.params.force_limit + max_rise);
  // The operator backs off: the hold lets go and the tip follows.
  for (int i = 0; i < 2000; ++i) loop.step(rig.tip0);
  EXPECT_FALSE(c.state().holding);
  EXPECT_LE((loop.tip() - rig.tip0).norm(), 1e-6);
}

TEST(RcmController, ForceLimitRetractsAlongTheShaft) {
  Rig rig;
  rig.params.force_limit = 1.0;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.k_env = 300.0;
  const Eigen::Vector3d xd = rig.tip0 + Eigen::Vector3d(0.0, 0.0, -0.002);
  for (int i = 0; i < 500; ++i) loop.step(xd);  // hold a point in free space
  // The tissue rises into the tool (breathing) at 10 mm/s: the controller cannot hold it off.
  loop.z_surface = loop.tip().z();
  double peak = 0.0, max_rise = 0.0, f_prev = 0.0, worst_rcm = 0.0, ins_prev = 0.0;
  bool was_retracting = false;
  int retract_ticks = 0;
  for (int i = 0; i < 1500; ++i) {
    if (i < 500) loop.z_surface += 0.01 * rig.params.dt;
    const double f = loop.force_base().norm();  // what the controller measures this tick
    loop.step(xd);
    peak = std::max(peak, f);
    max_rise = std::max(max_rise, f - f_prev);
    f_prev = f;
    worst_rcm = std::max(worst_rcm, loop.rcm());
    ASSERT_NE(c.state().mode, Mode::Fault) << c.state().fault_reason;
    const bool retracting = c.state().mode == Mode::Retracting;
    if (retracting && was_retracting) EXPECT_LT(c.state().insertion, ins_prev);  // backing out
    retract_ticks += retracting;
    was_retracting = retracting;
    ins_prev = c.state().insertion;
  }
  EXPECT_GT(retract_ticks, 0);
  EXPECT_GE(c.state().retractions, 1);
  EXPECT_GT(peak, rig.params.force_limit);  // it did get there
  // Measured at the tick it passes the limit, acted on at once: at most one tick's rise over.
  EXPECT_LE(peak, rig.params.force_limit + max_rise);
  EXPECT_LE(worst_rcm, 1e-9);
  EXPECT_EQ(c.state().mode, Mode::Tracking);  // released once the force fell
}

TEST(RcmController, NonFiniteWrenchFaultsAndHoldsUntilReset) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  const Eigen::Vector3d target = rig.tip0 + Eigen::Vector3d(0.005, 0.0, 0.0);
  for (int i = 0; i < 10; ++i) loop.step(target);
  const Eigen::VectorXd held = loop.q;
  Eigen::Matrix<double, 6, 1> w = Eigen::Matrix<double, 6, 1>::Zero();
  w[2] = NAN;
  const Eigen::VectorXd out = c.step(target, w, loop.q);
  EXPECT_EQ(c.state().mode, Mode::Fault);
  EXPECT_EQ(c.state().fault, Fault::NonFiniteWrench);
  EXPECT_EQ(c.state().fault_reason.rfind("wrench_measured", 0), 0u) << c.state().fault_reason;
  EXPECT_EQ((out - held).cwiseAbs().maxCoeff(), 0.0);
  for (int i = 0; i < 10; ++i) EXPECT_EQ((loop.step(target) - held).cwiseAbs().maxCoeff(), 0.0);
  c.reset();
  EXPECT_EQ(c.state().mode, Mode::Idle);
  loop.step(target);
  EXPECT_EQ(c.state().mode, Mode::Tracking);
  EXPECT_GT((loop.q - held).cwiseAbs().maxCoeff(), 0.0);  // moving again
}

TEST(RcmController, NonFiniteJointReadingFaults) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.step(rig.tip0);
  Eigen::VectorXd q = loop.q;
  q[4] = std::numeric_limits<double>::infinity();
  const Eigen::VectorXd out = c.step(rig.tip0, Eigen::VectorXd::Zero(6), q);
  EXPECT_EQ(c.state().fault, Fault::NonFiniteJoints);
  EXPECT_TRUE(out.allFinite());
  // On the very first step there is nothing to hold: that is the caller's error.
  auto fresh = rig.make();
  expect_throws_naming([&] { fresh.step(rig.tip0, Eigen::VectorXd::Zero(6), q); }, "q_measured");
}

TEST(RcmController, MeasuredJointOutsideItsLimitFaults) {
  Rig rig;
  rig.joints[3].lower = rig.q0[3] - 0.1;
  rig.joints[3].upper = rig.q0[3] + 0.1;
  auto c = rig.make();
  Eigen::VectorXd q = rig.q0;
  q[3] += 0.2;
  c.step(rig.tip0, Eigen::VectorXd::Zero(6), q);
  EXPECT_EQ(c.state().fault, Fault::JointLimit);
  EXPECT_NE(c.state().fault_reason.find("wrist_1_joint"), std::string::npos)
      << c.state().fault_reason;
}

TEST(RcmController, TargetNeedingAJointPastItsLimitFaultsAndNeverCommandsIt) {
  Rig rig;
  const double lo = rig.q0[0] - 0.004, hi = rig.q0[0] + 0.004;
  rig.joints[0].lower = lo;
  rig.joints[0].upper = hi;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  Eigen::Vector3d xd = rig.tip0;
  bool faulted = false;
  for (int i = 0; i < 3000 && !faulted; ++i) {
    xd.y() += 0.01 * rig.params.dt;  // sideways: the base joint must turn
    loop.step(xd);
    EXPECT_GE(loop.q[0], lo);
    EXPECT_LE(loop.q[0], hi);
    faulted = c.state().mode == Mode::Fault;
  }
  ASSERT_TRUE(faulted);
  EXPECT_EQ(c.state().fault, Fault::JointLimit);
  EXPECT_NE(c.state().fault_reason.find("shoulder_pan_joint"), std::string::npos)
      << c.state().fault_reason;
}

TEST(RcmController, MeasuredTipSpeedAboveTheLimitFaults) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  loop.step(rig.tip0);
  Eigen::VectorXd q = loop.q;
  q[0] += 1e-3;  // the base turns 1 mrad in one tick: the tip jumps about 0.5 mm (0.25 m/s)
  c.step(rig.tip0, Eigen::VectorXd::Zero(6), q);
  EXPECT_EQ(c.state().fault, Fault::TipSpeed);
  EXPECT_NE(c.state().fault_reason.find("tip speed"), std::string::npos);
}

TEST(RcmController, ShaftOffTheTrocarFaults) {
  Rig rig;
  // Put the trocar 2 mm beside the shaft line: the RCM is violated from the start.
  const Eigen::Vector3d side = rig.shaft0.unitOrthogonal();
  rig.params.trocar += 0.002 * side;
  auto c = rig.make();
  c.step(rig.tip0, Eigen::VectorXd::Zero(6), rig.q0);
  EXPECT_EQ(c.state().fault, Fault::Rcm);
  EXPECT_NEAR(c.state().rcm_error, 0.002, 1e-9);
}

TEST(RcmController, InsertionIsKeptBeyondTheTrocar) {
  Rig rig;
  auto c = rig.make();
  Loop loop(c, rig.q0);
  for (int i = 0; i < 4000; ++i) loop.step(rig.params.trocar);  // aim at the trocar itself
  EXPECT_EQ(c.state().mode, Mode::Tracking) << c.state().fault_reason;
  EXPECT_NEAR(c.state().insertion, rig.params.min_insertion, 1e-12);
  EXPECT_LE(loop.rcm(), 1e-9);
}

TEST(RcmController, IsDeterministic) {
  Rig rig;
  auto a = rig.make(), b = rig.make();
  Loop la(a, rig.q0), lb(b, rig.q0);
  for (auto* l : {&la, &lb}) {
    l->z_surface = rig.tip0.z() - 0.001;
    l->k_env = 200.0;
  }
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d xd = rig.tip0 + Eigen::Vector3d(0.01 * std::sin(i * 0.004), 0.0, -0.004);
    la.step(xd);
    lb.step(xd);
    ASSERT_EQ((la.q - lb.q).cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(RcmController, RejectsBadInputAndParameters) {
  Rig rig;
  auto c = rig.make();
  const Eigen::VectorXd w = Eigen::VectorXd::Zero(6);
  expect_throws_naming([&] { c.step(Eigen::Vector3d(NAN, 0, 0), w, rig.q0); }, "x_desired");
  expect_throws_naming([&] { c.step(Eigen::VectorXd::Zero(2), w, rig.q0); }, "x_desired");
  expect_throws_naming([&] { c.step(rig.tip0, Eigen::VectorXd::Zero(3), rig.q0); },
                       "wrench_measured");
  expect_throws_naming([&] { c.step(rig.tip0, w, Eigen::VectorXd::Zero(5)); }, "q_measured");
  expect_throws_naming([&] { c.step(rig.tip0, w, rig.q0, NAN); }, "roll");
  expect_throws_naming([&] { c.set_force_reference(Eigen::Vector3d(0, 0, INFINITY)); },
                       "force_reference");
  EXPECT_EQ(c.state().mode, Mode::Idle);  // bad input changes nothing

  auto bad = [&](auto edit, const std::string& name) {
    Rig r;
    edit(r.params);
    expect_throws_naming([&] { r.make(); }, name);
  };
  bad([](ControllerParams& p) { p.trocar[0] = NAN; }, "trocar");
  bad([](ControllerParams& p) { p.force_limit = 0.0; }, "force_limit");
  bad([](ControllerParams& p) { p.release_fraction = 1.0; }, "release_fraction");
  bad([](ControllerParams& p) { p.hold_fraction = 0.0; }, "hold_fraction");
  bad([](ControllerParams& p) { p.max_tip_speed = -1.0; }, "max_tip_speed");
  bad([](ControllerParams& p) { p.tip_speed_limit = NAN; }, "tip_speed_limit");
  bad([](ControllerParams& p) { p.rcm_limit = 0.0; }, "rcm_limit");
  bad([](ControllerParams& p) { p.max_insertion = p.min_insertion; }, "max_insertion");
  bad([](ControllerParams& p) { p.joint_limit_margin = 10.0; }, "joint_limit_margin");
  bad([](ControllerParams& p) { p.ik_max_iterations = 0; }, "ik_max_iterations");
  bad([](ControllerParams& p) { p.dt = 0.0; }, "dt");
  bad([](ControllerParams& p) { p.task_rotation(0, 0) = 2.0; }, "task_rotation");
  bad([](ControllerParams& p) { p.task_rotation(2, 2) = -1.0; }, "task_rotation");
  bad([](ControllerParams& p) { p.admittance.mass[2] = -1.0; }, "mass[2]");
  // The struct checks itself, as the controller does on construction.
  ControllerParams p = Rig().params;
  EXPECT_NO_THROW(p.validate());
  p.retract_speed = 0.0;
  expect_throws_naming([&] { p.validate(); }, "retract_speed");
  EXPECT_STREQ(mode_name(Mode::Retracting), "retracting");
  EXPECT_STREQ(fault_name(Fault::NonFiniteWrench), "non_finite_wrench");
}
