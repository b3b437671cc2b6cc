// A rigid-body model rebuilt from the Python model's description (joint
// types and axes, parent tree, placements, link inertias, armature,
// gravity), frictionless, and the Pinocchio algorithms the engine runs on
// it. Pinocchio is used header-only: the model is rebuilt here, over the
// engine's own joint collection (dynamics.hpp), so this module shares no C++
// ABI with the installed `pin` wheel.
//
// This header holds no Pinocchio type: the model and its data are built in
// body.cpp, the algorithms instantiated once in dynamics.cpp, and every other
// translation unit calls them through Body, with a BodyData of its own.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common.hpp"

namespace robust_ctrl_native {

// The joint types the engine rebuilds, by JointModel.shortname(); the
// Python side reads the names from here (JOINT_TYPES), so there is one list.
std::vector<std::string> joint_types();

class Body;

// A Pinocchio Data for one Body's joints: where the algorithms work. One
// per thread (stepper.hpp's Workspace) or per law (law.hpp's
// NominalDynamics), so that runs on different threads share none.
class BodyData {
 public:
  explicit BodyData(const Body &body);
  ~BodyData();
  BodyData(BodyData &&other) noexcept;
  BodyData &operator=(BodyData &&other) noexcept;

 private:
  friend class Body;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class Body {
 public:
  Body(const std::vector<std::string> &kinds, const std::vector<int> &parents,
       const std::vector<Vector3> &axes, const std::vector<Matrix3> &rotations,
       const std::vector<Vector3> &translations, const std::vector<double> &masses,
       const std::vector<Vector3> &levers, const std::vector<Matrix3> &inertias,
       const Vector3 &gravity_linear, const Vector3 &gravity_angular, const Vector &armature);
  ~Body();

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  // Same joint types on the same tree: one Data layout serves both.
  bool same_joints(const Body &other) const {
    return kinds_ == other.kinds_ && parents_ == other.parents_;
  }

  // The algorithms, in a caller's data (made from this body).
  // Frictionless ABA, (nv,): valid until the next call on data.
  const Vector &forward(BodyData &data, const Vector &q, const Vector &v,
                        const Vector &tau) const;
  // RNEA, (nv,): valid until the next call on data.
  const Vector &inverse(BodyData &data, const Vector &q, const Vector &v,
                        const Vector &a) const;
  // q (+) dv on the configuration manifold, (nq,), into out (sized nq).
  void integrate(const Vector &q, const Vector &dv, Vector &out) const;
  // q1 (-) q0 on the configuration manifold (pinocchio::difference): the
  // tangent (nv,) from q0 to q1 (nq,) each, into out.
  void difference(const double *q0, const double *q1, double *out) const;

  // Frictionless ABA, shape (nv,).
  Vector aba(const Vector &q, const Vector &v, const Vector &tau);

  // Seconds per frictionless ABA call at (q, v, tau), over `repeats` calls
  // timed here (no Python in between): the physical floor of a step.
  double time_aba(const Vector &q, const Vector &v, const Vector &tau, int repeats);

  // Seconds per RNEA call at (q, v, a), timed as time_aba: the floor of a
  // model-based law's own Pinocchio work.
  double time_rnea(const Vector &q, const Vector &v, const Vector &a, int repeats);

  // RNEA row by row: Q (B, nq), V and A (B, nv); returns (B, nv).
  Rows rnea(const Eigen::Ref<const Rows> &Q, const Eigen::Ref<const Rows> &V,
            const Eigen::Ref<const Rows> &A);

 private:
  friend class BodyData;
  void check_args(const Vector &q, const Vector &v, const Vector &tau,
                  const char *third = "tau") const {
    check_size("q", q.size(), nq_);
    check_size("v", v.size(), nv_);
    check_size(third, tau.size(), nv_);
  }

  struct Impl;  // the Pinocchio model
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<BodyData> data_;  // for the calls from Python
  int nq_ = 0, nv_ = 0;
  std::vector<std::string> kinds_;
  std::vector<int> parents_;
  Vector q_, v_, a_;
  double checksum_ = 0.0;
};

}  // namespace robust_ctrl_native
