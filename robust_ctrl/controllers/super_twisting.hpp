// Compiled twin of super_twisting.py's SuperTwistingBatch and PDSuperTwistingBatch
// (see native/law.hpp).
#pragma once

#include <cmath>
#include <optional>

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = u_0 + k1 |S|^(1/2) sgn(S) + v and v += dt k2 sgn(S), S = gamma e + de
// (eq. 13); u_0 = RNEA_o(q, dq, ddq_d + gamma de) (+ F_o when compensated,
// eq. 23), or kp e + kd de for the model-free reading (flag "pd", eq. 26).
class SuperTwistingLaw : public Law {
 public:
  explicit SuperTwistingLaw(const LawSpec &spec)
      : gamma_(spec.gain("gamma")),
        k1_(spec.gain("k1")),
        k2_(spec.gain("k2")),
        pd_(spec.flag("pd")),
        compensate_(spec.flag("compensate")) {
    if (pd_) {
      kp_ = spec.gain("kp");
      kd_ = spec.gain("kd");
    } else {
      nominal_.emplace(spec);
      ddq_.resize(spec.nv);
    }
    if (compensate_) {
      viscous_ = spec.gain("viscous");
      coulomb_ = spec.gain("coulomb");
    }
  }

  void torque(Eigen::Index r, const Point &x, const double *v, double *out) override {
    const double *gamma = gamma_.row(r).data(), *k1 = k1_.row(r).data();
    if (pd_) {
      const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data();
      for (Eigen::Index n = 0; n < x.nv; ++n) out[n] = kp[n] * x.e[n] + kd[n] * x.de[n];
    } else {
      for (Eigen::Index n = 0; n < x.nv; ++n) ddq_[n] = x.ddq_d[n] + gamma[n] * x.de[n];
      const Vector &u = nominal_->inverse(x, ddq_);
      const double *viscous = compensate_ ? viscous_.row(r).data() : nullptr;
      const double *coulomb = compensate_ ? coulomb_.row(r).data() : nullptr;
      for (Eigen::Index n = 0; n < x.nv; ++n)
        out[n] = compensate_ ? u[n] + friction_torque(viscous[n], coulomb[n], 0.0, x.dq[n])
                             : u[n];
    }
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      const double S = gamma[n] * x.e[n] + x.de[n];  // eq. (13)
      out[n] = out[n] + k1[n] * std::sqrt(std::abs(S)) * sign_of(S) + v[n];
    }
  }

  void advance(Eigen::Index r, const Point &x, double *v, double dt) override {
    const double *gamma = gamma_.row(r).data(), *k2 = k2_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      const double S = gamma[n] * x.e[n] + x.de[n];
      v[n] = v[n] + dt * k2[n] * sign_of(S);  // forward Euler of dv/dt = k2 sgn(S)
    }
  }

  bool stateful() const override { return true; }
  bool needs_nominal() const override { return !pd_; }
  long long nominal_calls() const override { return nominal_ ? nominal_->calls() : 0; }

 private:
  Rows gamma_, k1_, k2_, kp_, kd_, viscous_, coulomb_;
  bool pd_, compensate_;
  std::optional<NominalDynamics> nominal_;
  Vector ddq_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("super_twisting", SuperTwistingLaw)
