// Compiled fixed-step physics: robust_ctrl.physics.PythonPhysics's step in
// C++, the same arithmetic in the same order, so that a run stays what the
// Python engine gives to the last bits where both compile ABA alike (a test
// holds them together). The Python loop is left with one call per control
// period, substeps included.
//
// Pinocchio is used header-only: the model is rebuilt here from the Python
// model's joints, placements, inertias, armature and gravity, so this module
// shares no C++ ABI with the installed `pin` wheel.

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace py = pybind11;

namespace {

using Vector = Eigen::VectorXd;
using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;
using Rows = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowsIn = Eigen::Map<const Rows>;
// written in place: must already be C-contiguous float64 and writeable
using LogArray = py::array_t<double, py::array::c_style>;

// What one thread needs to step one run: Pinocchio's Data and the stages.
struct Workspace {
  explicit Workspace(const pinocchio::Model &model)
      : data(model), q(model.nq), stage_q(model.nq) {
    for (Vector *work : {&v, &torque, &applied, &a1, &a2, &a3, &a4, &v2, &v3, &v4})
      work->resize(model.nv);
  }
  pinocchio::Data data;
  Vector q, stage_q, v, torque, applied, a1, a2, a3, a4, v2, v3, v4;
};

// The joint types the engine rebuilds, by JointModel.shortname(); the
// Python side reads the names from here (JOINT_TYPES), so there is one list.
using JointFactory = pinocchio::JointModel (*)(const Vector3 &axis);
const std::map<std::string, JointFactory> &joint_factories() {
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

pinocchio::JointModel make_joint(const std::string &kind, const Vector3 &axis) {
  const auto found = joint_factories().find(kind);
  if (found == joint_factories().end())
    throw std::invalid_argument("joint type " + kind + " is not supported by the native engine");
  return found->second(axis);
}

// The instant-major logs of a batch, (T, B, n) C-contiguous float64, written
// in place: row k + 1 of q and dq is what advance(k) integrates to.
struct Logs {
  Logs(LogArray q_, LogArray dq_, LogArray tau_) : q(q_), dq(dq_), tau(tau_) {
    const std::initializer_list<const py::array *> arrays = {&q, &dq, &tau};
    for (const py::array *a : arrays)
      if (a->ndim() != 3) throw std::invalid_argument("logs must be (T, B, n) arrays");
    instants = q.shape(0);
    runs = q.shape(1);
    if (dq.shape(0) != instants || tau.shape(0) != instants || dq.shape(1) != runs ||
        tau.shape(1) != runs)
      throw std::invalid_argument("logs q, dq and tau must have the same (T, B)");
    q.mutable_data();  // raises unless writeable
    dq.mutable_data();
  }
  LogArray q, dq, tau;  // references held: the buffers outlive the stepper's use
  Eigen::Index instants = 0, runs = 0;
};

class Stepper {
 public:
  Stepper(const std::vector<std::string> &kinds, const std::vector<int> &parents,
          const std::vector<Vector3> &axes, const std::vector<Matrix3> &rotations,
          const std::vector<Vector3> &translations, const std::vector<double> &masses,
          const std::vector<Vector3> &levers, const std::vector<Matrix3> &inertias,
          const Vector3 &gravity_linear, const Vector3 &gravity_angular, const Vector &armature,
          const Vector &viscous, const Vector &coulomb, double smoothing_velocity, bool rk4,
          bool hold_sign, bool euclidean, double h, int substeps, int threads, LogArray log_q,
          LogArray log_dq, LogArray log_tau)
      : viscous_(viscous),
        coulomb_(coulomb),
        smoothing_(smoothing_velocity),
        rk4_(rk4),
        hold_sign_(hold_sign),
        euclidean_(euclidean),
        h_(h),
        substeps_(substeps),
        threads_(threads),
        logs_(log_q, log_dq, log_tau) {
    const std::size_t n = kinds.size();
    if (parents.size() != n || axes.size() != n || rotations.size() != n ||
        translations.size() != n || masses.size() != n || levers.size() != n ||
        inertias.size() != n)
      throw std::invalid_argument("joint descriptions must all have one entry per joint");
    if (threads < 1) throw std::invalid_argument("threads must be >= 1");
    if (substeps < 1) throw std::invalid_argument("substeps must be >= 1");
    for (std::size_t j = 0; j < n; ++j) {
      const auto id = model_.addJoint(static_cast<pinocchio::JointIndex>(parents[j]),
                                      make_joint(kinds[j], axes[j]),
                                      pinocchio::SE3(rotations[j], translations[j]),
                                      "joint" + std::to_string(j + 1));
      model_.inertias[id] =
          pinocchio::Inertia(masses[j], levers[j], pinocchio::Symmetric3(inertias[j]));
    }
    model_.gravity = pinocchio::Motion(gravity_linear, gravity_angular);
    const auto nv = static_cast<Eigen::Index>(model_.nv);
    if (armature.size() != nv || viscous.size() != nv || coulomb.size() != nv)
      throw std::invalid_argument("armature, viscous and coulomb must have shape (nv,)");
    model_.armature = armature;
    check_size("log_q columns", logs_.q.shape(2), model_.nq);
    check_size("log_dq columns", logs_.dq.shape(2), model_.nv);
    check_size("log_tau columns", logs_.tau.shape(2), model_.nv);
    spaces_.reserve(static_cast<std::size_t>(threads));
    for (int i = 0; i < threads; ++i) spaces_.emplace_back(model_);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  int threads() const { return threads_; }

  // Frictionless ABA of the rebuilt model, shape (nv,).
  Vector aba(const Vector &q, const Vector &v, const Vector &tau) {
    check_size("q", q.size(), model_.nq);
    check_size("v", v.size(), model_.nv);
    check_size("tau", tau.size(), model_.nv);
    return pinocchio::aba(model_, spaces_[0].data, q, v, tau);
  }

  // Integrates every run from log row k to row k + 1 (substeps fixed steps
  // under the held torques of row k); returns max |dq| of row k + 1 (NaN if
  // any is NaN). Runs are independent, so any thread count gives the same bits.
  double advance(Eigen::Index k, double t) {
    static_cast<void>(t);  // time enters only through disturbances, kept in Python
    if (k < 0 || k + 1 >= logs_.instants)
      throw std::invalid_argument("advance: k = " + std::to_string(k) + " outside [0, " +
                                  std::to_string(logs_.instants - 1) + ")");
    const Eigen::Index runs = logs_.runs, nq = model_.nq, nv = model_.nv;
    const RowsIn Q(logs_.q.data() + k * runs * nq, runs, nq);
    const RowsIn V(logs_.dq.data() + k * runs * nv, runs, nv);
    const RowsIn tau(logs_.tau.data() + k * runs * nv, runs, nv);
    Eigen::Map<Rows> Q_next(logs_.q.mutable_data() + (k + 1) * runs * nq, runs, nq);
    Eigen::Map<Rows> V_next(logs_.dq.mutable_data() + (k + 1) * runs * nv, runs, nv);
    double peak = 0.0;
    bool not_a_number = false;
    {
      py::gil_scoped_release release;
      const int threads = static_cast<int>(std::min<Eigen::Index>(threads_, runs));
#pragma omp parallel for num_threads(threads) schedule(static) if (threads > 1)
      for (Eigen::Index b = 0; b < runs; ++b) {
#ifdef _OPENMP
        Workspace &w = spaces_[omp_get_thread_num()];
#else
        Workspace &w = spaces_[0];
#endif
        w.q = Q.row(b).transpose();
        w.v = V.row(b).transpose();
        for (int i = 0; i < substeps_; ++i) {
          w.torque = tau.row(b).transpose();
          step_one(w);
        }
        Q_next.row(b) = w.q.transpose();
        V_next.row(b) = w.v.transpose();
      }
      for (Eigen::Index i = 0; i < V_next.size(); ++i) {
        const double speed = std::abs(V_next.data()[i]);
        if (std::isnan(speed))
          not_a_number = true;
        else if (speed > peak)
          peak = speed;
      }
    }
    return not_a_number ? std::numeric_limits<double>::quiet_NaN() : peak;
  }

 private:
  static void check_size(const char *name, Eigen::Index got, Eigen::Index expected) {
    if (got != expected)
      throw std::invalid_argument(std::string(name) + " has size " + std::to_string(got) +
                                  ", expected " + std::to_string(expected));
  }

  // sgn(dq) (with sgn(0) = 0) or tanh(dq / eps), as JointFriction's.
  double direction(double dq) const {
    if (smoothing_ <= 0.0) return dq > 0.0 ? 1.0 : (dq < 0.0 ? -1.0 : (dq == 0.0 ? 0.0 : dq));
    return std::tanh(dq / smoothing_);
  }

  // Friction-loaded ABA at one stage; w.torque already holds a held Coulomb term.
  void acceleration(Workspace &w, const Vector &q, const Vector &v, Vector &out) const {
    w.applied = w.torque - viscous_.cwiseProduct(v);
    if (!hold_sign_)
      for (Eigen::Index i = 0; i < v.size(); ++i) w.applied[i] -= coulomb_[i] * direction(v[i]);
    out = pinocchio::aba(model_, w.data, q, v, w.applied);
  }

  void integrate(const Vector &q, const Vector &dv, Vector &out) const {
    if (euclidean_)
      out = q + dv;
    else
      out = pinocchio::integrate(model_, q, dv);
  }

  // One fixed step of (w.q, w.v) in place, under w.torque.
  void step_one(Workspace &w) const {
    if (hold_sign_)
      for (Eigen::Index i = 0; i < w.v.size(); ++i)
        w.torque[i] = w.torque[i] - coulomb_[i] * direction(w.v[i]);
    const double h = h_;
    if (!rk4_) {  // semi-implicit Euler
      acceleration(w, w.q, w.v, w.a1);
      w.v2 = w.v + h * w.a1;
      integrate(w.q, h * w.v2, w.stage_q);
      w.q.swap(w.stage_q);
      w.v.swap(w.v2);
      return;
    }
    const double half = 0.5 * h, sixth = h / 6.0;
    acceleration(w, w.q, w.v, w.a1);
    w.v2 = w.v + half * w.a1;
    integrate(w.q, half * w.v, w.stage_q);
    acceleration(w, w.stage_q, w.v2, w.a2);
    w.v3 = w.v + half * w.a2;
    integrate(w.q, half * w.v2, w.stage_q);
    acceleration(w, w.stage_q, w.v3, w.a3);
    w.v4 = w.v + h * w.a3;
    integrate(w.q, h * w.v3, w.stage_q);
    acceleration(w, w.stage_q, w.v4, w.a4);
    integrate(w.q, sixth * (w.v + 2.0 * (w.v2 + w.v3) + w.v4), w.stage_q);
    w.v = w.v + sixth * (w.a1 + 2.0 * (w.a2 + w.a3) + w.a4);
    w.q.swap(w.stage_q);
  }

  pinocchio::Model model_;
  Vector viscous_, coulomb_;
  double smoothing_;
  bool rk4_, hold_sign_, euclidean_;
  double h_;
  int substeps_, threads_;
  Logs logs_;
  std::vector<Workspace> spaces_;
};

}  // namespace

PYBIND11_MODULE(_stepper, m) {
  m.doc() = "Compiled fixed-step physics for robust_ctrl.physics (see NativePhysics).";
  std::vector<std::string> joint_types;
  for (const auto &entry : joint_factories()) joint_types.push_back(entry.first);
  m.attr("JOINT_TYPES") = joint_types;
  py::class_<Stepper>(m, "Stepper")
      .def(py::init<const std::vector<std::string> &, const std::vector<int> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &,
                    const std::vector<Vector3> &, const std::vector<double> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &, const Vector3 &,
                    const Vector3 &, const Vector &, const Vector &, const Vector &, double, bool,
                    bool, bool, double, int, int, LogArray, LogArray, LogArray>(),
           py::arg("kinds"), py::arg("parents"), py::arg("axes"), py::arg("rotations"),
           py::arg("translations"), py::arg("masses"), py::arg("levers"), py::arg("inertias"),
           py::arg("gravity_linear"), py::arg("gravity_angular"), py::arg("armature"),
           py::arg("viscous"), py::arg("coulomb"), py::arg("smoothing_velocity"),
           py::arg("rk4"), py::arg("hold_sign"), py::arg("euclidean"), py::arg("step"),
           py::arg("substeps"), py::arg("threads"), py::arg("log_q").noconvert(),
           py::arg("log_dq").noconvert(), py::arg("log_tau").noconvert())
      .def_property_readonly("nq", &Stepper::nq)
      .def_property_readonly("nv", &Stepper::nv)
      .def_property_readonly("threads", &Stepper::threads)
      .def("aba", &Stepper::aba, py::arg("q"), py::arg("v"), py::arg("tau"))
      .def("advance", &Stepper::advance, py::arg("k"), py::arg("t"));
}
