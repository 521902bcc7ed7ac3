#include "control/admittance.hpp"

#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>
#include <string>

#include "common/validate.hpp"

namespace rmis::control {

Admittance::Admittance(const AdmittanceParams& p, double dt) : dt_(dt) {
  require_positive_finite(dt, "dt");
  for (int k = 0; k < 3; ++k) {
    const std::string axis = "[" + format_number(k) + "]";
    const double m = p.mass[k], kk = p.stiffness[k];
    double d = p.damping[k];
    if (!std::isfinite(m) || !(m > 0.0))
      invalid("mass" + axis, "must be a positive finite number (kg), got " + format_number(m));
    if (!std::isfinite(kk) || kk < 0.0)
      invalid("stiffness" + axis, "must be a finite number >= 0 (N/m), got " + format_number(kk));
    if (std::isnan(d)) {
      if (!(kk > 0.0))
        invalid("damping" + axis,
                "must be given where the stiffness is 0 (critical damping needs K > 0)");
      d = 2.0 * std::sqrt(kk * m);
    }
    if (!std::isfinite(d) || d < 0.0)
      invalid("damping" + axis, "must be a finite number >= 0 (N·s/m), got " + format_number(d));
    if (kk == 0.0 && d == 0.0)
      invalid("damping" + axis, "must be > 0 where the stiffness is 0 (a free mass drifts)");
    damping_[k] = d;
    // Augmented system [[A, B], [0, 0]] dt: its exponential holds Phi = e^{A dt} and
    // Gamma = (int_0^dt e^{A s} ds) B, the exact response to a force held over the tick.
    Eigen::Matrix3d aug = Eigen::Matrix3d::Zero();
    aug(0, 1) = 1.0;
    aug(1, 0) = -kk / m;
    aug(1, 1) = -d / m;
    aug(1, 2) = 1.0 / m;
    const Eigen::Matrix3d ex = (aug * dt).exp();
    phi_[k] = ex.topLeftCorner<2, 2>();
    gamma_[k] = ex.topRightCorner<2, 1>();
  }
}

const Eigen::Vector3d& Admittance::step(const Eigen::Vector3d& u) {
  for (int k = 0; k < 3; ++k) {
    const Eigen::Matrix2d& f = phi_[k];
    const Eigen::Vector2d& g = gamma_[k];
    const double e = e_[k], v = e_dot_[k];
    e_[k] = f(0, 0) * e + f(0, 1) * v + g[0] * u[k];
    e_dot_[k] = f(1, 0) * e + f(1, 1) * v + g[1] * u[k];
  }
  return e_;
}

void Admittance::reset() {
  e_.setZero();
  e_dot_.setZero();
}

void Admittance::set_state(const Eigen::Vector3d& e, const Eigen::Vector3d& e_dot) {
  e_ = e;
  e_dot_ = e_dot;
}

}  // namespace rmis::control
