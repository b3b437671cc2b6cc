// Compiled twin of pd_smc.py's PDSlidingModeBatch (see native/law.hpp).
#pragma once

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = kp e + kd de + k switch(S, phi), S = gamma e + de (eq. 13, 26).
class PDSMCLaw : public Law {
 public:
  explicit PDSMCLaw(const LawSpec &spec)
      : kp_(spec.gain("kp")),
        kd_(spec.gain("kd")),
        k_(spec.gain("k")),
        phi_(spec.gain("phi")),
        gamma_(spec.gain("gamma")),
        switching_(spec.switching) {}

  void torque(Eigen::Index r, const Point &x, const double *, double *out) override {
    const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data(), *k = k_.row(r).data();
    const double *phi = phi_.row(r).data(), *gamma = gamma_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      const double S = gamma[n] * x.e[n] + x.de[n];  // eq. (13)
      out[n] = kp[n] * x.e[n] + kd[n] * x.de[n] + k[n] * switching_(S, phi[n]);  // eq. (26)
    }
  }

 private:
  Rows kp_, kd_, k_, phi_, gamma_;
  Switching switching_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("pd_smc", PDSMCLaw)
