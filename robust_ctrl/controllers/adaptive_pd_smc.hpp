// Compiled twin of adaptive_pd_smc.py's AdaptivePDSMCBatch (see native/law.hpp).
#pragma once

#include <cmath>

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = kp e + kd de + rho_hat (additive, eq. 42) or + rho_hat sat(S, phi);
// rho_hat advanced by dt L S (additive) or dt L |S| (eq. 44-45), clipped to
// [-rho_max, rho_max] where a bound is given.
class AdaptiveLaw : public Law {
 public:
  explicit AdaptiveLaw(const LawSpec &spec)
      : kp_(spec.gain("kp")),
        kd_(spec.gain("kd")),
        L_(spec.gain("L")),
        phi_(spec.gain("phi")),
        gamma_(spec.gain("gamma")),
        bounded_(spec.optional_gain("rho_max") != nullptr),
        additive_(spec.flag("additive")) {
    if (bounded_) rho_max_ = *spec.optional_gain("rho_max");
  }

  void torque(Eigen::Index r, const Point &x, const double *rho, double *out) override {
    const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data(), *phi = phi_.row(r).data();
    const double *gamma = gamma_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      const double pd = kp[n] * x.e[n] + kd[n] * x.de[n];
      out[n] = additive_ ? pd + rho[n]  // eq. (42)
                         : pd + rho[n] * unit_clip((gamma[n] * x.e[n] + x.de[n]) / phi[n]);
    }
  }

  void advance(Eigen::Index r, const Point &x, double *rho, double dt) override {
    const double *L = L_.row(r).data(), *gamma = gamma_.row(r).data();
    const double *top = bounded_ ? rho_max_.row(r).data() : nullptr;
    for (Eigen::Index n = 0; n < x.nv; ++n) {
      const double S = gamma[n] * x.e[n] + x.de[n];
      rho[n] = rho[n] + dt * L[n] * (additive_ ? S : std::abs(S));  // eq. (44-45)
      if (top) {
        const double low = (rho[n] < -top[n]) ? -top[n] : rho[n];
        rho[n] = (top[n] < low) ? top[n] : low;
      }
    }
  }

  bool stateful() const override { return true; }

 private:
  Rows kp_, kd_, L_, phi_, gamma_, rho_max_;
  bool bounded_, additive_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("adaptive", AdaptiveLaw)
