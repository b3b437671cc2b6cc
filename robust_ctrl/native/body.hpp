// A rigid-body model rebuilt from the Python model's description (joint
// types and axes, parent tree, placements, link inertias, armature,
// gravity), frictionless. Pinocchio is used header-only: the model is
// rebuilt here, so this module shares no C++ ABI with the installed `pin`
// wheel.
#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "common.hpp"

namespace robust_ctrl_native {

// The joint types the engine rebuilds, by JointModel.shortname(); the
// Python side reads the names from here (JOINT_TYPES), so there is one list.
using JointFactory = pinocchio::JointModel (*)(const Vector3 &axis);
inline const std::map<std::string, JointFactory> &joint_factories() {
  using namespace pinocchio;
  static const std::map<std::string, JointFactory> factories = {
      {"JointModelRX", [](const Vector3 &) -> JointModel { return JointModelRX(); }},
      {"JointModelRY", [](const Vector3 &) -> JointModel { return JointModelRY(); }},
      {"JointModelRZ", [](const Vector3 &) -> JointModel { return JointModelRZ(); }},
      {"JointModelPX", [](const Vector3 &) -> JointModel { return JointModelPX(); }},
      {"JointModelPY", [](const Vector3 &) -> JointModel { return JointModelPY(); }},
      {"JointModelPZ", [](const Vector3 &) -> JointModel { return JointModelPZ(); }},
      {"JointModelRUBX", [](const Vector3 &) -> JointModel { return JointModelRUBX(); }},
      {"JointModelRUBY", [](const Vector3 &) -> JointModel { return JointModelRUBY(); }},
      {"JointModelRUBZ", [](const Vector3 &) -> JointModel { return JointModelRUBZ(); }},
      {"JointModelRevoluteUnaligned",
       [](const Vector3 &axis) -> JointModel { return JointModelRevoluteUnaligned(axis); }},
      {"JointModelPrismaticUnaligned",
       [](const Vector3 &axis) -> JointModel { return JointModelPrismaticUnaligned(axis); }},
      {"JointModelRevoluteUnboundedUnaligned",
       [](const Vector3 &axis) -> JointModel {
         return JointModelRevoluteUnboundedUnaligned(axis);
       }},
  };
  return factories;
}

inline pinocchio::JointModel make_joint(const std::string &kind, const Vector3 &axis) {
  const auto found = joint_factories().find(kind);
  if (found == joint_factories().end())
    throw std::invalid_argument("joint type " + kind + " is not supported by the native engine");
  return found->second(axis);
}

class Body {
 public:
  Body(const std::vector<std::string> &kinds, const std::vector<int> &parents,
       const std::vector<Vector3> &axes, const std::vector<Matrix3> &rotations,
       const std::vector<Vector3> &translations, const std::vector<double> &masses,
       const std::vector<Vector3> &levers, const std::vector<Matrix3> &inertias,
       const Vector3 &gravity_linear, const Vector3 &gravity_angular, const Vector &armature) {
    const std::size_t n = kinds.size();
    if (parents.size() != n || axes.size() != n || rotations.size() != n ||
        translations.size() != n || masses.size() != n || levers.size() != n ||
        inertias.size() != n)
      throw std::invalid_argument("joint descriptions must all have one entry per joint");
    for (std::size_t j = 0; j < n; ++j) {
      const auto id = model_.addJoint(static_cast<pinocchio::JointIndex>(parents[j]),
                                      make_joint(kinds[j], axes[j]),
                                      pinocchio::SE3(rotations[j], translations[j]),
                                      "joint" + std::to_string(j + 1));
      model_.inertias[id] =
          pinocchio::Inertia(masses[j], levers[j], pinocchio::Symmetric3(inertias[j]));
    }
    model_.gravity = pinocchio::Motion(gravity_linear, gravity_angular);
    check_size("armature", armature.size(), model_.nv);
    model_.armature = armature;
    kinds_ = kinds;
    parents_ = parents;
    data_ = std::make_unique<pinocchio::Data>(model_);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  const pinocchio::Model &model() const { return model_; }
  // Same joint types on the same tree: one Data layout serves both.
  bool same_joints(const Body &other) const {
    return kinds_ == other.kinds_ && parents_ == other.parents_;
  }

  // Frictionless ABA, shape (nv,).
  Vector aba(const Vector &q, const Vector &v, const Vector &tau) {
    check_args(q, v, tau);
    return pinocchio::aba(model_, *data_, q, v, tau);
  }

  // Seconds per frictionless ABA call at (q, v, tau), over `repeats` calls
  // timed here (no Python in between): the physical floor of a step.
  double time_aba(const Vector &q, const Vector &v, const Vector &tau, int repeats) {
    check_args(q, v, tau);
    if (repeats < 1) throw std::invalid_argument("repeats must be >= 1");
    const auto start = std::chrono::steady_clock::now();
    // summed into a member, so that the calls cannot be optimised away
    for (int i = 0; i < repeats; ++i) checksum_ += pinocchio::aba(model_, *data_, q, v, tau)[0];
    const auto stop = std::chrono::steady_clock::now();
    return std::chrono::duration<double>(stop - start).count() / repeats;
  }

  // RNEA row by row: Q (B, nq), V and A (B, nv); returns (B, nv).
  Rows rnea(const Eigen::Ref<const Rows> &Q, const Eigen::Ref<const Rows> &V,
            const Eigen::Ref<const Rows> &A) {
    check_size("Q columns", Q.cols(), model_.nq);
    check_size("V columns", V.cols(), model_.nv);
    check_size("A columns", A.cols(), model_.nv);
    check_size("V rows", V.rows(), Q.rows());
    check_size("A rows", A.rows(), Q.rows());
    Rows out(Q.rows(), model_.nv);
    for (Eigen::Index b = 0; b < Q.rows(); ++b) {
      q_ = Q.row(b).transpose();
      v_ = V.row(b).transpose();
      a_ = A.row(b).transpose();
      out.row(b) = pinocchio::rnea(model_, *data_, q_, v_, a_).transpose();
    }
    return out;
  }

 private:
  void check_args(const Vector &q, const Vector &v, const Vector &tau) const {
    check_size("q", q.size(), model_.nq);
    check_size("v", v.size(), model_.nv);
    check_size("tau", tau.size(), model_.nv);
  }

  pinocchio::Model model_;
  std::unique_ptr<pinocchio::Data> data_;
  std::vector<std::string> kinds_;
  std::vector<int> parents_;
  Vector q_, v_, a_;
  double checksum_ = 0.0;
};

}  // namespace robust_ctrl_native
