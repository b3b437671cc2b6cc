// Pinocchio as the engine uses it: the joint types it builds, as a joint
// collection; the Model, Data and JointModel over it; and the four
// algorithms it runs, declared here and instantiated once, in dynamics.cpp.
//
// Pinocchio's default collection holds 25 joint types (free-flyer,
// spherical, helical, composite, mimic...): every algorithm's joint visitor
// is instantiated once per type, which made the engine's compile take 3.8 GB
// in one process. The twelve here are those body.cpp's joint_factories
// names; each joint's arithmetic is Pinocchio's own, so a step is what
// pin.aba gives, bit for bit (tests/test_physics.py). Only body.cpp (the
// model's construction) and dynamics.cpp (the algorithms) include this
// header: Pinocchio's headers alone take 0.6 GB to compile.
//
// Pinocchio's model and data ask whether a joint is a mimic one with a strict
// boost::get, which does not compile against a variant without mimic joints:
// setup.py defines BOOST_VARIANT_USE_RELAXED_GET_BY_DEFAULT for every
// translation unit (the same Boost in each), so the answer is "no".
#pragma once

#ifndef BOOST_VARIANT_USE_RELAXED_GET_BY_DEFAULT
#error "build robust_ctrl.native with BOOST_VARIANT_USE_RELAXED_GET_BY_DEFAULT (setup.py)"
#endif

#include <boost/variant.hpp>
#include <pinocchio/multibody.hpp>

#include "common.hpp"

namespace robust_ctrl_native {

template <typename _Scalar, int _Options>
struct EngineJointsTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;

  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 0> JointModelRUBX;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 1> JointModelRUBY;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 2> JointModelRUBZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options>
      JointModelPrismaticUnaligned;
  typedef pinocchio::JointModelRevoluteUnboundedUnalignedTpl<Scalar, Options>
      JointModelRevoluteUnboundedUnaligned;

  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelPX, JointModelPY,
                         JointModelPZ, JointModelRUBX, JointModelRUBY, JointModelRUBZ,
                         JointModelRevoluteUnaligned, JointModelPrismaticUnaligned,
                         JointModelRevoluteUnboundedUnaligned>
      JointModelVariant;

  typedef boost::variant<pinocchio::JointDataRevoluteTpl<Scalar, Options, 0>,
                         pinocchio::JointDataRevoluteTpl<Scalar, Options, 1>,
                         pinocchio::JointDataRevoluteTpl<Scalar, Options, 2>,
                         pinocchio::JointDataPrismaticTpl<Scalar, Options, 0>,
                         pinocchio::JointDataPrismaticTpl<Scalar, Options, 1>,
                         pinocchio::JointDataPrismaticTpl<Scalar, Options, 2>,
                         pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 0>,
                         pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 1>,
                         pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 2>,
                         pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options>,
                         pinocchio::JointDataPrismaticUnalignedTpl<Scalar, Options>,
                         pinocchio::JointDataRevoluteUnboundedUnalignedTpl<Scalar, Options>>
      JointDataVariant;
};

using Model = pinocchio::ModelTpl<double, 0, EngineJointsTpl>;
using Data = pinocchio::DataTpl<double, 0, EngineJointsTpl>;
using JointModel = pinocchio::JointModelTpl<double, 0, EngineJointsTpl>;

// pinocchio::aba, frictionless: data.ddq, (nv,).
const Vector &forward_dynamics(const Model &model, Data &data, const Vector &q, const Vector &v,
                               const Vector &tau);
// pinocchio::rnea: data.tau, (nv,).
const Vector &inverse_dynamics(const Model &model, Data &data, const Vector &q, const Vector &v,
                               const Vector &a);
// pinocchio::integrate: q (+) dv, (nq,), into out (written in place, so that
// the loop allocates nothing).
void integrate_configuration(const Model &model, const Vector &q, const Vector &dv, Vector &out);
// pinocchio::difference: q1 (-) q0, the tangent from q0 to q1, (nv,), into out
// (q0 and q1 (nq,)); written in place, so that the loop allocates nothing.
void configuration_difference(const Model &model, const double *q0, const double *q1,
                              double *out);

}  // namespace robust_ctrl_native
