// Shared types and the scalar functions every part of the compiled engine
// uses, each written once here: the sign (sgn(0) = 0, NaN kept), the clip to
// [-1, 1] (sat), the switching functions of sliding-mode control and the
// direction of Coulomb friction. Each repeats numpy's operation exactly
// (np.sign, np.minimum(np.maximum(x, -1), 1), np.tanh(S / phi)), so that the
// compiled loop gives the numpy batch's bits (tanh: libm's against numpy's,
// which may differ in the last bit; the tests hold those runs to 1e-12).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Dense>

namespace robust_ctrl_native {

using Vector = Eigen::VectorXd;
using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;
using Rows = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowsIn = Eigen::Map<const Rows>;

inline void check_size(const char *name, Eigen::Index got, Eigen::Index expected) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + " has size " + std::to_string(got) +
                                ", expected " + std::to_string(expected));
}

// np.sign: -1, 0 or 1, NaN stays NaN.
inline double sign_of(double x) {
  return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x));
}

// np.minimum(np.maximum(x, -1), 1): NaN stays NaN.
inline double unit_clip(double x) {
  const double low = (x < -1.0) ? -1.0 : x;
  return (1.0 < low) ? 1.0 : low;
}

// The switching function of a sliding-mode law (robust_ctrl.controllers.switching).
class Switching {
 public:
  enum class Kind { NONE, SIGN, SAT, TANH };

  // "" (a law without one), "sign" (eq. 25), "sat" (eq. 27) or "tanh".
  explicit Switching(const std::string &name) {
    if (name.empty())
      kind_ = Kind::NONE;
    else if (name == "sign")
      kind_ = Kind::SIGN;
    else if (name == "sat")
      kind_ = Kind::SAT;
    else if (name == "tanh")
      kind_ = Kind::TANH;
    else
      throw std::invalid_argument("switching must be sign, sat, tanh or none, not " + name);
  }

  Kind kind() const { return kind_; }

  // switch(S) with boundary layer phi (unused by sgn).
  double operator()(double S, double phi) const {
    switch (kind_) {
      case Kind::SAT: return unit_clip(S / phi);
      case Kind::TANH: return std::tanh(S / phi);
      default: return sign_of(S);
    }
  }

 private:
  Kind kind_ = Kind::NONE;
};

// The direction of Coulomb friction at velocity dq: sgn(dq), or
// tanh(dq / smoothing) for the smooth model (smoothing > 0), as
// robust_ctrl.model.friction.JointFriction.coulomb_direction.
inline double coulomb_direction(double smoothing, double dq) {
  return smoothing <= 0.0 ? sign_of(dq) : std::tanh(dq / smoothing);
}

// A law's nominal friction torque on one joint, viscous dq + coulomb
// direction(dq), as JointFriction.torque (the plant's step subtracts the two
// terms one by one instead, as robust_ctrl.engine.fixed_step.PlantStep does).
inline double friction_torque(double viscous, double coulomb, double smoothing, double dq) {
  return viscous * dq + coulomb * coulomb_direction(smoothing, dq);
}

}  // namespace robust_ctrl_native
