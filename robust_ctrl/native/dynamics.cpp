// The one instantiation of the Pinocchio algorithms the engine runs
// (dynamics.hpp), over its joint collection.

#include "dynamics.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace robust_ctrl_native {

const Vector &forward_dynamics(const Model &model, Data &data, const Vector &q, const Vector &v,
                               const Vector &tau) {
  return pinocchio::aba(model, data, q, v, tau);
}

const Vector &inverse_dynamics(const Model &model, Data &data, const Vector &q, const Vector &v,
                               const Vector &a) {
  return pinocchio::rnea(model, data, q, v, a);
}

void integrate_configuration(const Model &model, const Vector &q, const Vector &dv, Vector &out) {
  pinocchio::integrate(model, q, dv, out);
}

void configuration_difference(const Model &model, const double *q0, const double *q1,
                              double *out) {
  const Eigen::Map<const Vector> from(q0, model.nq), to(q1, model.nq);
  Eigen::Map<Vector> tangent(out, model.nv);
  pinocchio::difference(model, from, to, tangent);
}

}  // namespace robust_ctrl_native
