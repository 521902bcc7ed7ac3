#include "control/kinematics.hpp"

#include <gtest/gtest.h>

#include "expect_invalid.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <optional>
#include <random>

#include "chain_fixture.hpp"

using rmis::control::Jacobian;
using rmis::control::JointSpec;
using rmis::control::Kinematics;
using rmis::control::Pose;

namespace {

// Angle of the rotation taking a onto b.
double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(Eigen::Quaterniond(a.transpose() * b)).angle();
}


}  // namespace

using rmis::test::expect_throws_naming;

TEST(Kinematics, ForwardKinematicsEqualsPyBulletOnTheFixture) {
  const auto fx = rmis::test::load_chain_fixture();
  ASSERT_EQ(fx.joints.size(), 10u);
  ASSERT_GE(fx.samples.size(), 100u);
  const Kinematics kin(fx.joints);
  ASSERT_EQ(kin.n_joints(), 6);
  double worst_p = 0.0, worst_r = 0.0;
  for (const auto& s : fx.samples) {
    const Pose t = kin.fk(s.q);
    worst_p = std::max(worst_p, (t.topRightCorner<3, 1>() - s.p).cwiseAbs().maxCoeff());
    worst_r = std::max(worst_r, rotation_angle(t.topLeftCorner<3, 3>(), s.r));
  }
  EXPECT_LE(worst_p, 1e-9);
  EXPECT_LE(worst_r, 1e-9);
}

TEST(Kinematics, JointNamesAndLimitsComeFromTheTable) {
  const auto fx = rmis::test::load_chain_fixture();
  const Kinematics kin(fx.joints);
  EXPECT_EQ(kin.joint_names().front(), "shoulder_pan_joint");
  EXPECT_EQ(kin.joint_names().back(), "wrist_3_joint");
  for (int i = 0; i < 6; ++i) {
    EXPECT_DOUBLE_EQ(kin.lower()[i], -2.0 * M_PI);
    EXPECT_DOUBLE_EQ(kin.upper()[i], 2.0 * M_PI);
    EXPECT_DOUBLE_EQ(kin.velocity_limit()[i], M_PI);
  }
}

// An independent composition T = prod T_origin Rot(axis, q) with Eigen, on a chain whose
// origins have all three rpy angles and whose axes are not z: checks the URDF-to-KDL mapping
// beyond what the UR5e exercises.
TEST(Kinematics, MatchesDirectUrdfCompositionForGeneralOriginsAndAxes) {
  std::vector<JointSpec> joints;
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 5; ++i) {
    JointSpec j;
    j.name = "j" + std::to_string(i);
    j.type = i == 2 ? "fixed" : (i == 4 ? "continuous" : "revolute");
    j.xyz << u(gen) * 0.3, u(gen) * 0.3, u(gen) * 0.3;
    j.rpy << u(gen) * 3, u(gen) * 1.5, u(gen) * 3;
    j.axis << u(gen), u(gen), u(gen);  // not normalised: the chain must normalise it
    j.lower = -3.0;
    j.upper = 3.0;
    joints.push_back(j);
  }
  const Kinematics kin(joints);
  ASSERT_EQ(kin.n_joints(), 4);
  EXPECT_TRUE(std::isinf(kin.lower()[3]) && std::isinf(kin.upper()[3]));  // continuous
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q(4);
    for (int i = 0; i < 4; ++i) q[i] = u(gen) * 3.0;
    Eigen::Matrix4d want = Eigen::Matrix4d::Identity();
    int k = 0;
    for (const auto& j : joints) {
      Eigen::Matrix4d o = Eigen::Matrix4d::Identity();
      o.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(j.rpy.z(), Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(j.rpy.y(), Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(j.rpy.x(), Eigen::Vector3d::UnitX()))
                                    .toRotationMatrix();
      o.topRightCorner<3, 1>() = j.xyz;
      want = want * o;
      if (j.type != "fixed") {
        Eigen::Matrix4d r = Eigen::Matrix4d::Identity();
        r.topLeftCorner<3, 3>() = Eigen::AngleAxisd(q[k++], j.axis.normalized()).toRotationMatrix();
        want = want * r;
      }
    }
    EXPECT_LE((kin.fk(q) - want).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Kinematics, JacobianMatchesFiniteDifferencesOfFk) {
  const auto fx = rmis::test::load_chain_fixture();
  const Kinematics kin(fx.joints);
  const double h = 1e-6;
  for (std::size_t s = 0; s < 20; ++s) {
    const Eigen::VectorXd q = fx.samples[s].q;
    Pose t;
    Jacobian jac;
    kin.fk_jacobian(q, t, jac);
    EXPECT_LE((t - kin.fk(q)).cwiseAbs().maxCoeff(), 0.0);
    for (int i = 0; i < 6; ++i) {
      Eigen::VectorXd qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      const Pose tp = kin.fk(qp), tm = kin.fk(qm);
      const Eigen::Vector3d v = (tp.topRightCorner<3, 1>() - tm.topRightCorner<3, 1>()) / (2 * h);
      // dR/dq R^T = [w]x
      const Eigen::Matrix3d dr =
          (tp.topLeftCorner<3, 3>() - tm.topLeftCorner<3, 3>()) / (2 * h) *
          t.topLeftCorner<3, 3>().transpose();
      const Eigen::Vector3d w(dr(2, 1), dr(0, 2), dr(1, 0));
      EXPECT_LE((jac.block<3, 1>(0, i) - v).norm(), 1e-8) << "joint " << i;
      EXPECT_LE((jac.block<3, 1>(3, i) - w).norm(), 1e-8) << "joint " << i;
    }
  }
}

TEST(Kinematics, CopiesAreIndependent) {
  const auto fx = rmis::test::load_chain_fixture();
  auto kin = std::make_unique<Kinematics>(fx.joints);
  const Kinematics copy = *kin;
  const Pose want = kin->fk(fx.samples[0].q);
  kin.reset();  // the copy's solvers must not point into the destroyed chain
  EXPECT_EQ((copy.fk(fx.samples[0].q) - want).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Kinematics, RejectsBadTablesAndBadQ) {
  auto fx = rmis::test::load_chain_fixture();
  auto bad = fx.joints;
  bad[2].type = "prismatic";
  expect_throws_naming([&] { Kinematics k(bad); }, "joints[2].type");
  bad = fx.joints;
  bad[1].type = "ball";
  expect_throws_naming([&] { Kinematics k(bad); }, "joints[1].type");
  bad = fx.joints;
  bad[0].axis.setZero();
  expect_throws_naming([&] { Kinematics k(bad); }, "joints[0].axis");
  bad = fx.joints;
  bad[3].xyz[1] = std::nan("");
  expect_throws_naming([&] { Kinematics k(bad); }, "joints[3].xyz");
  bad = fx.joints;
  bad[4].lower = 1.0;
  bad[4].upper = -1.0;
  expect_throws_naming([&] { Kinematics k(bad); }, "joints[4].lower");
  expect_throws_naming([&] { Kinematics k(std::vector<JointSpec>{}); }, "joints");
  bad.assign(fx.joints.begin() + 6, fx.joints.end());  // only fixed joints
  expect_throws_naming([&] { Kinematics k(bad); }, "joints");

  const Kinematics kin(fx.joints);
  expect_throws_naming([&] { kin.fk(Eigen::VectorXd::Zero(5)); }, "q");
  Eigen::VectorXd q = Eigen::VectorXd::Zero(6);
  q[3] = std::numeric_limits<double>::infinity();
  expect_throws_naming([&] { kin.fk(q); }, "q");
}

// Targets and answers of the numpy damped-least-squares IK this one replaced (its spec), from the
// seed below on the fixture's UR5e + 0.3 m tool: position + shaft axis, and position only.
struct IkCase {
  double target[3];
  bool with_axis;
  double axis[3];
  double q[6];
};
const IkCase kIkCases[] = {
    {{-0.5414048838800808, -0.15994870823130466, 0.08550768284712244}, true, {0.04929722163862066, -0.24352281465576048, -1.0}, {-0.12815791101411822, -1.4128729400050704, 1.636220283361174, -1.7142968441400552, -1.34048128989357, -0.13542659737360319}},
    {{-0.5066571065707958, -0.13572462907683125, 0.021354127790190608}, true, {0.1407462908455287, -0.23179678804715795, -1.0}, {-0.16197765830695793, -1.371067355835329, 1.7380540588630669, -1.7632899503243449, -1.3705799816459059, -0.17204619585071912}},
    {{-0.5020014082432157, -0.1689963019150948, 0.07522287082119211}, false, {0.0, 0.0, 0.0}, {0.042802223318755016, -1.5254214316073615, 1.7851291366792066, -1.8565576558205565, -1.5368334924133982, 7.123697989093635e-18}},
    {{-0.5207719389956581, -0.09651584391155572, 0.03291767402129046}, false, {0.0, 0.0, 0.0}, {-0.05064539791269748, -1.4413421874256904, 1.7936524654291384, -1.9051320399573433, -1.5962626885527282, -6.95753359265666e-18}},
};
const double kIkSeed[6] = {0.0, -1.5, 1.8, -1.86, -1.57, 0.0};

TEST(Kinematics, IkReachesPositionAndAxisAsTheNumpySpecDid) {
  const auto fx = rmis::test::load_chain_fixture();
  const Kinematics kin(fx.joints);
  const Eigen::VectorXd seed = Eigen::Map<const Eigen::VectorXd>(kIkSeed, 6);
  for (const IkCase& c : kIkCases) {
    const Eigen::Vector3d target(c.target[0], c.target[1], c.target[2]);
    std::optional<Eigen::VectorXd> axis;
    if (c.with_axis) axis = Eigen::Vector3d(c.axis[0], c.axis[1], c.axis[2]);
    const Eigen::VectorXd q = kin.ik(target, axis, seed);
    const Pose t = kin.fk(q);
    EXPECT_LT((t.topRightCorner<3, 1>() - target).norm(), 1e-9);
    if (axis) EXPECT_LT((t.block<3, 1>(0, 2) - axis->normalized()).norm(), 1e-9);
    // The same branch and the same answer as the numpy spec.
    const Pose want = kin.fk(Eigen::Map<const Eigen::VectorXd>(c.q, 6));
    EXPECT_LE((t.topRightCorner<3, 1>() - want.topRightCorner<3, 1>()).norm(), 1e-9);
    EXPECT_LE((q - Eigen::Map<const Eigen::VectorXd>(c.q, 6)).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(Kinematics, IkRandomTargetsNearTheSeed) {
  const auto fx = rmis::test::load_chain_fixture();
  const Kinematics kin(fx.joints);
  const Eigen::VectorXd seed = Eigen::Map<const Eigen::VectorXd>(kIkSeed, 6);
  const Eigen::Vector3d start = kin.fk(seed).topRightCorner<3, 1>();
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> u(-0.05, 0.05), tilt(-0.3, 0.3);
  for (int i = 0; i < 10; ++i) {
    const Eigen::Vector3d target = start + Eigen::Vector3d(u(gen), u(gen), u(gen));
    const Eigen::Vector3d axis(tilt(gen), tilt(gen), -1.0);
    const Eigen::VectorXd q = kin.ik(target, Eigen::VectorXd(axis), seed);
    const Pose t = kin.fk(q);
    EXPECT_LT((t.topRightCorner<3, 1>() - target).norm(), 1e-9);
    EXPECT_LT((t.block<3, 1>(0, 2) - axis.normalized()).norm(), 1e-9);
  }
}

TEST(Kinematics, IkRejectsUnreachableTargetsAndBadInput) {
  const auto fx = rmis::test::load_chain_fixture();
  const Kinematics kin(fx.joints);
  const Eigen::VectorXd seed = Eigen::Map<const Eigen::VectorXd>(kIkSeed, 6);
  expect_throws_naming([&] { kin.ik(Eigen::Vector3d(3.0, 0.0, 0.0), std::nullopt, seed); },
                       "position");
  expect_throws_naming([&] { kin.ik(Eigen::Vector3d(NAN, 0.0, 0.0), std::nullopt, seed); },
                       "position");
  expect_throws_naming([&] { kin.ik(Eigen::Vector2d(0.4, 0.0), std::nullopt, seed); },
                       "position");
  expect_throws_naming(
      [&] { kin.ik(Eigen::Vector3d(0.4, 0.0, 0.2), Eigen::VectorXd(Eigen::Vector3d::Zero()), seed); },
      "axis");
  expect_throws_naming(
      [&] { kin.ik(Eigen::Vector3d(0.4, 0.0, 0.2), std::nullopt, Eigen::VectorXd::Zero(5)); },
      "q0");
  rmis::control::IkOptions bad;
  bad.max_iterations = 0;
  expect_throws_naming([&] { bad.validate(); }, "max_iterations");
  bad = {};
  bad.tolerance = -1.0;
  expect_throws_naming([&] { kin.ik(Eigen::Vector3d(0.4, 0.0, 0.2), std::nullopt, seed, bad); },
                       "tolerance");
}

TEST(Kinematics, FkOfANamedLinkStopsThere) {
  const auto fx = rmis::test::load_chain_fixture();
  auto joints = fx.joints;
  for (auto& j : joints) j.child = j.name + "_child";
  const Kinematics kin(joints);
  const Eigen::VectorXd q = fx.samples[0].q;
  // The tip is 0.3 m (the shaft) beyond the sensor frame, along its z.
  const Pose sensor = kin.fk(q, "ft_sensor_fixed_child"), tip = kin.fk(q);
  EXPECT_LE((tip.topRightCorner<3, 1>() - sensor.topRightCorner<3, 1>() -
             0.3 * sensor.block<3, 1>(0, 2))
                .norm(),
            1e-12);
  EXPECT_EQ((kin.fk(q, joints.back().child) - tip).cwiseAbs().maxCoeff(), 0.0);
  expect_throws_naming([&] { kin.fk(q, "nowhere"); }, "link");
}
