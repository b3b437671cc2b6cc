// Compiled twin of computed_torque.py's ComputedTorqueBatch (see native/law.hpp).
#pragma once

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = RNEA_o(q, dq, ddq_d + kd de + kp e) + F_o(dq), its Coulomb term sgn or
// tanh(dq / smoothing) where smoothing > 0.
class ComputedTorqueLaw : public Law {
 public:
  explicit ComputedTorqueLaw(const LawSpec &spec)
      : kp_(spec.gain("kp")),
        kd_(spec.gain("kd")),
        viscous_(spec.gain("viscous")),
        coulomb_(spec.gain("coulomb")),
        smoothing_(spec.gain("smoothing")),
        nominal_(spec) {
    ddq_.resize(spec.nv);
  }

  void torque(Eigen::Index r, const Point &x, const double *, double *out) override {
    const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data();
    const double *viscous = viscous_.row(r).data(), *coulomb = coulomb_.row(r).data();
    const double *smoothing = smoothing_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n)
      ddq_[n] = x.ddq_d[n] + kd[n] * x.de[n] + kp[n] * x.e[n];
    const Vector &u = nominal_.inverse(x, ddq_);
    for (Eigen::Index n = 0; n < x.nv; ++n)
      out[n] = u[n] + friction_torque(viscous[n], coulomb[n], smoothing[n], x.dq[n]);
  }

  bool needs_nominal() const override { return true; }
  long long nominal_calls() const override { return nominal_.calls(); }

 private:
  Rows kp_, kd_, viscous_, coulomb_, smoothing_;
  NominalDynamics nominal_;
  Vector ddq_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("computed_torque", ComputedTorqueLaw)
