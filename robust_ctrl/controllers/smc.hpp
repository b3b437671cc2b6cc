// Compiled twin of smc.py's SlidingModeBatch (see native/law.hpp).
#pragma once

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = u_eq + k switch(S, phi), u_eq = RNEA_o(q, dq, ddq_d + gamma de)
// (+ the nominal friction F_o when compensated: sgn, or tanh(dq / smoothing)
// where smoothing > 0), eq. (23).
class SMCLaw : public Law {
 public:
  explicit SMCLaw(const LawSpec &spec)
      : gamma_(spec.gain("gamma")),
        k_(spec.gain("k")),
        phi_(spec.gain("phi")),
        compensate_(spec.flag("compensate")),
        switching_(spec.switching),
        nominal_(spec) {
    if (compensate_) {
      viscous_ = spec.gain("viscous");
      coulomb_ = spec.gain("coulomb");
      smoothing_ = spec.gain("smoothing");
    }
    ddq_.resize(spec.nv);
  }

  void torque(Eigen::Index r, const Point &x, const double *, double *out) override {
    const double *gamma = gamma_.row(r).data(), *k = k_.row(r).data();
    const double *phi = phi_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n) ddq_[n] = x.ddq_d[n] + gamma[n] * x.de[n];
    const Vector &u = nominal_.inverse(x, ddq_);
    const double *viscous = compensate_ ? viscous_.row(r).data() : nullptr;
    const double *coulomb = compensate_ ? coulomb_.row(r).data() : nullptr;
    const double *smoothing = compensate_ ? smoothing_.row(r).data() : nullptr;
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      double value = u[n];
      if (compensate_)
        value = value + friction_torque(viscous[n], coulomb[n], smoothing[n], x.dq[n]);
      const double S = gamma[n] * x.e[n] + x.de[n];  // eq. (13)
      out[n] = value + k[n] * switching_(S, phi[n]);
    }
  }

  bool needs_nominal() const override { return true; }
  long long nominal_calls() const override { return nominal_.calls(); }

 private:
  Rows gamma_, k_, phi_, viscous_, coulomb_, smoothing_;
  bool compensate_;
  Switching switching_;
  NominalDynamics nominal_;
  Vector ddq_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("smc", SMCLaw)
