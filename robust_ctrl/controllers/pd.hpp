// Compiled twins of pd.py's PDBatch and PIDBatch (see native/law.hpp).
#pragma once

#include "../native/law.hpp"

namespace robust_ctrl_native {

// tau = kp e + kd de.
class PDLaw : public Law {
 public:
  explicit PDLaw(const LawSpec &spec) : kp_(spec.gain("kp")), kd_(spec.gain("kd")) {}

  void torque(Eigen::Index r, const Point &x, const double *, double *out) override {
    const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n) out[n] = kp[n] * x.e[n] + kd[n] * x.de[n];
  }

 private:
  Rows kp_, kd_;
};

// tau = kp e + ki I + kd de, the integral I advanced by forward Euler.
class PIDLaw : public Law {
 public:
  explicit PIDLaw(const LawSpec &spec)
      : kp_(spec.gain("kp")), kd_(spec.gain("kd")), ki_(spec.gain("ki")) {}

  void torque(Eigen::Index r, const Point &x, const double *I, double *out) override {
    const double *kp = kp_.row(r).data(), *kd = kd_.row(r).data(), *ki = ki_.row(r).data();
    for (Eigen::Index n = 0; n < x.nv; ++n)
      out[n] = kp[n] * x.e[n] + ki[n] * I[n] + kd[n] * x.de[n];
  }

  void advance(Eigen::Index, const Point &x, double *I, double dt) override {
    for (Eigen::Index n = 0; n < x.nv; ++n) I[n] = I[n] + x.e[n] * dt;
  }

  bool stateful() const override { return true; }

 private:
  Rows kp_, kd_, ki_;
};

}  // namespace robust_ctrl_native

REGISTER_LAW("pd", PDLaw)
REGISTER_LAW("pid", PIDLaw)
