// Body (body.hpp): the Pinocchio model built over the engine's joint
// collection (dynamics.hpp), and its calls of the algorithms (dynamics.cpp).

#include "body.hpp"

#include <chrono>
#include <map>
#include <stdexcept>

#include "dynamics.hpp"

namespace robust_ctrl_native {

namespace {

using JointFactory = JointModel (*)(const Vector3 &axis);

const std::map<std::string, JointFactory> &joint_factories() {
  // each a member of the engine's joint collection (dynamics.hpp)
  using J = EngineJointsTpl<double, 0>;
  static const std::map<std::string, JointFactory> factories = {
      {"JointModelRX", [](const Vector3 &) -> JointModel { return J::JointModelRX(); }},
      {"JointModelRY", [](const Vector3 &) -> JointModel { return J::JointModelRY(); }},
      {"JointModelRZ", [](const Vector3 &) -> JointModel { return J::JointModelRZ(); }},
      {"JointModelPX", [](const Vector3 &) -> JointModel { return J::JointModelPX(); }},
      {"JointModelPY", [](const Vector3 &) -> JointModel { return J::JointModelPY(); }},
      {"JointModelPZ", [](const Vector3 &) -> JointModel { return J::JointModelPZ(); }},
      {"JointModelRUBX", [](const Vector3 &) -> JointModel { return J::JointModelRUBX(); }},
      {"JointModelRUBY", [](const Vector3 &) -> JointModel { return J::JointModelRUBY(); }},
      {"JointModelRUBZ", [](const Vector3 &) -> JointModel { return J::JointModelRUBZ(); }},
      {"JointModelRevoluteUnaligned",
       [](const Vector3 &axis) -> JointModel { return J::JointModelRevoluteUnaligned(axis); }},
      {"JointModelPrismaticUnaligned",
       [](const Vector3 &axis) -> JointModel { return J::JointModelPrismaticUnaligned(axis); }},
      {"JointModelRevoluteUnboundedUnaligned",
       [](const Vector3 &axis) -> JointModel {
         return J::JointModelRevoluteUnboundedUnaligned(axis);
       }},
  };
  return factories;
}

JointModel make_joint(const std::string &kind, const Vector3 &axis) {
  const auto found = joint_factories().find(kind);
  if (found == joint_factories().end())
    throw std::invalid_argument("joint type " + kind + " is not supported by the native engine");
  return found->second(axis);
}

}  // namespace

std::vector<std::string> joint_types() {
  std::vector<std::string> names;
  for (const auto &entry : joint_factories()) names.push_back(entry.first);
  return names;
}

struct Body::Impl {
  Model model;
};

struct BodyData::Impl {
  explicit Impl(const Model &model) : data(model) {}
  Data data;
};

BodyData::BodyData(const Body &body) : impl_(std::make_unique<Impl>(body.impl_->model)) {}
BodyData::~BodyData() = default;
BodyData::BodyData(BodyData &&other) noexcept = default;
BodyData &BodyData::operator=(BodyData &&other) noexcept = default;

Body::Body(const std::vector<std::string> &kinds, const std::vector<int> &parents,
           const std::vector<Vector3> &axes, const std::vector<Matrix3> &rotations,
           const std::vector<Vector3> &translations, const std::vector<double> &masses,
           const std::vector<Vector3> &levers, const std::vector<Matrix3> &inertias,
           const Vector3 &gravity_linear, const Vector3 &gravity_angular,
           const Vector &armature)
    : impl_(std::make_unique<Impl>()) {
  const std::size_t n = kinds.size();
  if (parents.size() != n || axes.size() != n || rotations.size() != n ||
      translations.size() != n || masses.size() != n || levers.size() != n ||
      inertias.size() != n)
    throw std::invalid_argument("joint descriptions must all have one entry per joint");
  Model &model = impl_->model;
  for (std::size_t j = 0; j < n; ++j) {
    const auto id = model.addJoint(static_cast<pinocchio::JointIndex>(parents[j]),
                                   make_joint(kinds[j], axes[j]),
                                   pinocchio::SE3(rotations[j], translations[j]),
                                   "joint" + std::to_string(j + 1));
    model.inertias[id] =
        pinocchio::Inertia(masses[j], levers[j], pinocchio::Symmetric3(inertias[j]));
  }
  model.gravity = pinocchio::Motion(gravity_linear, gravity_angular);
  check_size("armature", armature.size(), model.nv);
  model.armature = armature;
  nq_ = model.nq;
  nv_ = model.nv;
  kinds_ = kinds;
  parents_ = parents;
  data_ = std::make_unique<BodyData>(*this);
}

Body::~Body() = default;

const Vector &Body::forward(BodyData &data, const Vector &q, const Vector &v,
                            const Vector &tau) const {
  return forward_dynamics(impl_->model, data.impl_->data, q, v, tau);
}

const Vector &Body::inverse(BodyData &data, const Vector &q, const Vector &v,
                            const Vector &a) const {
  return inverse_dynamics(impl_->model, data.impl_->data, q, v, a);
}

void Body::integrate(const Vector &q, const Vector &dv, Vector &out) const {
  integrate_configuration(impl_->model, q, dv, out);
}

void Body::difference(const double *q0, const double *q1, double *out) const {
  configuration_difference(impl_->model, q0, q1, out);
}

Vector Body::aba(const Vector &q, const Vector &v, const Vector &tau) {
  check_args(q, v, tau);
  return forward(*data_, q, v, tau);
}

double Body::time_aba(const Vector &q, const Vector &v, const Vector &tau, int repeats) {
  check_args(q, v, tau);
  if (repeats < 1) throw std::invalid_argument("repeats must be >= 1");
  const auto start = std::chrono::steady_clock::now();
  // summed into a member, so that the calls cannot be optimised away
  for (int i = 0; i < repeats; ++i) checksum_ += forward(*data_, q, v, tau)[0];
  const auto stop = std::chrono::steady_clock::now();
  return std::chrono::duration<double>(stop - start).count() / repeats;
}

double Body::time_rnea(const Vector &q, const Vector &v, const Vector &a, int repeats) {
  check_args(q, v, a, "a");
  if (repeats < 1) throw std::invalid_argument("repeats must be >= 1");
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < repeats; ++i) checksum_ += inverse(*data_, q, v, a)[0];
  const auto stop = std::chrono::steady_clock::now();
  return std::chrono::duration<double>(stop - start).count() / repeats;
}

Rows Body::rnea(const Eigen::Ref<const Rows> &Q, const Eigen::Ref<const Rows> &V,
                const Eigen::Ref<const Rows> &A) {
  check_size("Q columns", Q.cols(), nq_);
  check_size("V columns", V.cols(), nv_);
  check_size("A columns", A.cols(), nv_);
  check_size("V rows", V.rows(), Q.rows());
  check_size("A rows", A.rows(), Q.rows());
  Rows out(Q.rows(), nv_);
  for (Eigen::Index b = 0; b < Q.rows(); ++b) {
    q_ = Q.row(b).transpose();
    v_ = V.row(b).transpose();
    a_ = A.row(b).transpose();
    out.row(b) = inverse(*data_, q_, v_, a_).transpose();
  }
  return out;
}

}  // namespace robust_ctrl_native
