// Compiled fixed-step physics: robust_ctrl.physics.PythonPhysics's step in
// C++, the same arithmetic in the same order, so that a run stays what the
// Python engine gives to the last bits where both compile ABA alike (a test
// holds them together). The Python loop is left with one call per control
// period, substeps included, for a batch of runs whose plants may differ
// (a campaign's draws); and model-based laws get RNEA for a whole batch in
// one call (Body.rnea).
//
// Pinocchio is used header-only: each model is rebuilt here from the Python
// model's joints, placements, inertias, armature and gravity, so this module
// shares no C++ ABI with the installed `pin` wheel.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <pthread.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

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


// A process forked after OpenMP started its threads (a campaign's pool
// workers, forked from a parent that stepped a batch on two threads)
// inherits a thread pool whose threads did not survive the fork: GNU
// libgomp then hangs in the first parallel region. The child steps on one
// thread instead, and never enters an OpenMP construct.
std::atomic<bool> omp_started{false};
std::atomic<bool> omp_inherited{false};
void after_fork_in_child() {
  if (omp_started.load()) omp_inherited.store(true);
}

int usable_threads(int wanted) {
#ifdef _OPENMP
  if (wanted <= 1 || omp_inherited.load()) return 1;
  omp_started.store(true);
  return wanted;
#else
  static_cast<void>(wanted);
  return 1;
#endif
}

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

void check_size(const char *name, Eigen::Index got, Eigen::Index expected) {
  if (got != expected)
    throw std::invalid_argument(std::string(name) + " has size " + std::to_string(got) +
                                ", expected " + std::to_string(expected));
}

// A rigid-body model rebuilt from its description; frictionless.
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
    check_size("q", q.size(), model_.nq);
    check_size("v", v.size(), model_.nv);
    check_size("tau", tau.size(), model_.nv);
    return pinocchio::aba(model_, *data_, q, v, tau);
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
  pinocchio::Model model_;
  std::unique_ptr<pinocchio::Data> data_;
  std::vector<std::string> kinds_;
  std::vector<int> parents_;
  Vector q_, v_, a_;
};

// One run's plant: its body and its friction.
struct PlantModel {
  std::shared_ptr<Body> body;
  Vector viscous, coulomb;
  double smoothing = 0.0;  // 0: sgn; else the tanh velocity scale
};

// What one thread needs to step one run: a Data per plant and the stages.
struct Workspace {
  explicit Workspace(const std::vector<PlantModel> &plants) {
    const pinocchio::Model &model = plants.front().body->model();
    for (const PlantModel &p : plants) datas.emplace_back(p.body->model());
    q.resize(model.nq);
    stage_q.resize(model.nq);
    q_new.resize(model.nq);
    for (Vector *work : {&v, &torque, &applied, &a1, &a2, &a3, &a4, &v2, &v3, &v4, &a5, &a6,
                         &a7, &v5, &v6, &v_new, &held, &e_q, &e_v})
      work->resize(model.nv);
  }
  std::vector<pinocchio::Data> datas;
  Vector q, stage_q, v, torque, applied, a1, a2, a3, a4, v2, v3, v4;
  // the automatic step's further stages (robust_ctrl.auto_step)
  Vector q_new, a5, a6, a7, v5, v6, v_new, held, e_q, e_v;
};

// Dormand-Prince 5(4), robust_ctrl.auto_step's coefficients and constants:
// the same doubles (each quotient rounded once, here as there).
namespace dp {
constexpr double C2 = 1.0 / 5.0, C3 = 3.0 / 10.0, C4 = 4.0 / 5.0, C5 = 8.0 / 9.0;
constexpr double A21 = 1.0 / 5.0;
constexpr double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
constexpr double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
constexpr double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                 A54 = -212.0 / 729.0;
constexpr double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                 A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
constexpr double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0,
                 B5 = -2187.0 / 6784.0, B6 = 11.0 / 84.0;
constexpr double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                 E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
constexpr double SAFETY = 0.9, SHRINK = 0.2, GROW = 5.0, APPROACH = 0.9;
constexpr double LAND = 1.0 - 1e-6;
constexpr int CROSSING_DIVISIONS = 100;
}  // namespace dp

// One run's automatic-step record: the next trial step and
// (periods, min, max, total, limit hits, rejected) substeps.
struct AutoRecord {
  double h = 0.0;
  long long totals[6] = {0, 0, 0, 0, 0, 0};
};

class Stepper {
 public:
  Stepper(const std::vector<std::shared_ptr<Body>> &bodies, const Rows &viscous,
          const Rows &coulomb, const Vector &smoothing_velocity,
          const std::vector<int> &plant_of_run, bool rk4, bool hold_sign, bool euclidean,
          double h, int substeps, int threads, LogArray log_q, LogArray log_dq,
          LogArray log_tau, bool auto_step, double q_tolerance, double dq_tolerance,
          int max_substeps)
      : rk4_(rk4),
        hold_sign_(hold_sign),
        euclidean_(euclidean),
        h_(h),
        substeps_(substeps),
        threads_(threads),
        logs_(log_q, log_dq, log_tau),
        plant_of_run_(plant_of_run),
        auto_step_(auto_step),
        q_tol_(q_tolerance),
        dq_tol_(dq_tolerance),
        max_substeps_(max_substeps) {
    if (bodies.empty()) throw std::invalid_argument("bodies must hold at least one plant");
    if (auto_step && (!rk4 || !hold_sign))
      throw std::invalid_argument("the automatic step is Runge-Kutta with the sign held");
    if (auto_step && !(q_tolerance > 0.0 && dq_tolerance > 0.0 && max_substeps >= 1))
      throw std::invalid_argument("the automatic step needs tolerances > 0, max_substeps >= 1");
    if (threads < 1) throw std::invalid_argument("threads must be >= 1");
    if (substeps < 1) throw std::invalid_argument("substeps must be >= 1");
    const auto count = static_cast<Eigen::Index>(bodies.size());
    check_size("viscous rows", viscous.rows(), count);
    check_size("coulomb rows", coulomb.rows(), count);
    check_size("smoothing_velocity", smoothing_velocity.size(), count);
    const Body &first = *bodies.front();
    for (Eigen::Index p = 0; p < count; ++p) {
      const auto &body = bodies[static_cast<std::size_t>(p)];
      if (!body || !body->same_joints(first))
        throw std::invalid_argument("every plant of a batch must have the same joints");
      check_size("viscous columns", viscous.cols(), first.nv());
      check_size("coulomb columns", coulomb.cols(), first.nv());
      plants_.push_back(
          {body, viscous.row(p).transpose(), coulomb.row(p).transpose(), smoothing_velocity[p]});
    }
    check_size("plant_of_run", static_cast<Eigen::Index>(plant_of_run.size()), logs_.runs);
    for (int p : plant_of_run)
      if (p < 0 || p >= count)
        throw std::invalid_argument("plant_of_run entries must lie in [0, " +
                                    std::to_string(count) + ")");
    check_size("log_q columns", logs_.q.shape(2), first.nq());
    check_size("log_dq columns", logs_.dq.shape(2), first.nv());
    check_size("log_tau columns", logs_.tau.shape(2), first.nv());
    spaces_.reserve(static_cast<std::size_t>(threads));
    for (int i = 0; i < threads; ++i) spaces_.emplace_back(plants_);
    period_ = h * substeps;
    floor_ = period_ / std::min(max_substeps, dp::CROSSING_DIVISIONS);
    records_.assign(static_cast<std::size_t>(logs_.runs), AutoRecord{});
    for (AutoRecord &r : records_) r.h = period_;
    for (const PlantModel &p : plants_) {
      bool any = false;
      for (Eigen::Index i = 0; i < p.coulomb.size(); ++i) any = any || p.coulomb[i] != 0.0;
      locates_.push_back(p.smoothing <= 0.0 && any);
    }
  }

  int nq() const { return plants_.front().body->nq(); }
  int nv() const { return plants_.front().body->nv(); }
  int threads() const { return threads_; }
  int plants() const { return static_cast<int>(plants_.size()); }
  bool auto_step() const { return auto_step_; }
  Logs &logs() { return logs_; }

  // (periods, min, max, total, limit hits, rejected) of run b's automatic step.
  std::vector<long long> substep_totals(Eigen::Index b) const {
    if (b < 0 || b >= logs_.runs) throw std::invalid_argument("substep_totals: run out of range");
    const AutoRecord &r = records_[static_cast<std::size_t>(b)];
    return std::vector<long long>(r.totals, r.totals + 6);
  }

  // Integrates every run from log row k to row k + 1 (substeps fixed steps
  // under the held torques of row k); returns max |dq| of row k + 1 (NaN if
  // any is NaN). Runs are independent, so any thread count gives the same bits.
  double advance(Eigen::Index k, double t) {
    static_cast<void>(t);  // time enters only through disturbances, kept in Python
    if (k < 0 || k + 1 >= logs_.instants)
      throw std::invalid_argument("advance: k = " + std::to_string(k) + " outside [0, " +
                                  std::to_string(logs_.instants - 1) + ")");
    const Eigen::Index runs = logs_.runs, nq = this->nq(), nv = this->nv();
    const RowsIn Q(logs_.q.data() + k * runs * nq, runs, nq);
    const RowsIn V(logs_.dq.data() + k * runs * nv, runs, nv);
    const RowsIn tau(logs_.tau.data() + k * runs * nv, runs, nv);
    Eigen::Map<Rows> Q_next(logs_.q.mutable_data() + (k + 1) * runs * nq, runs, nq);
    Eigen::Map<Rows> V_next(logs_.dq.mutable_data() + (k + 1) * runs * nv, runs, nv);
    double peak = 0.0;
    bool not_a_number = false;
    {
      py::gil_scoped_release release;
      const auto run = [&](Eigen::Index b, Workspace &w) {
        const auto p = static_cast<std::size_t>(plant_of_run_[static_cast<std::size_t>(b)]);
        w.q = Q.row(b).transpose();
        w.v = V.row(b).transpose();
        if (auto_step_) {
          auto_period(w, p, tau.row(b).data(), records_[static_cast<std::size_t>(b)]);
        } else {
          for (int i = 0; i < substeps_; ++i) {
            w.torque = tau.row(b).transpose();
            step_one(w, plants_[p], w.datas[p]);
          }
        }
        Q_next.row(b) = w.q.transpose();
        V_next.row(b) = w.v.transpose();
      };
      const int threads = usable_threads(static_cast<int>(std::min<Eigen::Index>(threads_, runs)));
      if (threads > 1) {
#ifdef _OPENMP
        if (auto_step_) {
          // runs take their own substeps: hand them out one at a time
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
          for (Eigen::Index b = 0; b < runs; ++b) run(b, spaces_[omp_get_thread_num()]);
        } else {
#pragma omp parallel for num_threads(threads) schedule(static)
          for (Eigen::Index b = 0; b < runs; ++b) run(b, spaces_[omp_get_thread_num()]);
        }
#endif
      } else {
        // no OpenMP construct at all: see usable_threads
        for (Eigen::Index b = 0; b < runs; ++b) run(b, spaces_[0]);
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
  // sgn(dq) (with sgn(0) = 0) or tanh(dq / eps), as JointFriction's.
  static double direction(double smoothing, double dq) {
    if (smoothing <= 0.0) return dq > 0.0 ? 1.0 : (dq < 0.0 ? -1.0 : (dq == 0.0 ? 0.0 : dq));
    return std::tanh(dq / smoothing);
  }

  // Friction-loaded ABA at one stage; w.torque already holds a held Coulomb term.
  void acceleration(Workspace &w, const PlantModel &plant, pinocchio::Data &data,
                    const Vector &q, const Vector &v, Vector &out) const {
    w.applied = w.torque - plant.viscous.cwiseProduct(v);
    if (!hold_sign_)
      for (Eigen::Index i = 0; i < v.size(); ++i)
        w.applied[i] -= plant.coulomb[i] * direction(plant.smoothing, v[i]);
    out = pinocchio::aba(plant.body->model(), data, q, v, w.applied);
  }

  void integrate(const PlantModel &plant, const Vector &q, const Vector &dv,
                 Vector &out) const {
    if (euclidean_)
      out = q + dv;
    else
      out = pinocchio::integrate(plant.body->model(), q, dv);
  }

  // One fixed step of (w.q, w.v) in place, under w.torque.
  void step_one(Workspace &w, const PlantModel &plant, pinocchio::Data &data) const {
    if (hold_sign_)
      for (Eigen::Index i = 0; i < w.v.size(); ++i)
        w.torque[i] = w.torque[i] - plant.coulomb[i] * direction(plant.smoothing, w.v[i]);
    const double h = h_;
    if (!rk4_) {  // semi-implicit Euler
      acceleration(w, plant, data, w.q, w.v, w.a1);
      w.v2 = w.v + h * w.a1;
      integrate(plant, w.q, h * w.v2, w.stage_q);
      w.q.swap(w.stage_q);
      w.v.swap(w.v2);
      return;
    }
    const double half = 0.5 * h, sixth = h / 6.0;
    acceleration(w, plant, data, w.q, w.v, w.a1);
    w.v2 = w.v + half * w.a1;
    integrate(plant, w.q, half * w.v, w.stage_q);
    acceleration(w, plant, data, w.stage_q, w.v2, w.a2);
    w.v3 = w.v + half * w.a2;
    integrate(plant, w.q, half * w.v2, w.stage_q);
    acceleration(w, plant, data, w.stage_q, w.v3, w.a3);
    w.v4 = w.v + h * w.a3;
    integrate(plant, w.q, h * w.v3, w.stage_q);
    acceleration(w, plant, data, w.stage_q, w.v4, w.a4);
    integrate(plant, w.q, sixth * (w.v + 2.0 * (w.v2 + w.v3) + w.v4), w.stage_q);
    w.v = w.v + sixth * (w.a1 + 2.0 * (w.a2 + w.a3) + w.a4);
    w.q.swap(w.stage_q);
  }

  // max |x| over x, NaN if any is NaN (np.max(np.abs(x))).
  static double peak_of(const Vector &x) {
    double top = 0.0;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
      const double a = std::abs(x[i]);
      if (std::isnan(a)) return a;
      if (a > top) top = a;
    }
    return top;
  }

  // auto_step.error_ratio
  double error_ratio(const Workspace &w, double h) const {
    const double worst_q = peak_of(w.e_q) / q_tol_;
    const double worst_v = peak_of(w.e_v) / dq_tol_;
    if (!(std::isfinite(worst_q) && std::isfinite(worst_v)))
      return std::numeric_limits<double>::quiet_NaN();
    const double worst = worst_q >= worst_v ? worst_q : worst_v;
    return worst * period_ / h;
  }

  // auto_step.step_factor
  static double step_factor(double ratio) {
    if (std::isnan(ratio)) return 1.0;
    if (ratio <= 0.0) return dp::GROW;
    const double factor = dp::SAFETY * std::pow(ratio, -0.25);
    return factor > dp::GROW ? dp::GROW : (factor < dp::SHRINK ? dp::SHRINK : factor);
  }

  // auto_step.changed_sign, joint i
  static bool changed_sign(double v1, double held, double coulomb) {
    return coulomb != 0.0 && (held * v1 < 0.0 || (held == 0.0 && v1 != 0.0));
  }

  // auto_step.crossing_time
  static double crossing_time(const Workspace &w, const PlantModel &plant, double h) {
    double first = std::numeric_limits<double>::infinity();
    for (Eigen::Index i = 0; i < w.v.size(); ++i) {
      if (!changed_sign(w.v_new[i], w.held[i], plant.coulomb[i])) continue;
      const double start = w.held[i] * w.v[i], end = w.held[i] * w.v_new[i];
      const double at = w.held[i] == 0.0 ? 0.0 : h * (start / (start - end));
      first = at < first ? at : first;
    }
    return first;
  }

  // One control period of (w.q, w.v) in automatic substeps: auto_step.AutoStep.advance,
  // operation for operation.
  void auto_period(Workspace &w, std::size_t p, const double *tau, AutoRecord &record) const {
    using namespace dp;
    const PlantModel &plant = plants_[p];
    pinocchio::Data &data = w.datas[p];
    const bool locates = locates_[p];
    const double T = period_;
    const Eigen::Index nv = w.v.size();
    double done = 0.0;
    long long taken = 0, rejected = 0;
    bool hit = false;
    for (Eigen::Index i = 0; i < nv; ++i) {
      w.held[i] = direction(plant.smoothing, w.v[i]);
      w.torque[i] = tau[i] - plant.coulomb[i] * w.held[i];
    }
    acceleration(w, plant, data, w.q, w.v, w.a1);
    double h = record.h;
    while (true) {
      const double remaining = T - done;
      const double least = remaining / static_cast<double>(max_substeps_ - taken);
      const bool forced = h < least;
      if (forced) h = least;
      const double wanted = h;
      const bool last = h >= LAND * remaining;
      if (last) h = remaining;
      w.v2 = w.v + h * (A21 * w.a1);
      integrate(plant, w.q, h * (A21 * w.v), w.stage_q);
      acceleration(w, plant, data, w.stage_q, w.v2, w.a2);
      w.v3 = w.v + h * (A31 * w.a1 + A32 * w.a2);
      integrate(plant, w.q, h * (A31 * w.v + A32 * w.v2), w.stage_q);
      acceleration(w, plant, data, w.stage_q, w.v3, w.a3);
      w.v4 = w.v + h * (A41 * w.a1 + A42 * w.a2 + A43 * w.a3);
      integrate(plant, w.q, h * (A41 * w.v + A42 * w.v2 + A43 * w.v3), w.stage_q);
      acceleration(w, plant, data, w.stage_q, w.v4, w.a4);
      w.v5 = w.v + h * (A51 * w.a1 + A52 * w.a2 + A53 * w.a3 + A54 * w.a4);
      integrate(plant, w.q, h * (A51 * w.v + A52 * w.v2 + A53 * w.v3 + A54 * w.v4), w.stage_q);
      acceleration(w, plant, data, w.stage_q, w.v5, w.a5);
      w.v6 = w.v + h * (A61 * w.a1 + A62 * w.a2 + A63 * w.a3 + A64 * w.a4 + A65 * w.a5);
      integrate(plant, w.q,
                h * (A61 * w.v + A62 * w.v2 + A63 * w.v3 + A64 * w.v4 + A65 * w.v5),
                w.stage_q);
      acceleration(w, plant, data, w.stage_q, w.v6, w.a6);
      w.v_new = w.v + h * (B1 * w.a1 + B3 * w.a3 + B4 * w.a4 + B5 * w.a5 + B6 * w.a6);
      integrate(plant, w.q, h * (B1 * w.v + B3 * w.v3 + B4 * w.v4 + B5 * w.v5 + B6 * w.v6),
                w.q_new);
      acceleration(w, plant, data, w.q_new, w.v_new, w.a7);
      w.e_q = h * (E1 * w.v + E3 * w.v3 + E4 * w.v4 + E5 * w.v5 + E6 * w.v6 + E7 * w.v_new);
      w.e_v = h * (E1 * w.a1 + E3 * w.a3 + E4 * w.a4 + E5 * w.a5 + E6 * w.a6 + E7 * w.a7);
      const double ratio = error_ratio(w, h);
      const double factor = step_factor(ratio);
      if (!forced && ratio > 1.0) {
        ++rejected;
        h = h * std::min(1.0, factor);
        continue;
      }
      if (locates && !forced && h > floor_) {
        const double crossing = crossing_time(w, plant, h);
        if (crossing < h) {
          ++rejected;
          h = std::max(floor_, std::min(h * std::min(1.0, factor), APPROACH * crossing));
          continue;
        }
      }
      ++taken;
      hit = hit || forced;
      double proposal = std::min(T, h * factor);
      if (locates) {
        bool changed = false;
        for (Eigen::Index i = 0; i < nv; ++i)
          changed = changed || changed_sign(w.v_new[i], w.held[i], plant.coulomb[i]);
        if (changed) proposal = std::min(proposal, floor_);
      }
      w.q.swap(w.q_new);
      w.v.swap(w.v_new);
      if (last) {
        record.h = wanted > h ? std::max(wanted, proposal) : proposal;
        break;
      }
      done = done + h;
      h = proposal;
      bool same = true;
      for (Eigen::Index i = 0; i < nv; ++i) {
        w.held[i] = direction(plant.smoothing, w.v[i]);
        w.e_q[i] = tau[i] - plant.coulomb[i] * w.held[i];  // scratch: the next torque
        same = same && w.e_q[i] == w.torque[i];
      }
      if (same) {
        w.a1.swap(w.a7);  // FSAL: the last stage is the next substep's first
      } else {
        w.torque = w.e_q;
        acceleration(w, plant, data, w.q, w.v, w.a1);
      }
    }
    long long *totals = record.totals;
    totals[1] = totals[0] == 0 ? taken : std::min(totals[1], taken);
    totals[2] = std::max(totals[2], taken);
    totals[0] += 1;
    totals[3] += taken;
    totals[4] += hit ? 1 : 0;
    totals[5] += rejected;
  }

  bool rk4_, hold_sign_, euclidean_;
  double h_;
  int substeps_, threads_;
  Logs logs_;
  std::vector<int> plant_of_run_;
  bool auto_step_;
  double q_tol_, dq_tol_;
  int max_substeps_;
  double period_ = 0.0, floor_ = 0.0;
  std::vector<bool> locates_;
  std::vector<AutoRecord> records_;
  std::vector<PlantModel> plants_;
  std::vector<Workspace> spaces_;
};


// --- the closed loop of the built-in laws, compiled ------------------------
//
// robust_ctrl.simulation's per-period work for batches of built-in laws
// (robust_ctrl.controllers.*Batch): the same arithmetic, operation by
// operation, as the numpy of each LawBatch.compute / advance, so that a run
// is the Python loop's to the last bit (a test holds them together). The
// Python loop still owns every exception: run() returns at the first event
// (a non-finite torque, a state past the divergence limit, the last
// instant) and the Python loop takes that row from there.

enum class Kind { PD, PID, PDSMC, ADAPTIVE, SMC, CT };
enum class Event { CHUNK = 0, TORQUE = 1, DIVERGED = 2, DONE = 3 };

double sign_of(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x)); }
// np.minimum(np.maximum(x, -1), 1): NaN stays NaN
double unit_clip(double x) {
  const double low = (x < -1.0) ? -1.0 : x;
  return (1.0 < low) ? 1.0 : low;
}

// One group's laws: per-run gains (B, nv), state (B, nv) written in place.
class Law {
 public:
  Law(const std::string &kind, const std::string &switching, const std::vector<int> &runs,
      const std::vector<int> &slots, const py::dict &gains, py::object state,
      py::object state_log, py::object nominal, bool additive, bool compensate)
      : runs_(runs), slots_(slots), additive_(additive), compensate_(compensate) {
    static const std::map<std::string, Kind> kinds = {
        {"pd", Kind::PD},         {"pid", Kind::PID}, {"pd_smc", Kind::PDSMC},
        {"adaptive", Kind::ADAPTIVE}, {"smc", Kind::SMC}, {"computed_torque", Kind::CT}};
    const auto found = kinds.find(kind);
    if (found == kinds.end()) throw std::invalid_argument("unknown native law " + kind);
    kind_ = found->second;
    if (switching != "sign" && switching != "sat" && !switching.empty())
      throw std::invalid_argument("native laws switch by sign or sat, not " + switching);
    sat_ = switching == "sat";
    if (slots.size() != runs.size())
      throw std::invalid_argument("slots must have one entry per run");
    const auto count = static_cast<Eigen::Index>(runs.size());
    for (const auto &item : gains) {
      const std::string name = item.first.cast<std::string>();
      const Rows values = item.second.cast<Rows>();
      if (values.rows() != count) throw std::invalid_argument("gain " + name + " must have one row per run");
      if (nv_ < 0) nv_ = values.cols();
      check_size(("gain " + name + " columns").c_str(), values.cols(), nv_);
      gains_[name] = values;
    }
    for (const char *name : required()) {
      if (gains_.find(name) == gains_.end())
        throw std::invalid_argument(kind + " needs the gain " + name);
    }
    const bool stateful = kind_ == Kind::PID || kind_ == Kind::ADAPTIVE;
    if (stateful != !state.is_none())
      throw std::invalid_argument(kind + (stateful ? " needs" : " has no") + " state");
    if (stateful) {
      // written in place: a converted copy would leave the controllers' views behind
      if (!py::isinstance<LogArray>(state) || !py::isinstance<LogArray>(state_log))
        throw std::invalid_argument("state and state_log must be C-contiguous float64 arrays");
      state_ = state.cast<LogArray>();
      log_ = state_log.cast<LogArray>();
      state_.mutable_data();
      log_.mutable_data();
      if (state_.ndim() != 2 || state_.shape(0) != count || state_.shape(1) != nv_)
        throw std::invalid_argument("state must be (B, nv), one row per run");
      if (log_.ndim() != 3 || log_.shape(2) != nv_)
        throw std::invalid_argument("state_log must be (C + 1, B0, nv)");
      for (int slot : slots)
        if (slot < 0 || slot >= log_.shape(1))
          throw std::invalid_argument("slots must lie in [0, B0)");
    }
    if (!nominal.is_none()) nominal_ = nominal.cast<std::shared_ptr<Body>>();
    if ((kind_ == Kind::SMC || kind_ == Kind::CT) && !nominal_)
      throw std::invalid_argument("model-based laws need their nominal Body");
    if (nominal_) check_size("nominal nv", nominal_->nv(), nv_);
  }

  // Checked against the batch it is to run in (sizes, rows of its logs).
  void check(const Stepper &stepper, Eigen::Index runs, Eigen::Index instants) const {
    check_size("law nv", nv_, stepper.nv());
    if (nominal_) check_size("nominal nq", nominal_->nq(), stepper.nq());
    for (int b : runs_)
      if (b < 0 || b >= runs) throw std::invalid_argument("law runs must lie in [0, B)");
    if (state_.size()) check_size("state_log rows", log_.shape(0), instants);
  }

  // Torques of this group's active runs at chunk row j, their states logged
  // and (unless last) advanced by dt.
  void control(Eigen::Index j, const double *q_d, const double *dq_d, const double *ddq_d,
               const RowsIn &Q, const RowsIn &V, Eigen::Map<Rows> &tau, double dt, bool last) {
    const Eigen::Index nv = tau.cols();
    for (std::size_t i = 0; i < runs_.size(); ++i) {
      const Eigen::Index b = runs_[i];
      const auto r = static_cast<Eigen::Index>(i);
      e_.resize(nv);
      de_.resize(nv);
      for (Eigen::Index n = 0; n < nv; ++n) {
        e_[n] = q_d[n] - Q(b, n);
        de_[n] = dq_d[n] - V(b, n);
      }
      torque(r, b, ddq_d, Q, V, tau);
      if (state_.size()) {
        double *row = state_.mutable_data() + r * nv;
        double *logged = log_.mutable_data() + (j * log_.shape(1) + slots_[i]) * nv;
        std::copy(row, row + nv, logged);
        if (!last) advance(r, row, dt);
      }
    }
  }

 private:
  const double *gain(const char *name, Eigen::Index r) const {
    return gains_.at(name).row(r).data();
  }

  double switched(double S, double phi) const { return sat_ ? unit_clip(S / phi) : sign_of(S); }

  void torque(Eigen::Index r, Eigen::Index b, const double *ddq_d, const RowsIn &Q,
              const RowsIn &V, Eigen::Map<Rows> &tau) {
    const Eigen::Index nv = tau.cols();
    double *out = tau.row(b).data();
    switch (kind_) {
      case Kind::PD: {
        const double *kp = gain("kp", r), *kd = gain("kd", r);
        for (Eigen::Index n = 0; n < nv; ++n) out[n] = kp[n] * e_[n] + kd[n] * de_[n];
        return;
      }
      case Kind::PID: {
        const double *kp = gain("kp", r), *kd = gain("kd", r), *ki = gain("ki", r);
        const double *I = state_.data() + r * nv;
        for (Eigen::Index n = 0; n < nv; ++n)
          out[n] = kp[n] * e_[n] + ki[n] * I[n] + kd[n] * de_[n];
        return;
      }
      case Kind::PDSMC: {
        const double *kp = gain("kp", r), *kd = gain("kd", r), *k = gain("k", r);
        const double *phi = gain("phi", r), *gamma = gain("gamma", r);
        for (Eigen::Index n = 0; n < nv; ++n) {
          const double S = gamma[n] * e_[n] + de_[n];
          out[n] = kp[n] * e_[n] + kd[n] * de_[n] + k[n] * switched(S, phi[n]);  // eq. (26)
        }
        return;
      }
      case Kind::ADAPTIVE: {
        const double *kp = gain("kp", r), *kd = gain("kd", r), *phi = gain("phi", r);
        const double *gamma = gain("gamma", r);
        const double *rho = state_.data() + r * nv;
        for (Eigen::Index n = 0; n < nv; ++n) {
          const double pd = kp[n] * e_[n] + kd[n] * de_[n];
          out[n] = additive_ ? pd + rho[n]  // eq. (42)
                             : pd + rho[n] * unit_clip((gamma[n] * e_[n] + de_[n]) / phi[n]);
        }
        return;
      }
      case Kind::SMC:
      case Kind::CT: {
        a_.resize(nv);
        const bool smc = kind_ == Kind::SMC;
        const double *kp = smc ? nullptr : gain("kp", r);
        const double *kd = smc ? nullptr : gain("kd", r);
        const double *gamma = smc ? gain("gamma", r) : nullptr;
        for (Eigen::Index n = 0; n < nv; ++n)
          a_[n] = smc ? ddq_d[n] + gamma[n] * de_[n] : ddq_d[n] + kd[n] * de_[n] + kp[n] * e_[n];
        q_ = Q.row(b).transpose();
        v_ = V.row(b).transpose();
        const Vector u = pinocchio::rnea(nominal_->model(), nominal_data(), q_, v_, a_);
        const double *viscous = (smc && !compensate_) ? nullptr : gain("viscous", r);
        const double *coulomb = viscous ? gain("coulomb", r) : nullptr;
        for (Eigen::Index n = 0; n < nv; ++n) {
          double value = u[n];
          if (viscous) value = value + (viscous[n] * v_[n] + coulomb[n] * sign_of(v_[n]));  // eq. (23)
          if (smc) {
            const double S = gamma[n] * e_[n] + de_[n];
            value = value + gain("k", r)[n] * switched(S, gain("phi", r)[n]);
          }
          out[n] = value;
        }
        return;
      }
    }
  }

  void advance(Eigen::Index r, double *state, double dt) {
    const Eigen::Index nv = e_.size();
    if (kind_ == Kind::PID) {
      for (Eigen::Index n = 0; n < nv; ++n) state[n] = state[n] + e_[n] * dt;
      return;
    }
    if (kind_ != Kind::ADAPTIVE) return;
    const double *L = gain("L", r), *gamma = gain("gamma", r);
    const auto bound = gains_.find("rho_max");
    const double *top = bound == gains_.end() ? nullptr : bound->second.row(r).data();
    for (Eigen::Index n = 0; n < nv; ++n) {
      const double S = gamma[n] * e_[n] + de_[n];
      state[n] = state[n] + dt * L[n] * (additive_ ? S : std::abs(S));  // eq. (44-45)
      if (top) {
        const double low = (state[n] < -top[n]) ? -top[n] : state[n];
        state[n] = (top[n] < low) ? top[n] : low;
      }
    }
  }

  pinocchio::Data &nominal_data() {
    if (!data_) data_ = std::make_unique<pinocchio::Data>(nominal_->model());
    return *data_;
  }

  std::vector<const char *> required() const {
    switch (kind_) {
      case Kind::PD: return {"kp", "kd"};
      case Kind::PID: return {"kp", "kd", "ki"};
      case Kind::PDSMC: return {"kp", "kd", "k", "phi", "gamma"};
      case Kind::ADAPTIVE: return {"kp", "kd", "L", "phi", "gamma"};
      case Kind::SMC:
        if (compensate_) return {"gamma", "k", "phi", "viscous", "coulomb"};
        return {"gamma", "k", "phi"};
      case Kind::CT: return {"kp", "kd", "viscous", "coulomb"};
    }
    return {};
  }

  Kind kind_;
  Eigen::Index nv_ = -1;
  bool sat_ = false;
  std::vector<int> runs_, slots_;
  bool additive_, compensate_;
  std::map<std::string, Rows> gains_;
  LogArray state_, log_;
  std::shared_ptr<Body> nominal_;
  std::unique_ptr<pinocchio::Data> data_;
  Vector e_, de_, a_, q_, v_;
};

class ControlLoop {
 public:
  ControlLoop(Stepper &stepper, std::vector<std::shared_ptr<Law>> laws, py::object limits,
              double speed, double period, Eigen::Index instants)
      : stepper_(stepper), laws_(std::move(laws)), speed_(speed), period_(period), n_(instants) {
    for (const auto &law : laws_) {
      if (!law) throw std::invalid_argument("laws must not hold None");
      law->check(stepper, stepper.logs().runs, stepper.logs().instants);
    }
    if (!limits.is_none()) {
      limits_ = limits.cast<Rows>();
      limited_ = true;
      check_size("limits rows", limits_.rows(), stepper.logs().runs);
      check_size("limits columns", limits_.cols(), stepper.nv());
    }
  }

  // Walks chunk rows j0 .. j1 - 1 (control instants base + j) until an
  // event; returns (row, event, peak): CHUNK (row j1 reached), TORQUE (row
  // j's torques computed, a non-finite one among them, not yet clipped),
  // DIVERGED (row j stepped, peak > speed or NaN) or DONE (the last
  // instant's torques computed and clipped).
  std::tuple<Eigen::Index, int, double> run(Eigen::Index j0, Eigen::Index j1, Eigen::Index base,
                                            const Eigen::Ref<const Rows> &q_ref,
                                            const Eigen::Ref<const Rows> &dq_ref,
                                            const Eigen::Ref<const Rows> &ddq_ref) {
    Logs &logs = stepper_.logs();
    const Eigen::Index runs = logs.runs, nq = stepper_.nq(), nv = stepper_.nv();
    if (j0 < 0 || j1 < j0 || j1 >= logs.instants)
      throw std::invalid_argument("run: rows [j0, j1) must lie in [0, T - 1)");
    for (const auto *ref : {&q_ref, &dq_ref, &ddq_ref})
      if (ref->rows() < j1) throw std::invalid_argument("run: the reference rows end before j1");
    check_size("q_ref columns", q_ref.cols(), nq);
    check_size("dq_ref columns", dq_ref.cols(), nv);
    check_size("ddq_ref columns", ddq_ref.cols(), nv);
    for (Eigen::Index j = j0; j < j1; ++j) {
      const Eigen::Index k = base + j;
      const bool last = k >= n_;
      const RowsIn Q(logs.q.data() + j * runs * nq, runs, nq);
      const RowsIn V(logs.dq.data() + j * runs * nv, runs, nv);
      Eigen::Map<Rows> tau(logs.tau.mutable_data() + j * runs * nv, runs, nv);
      for (auto &law : laws_)
        law->control(j, q_ref.row(j).data(), dq_ref.row(j).data(), ddq_ref.row(j).data(), Q, V,
                     tau, period_, last);
      if (limited_ || last) {
        if (!tau.allFinite()) return {j, static_cast<int>(Event::TORQUE), 0.0};
        if (limited_)
          for (Eigen::Index b = 0; b < runs; ++b)
            for (Eigen::Index n = 0; n < nv; ++n) {
              const double top = limits_(b, n), x = tau(b, n);
              const double low = (x < -top) ? -top : x;
              tau(b, n) = (top < low) ? top : low;
            }
      }
      if (last) return {j, static_cast<int>(Event::DONE), 0.0};
      const double peak = stepper_.advance(j, static_cast<double>(k) * period_);
      if (!(peak <= speed_)) return {j, static_cast<int>(Event::DIVERGED), peak};
    }
    return {j1, static_cast<int>(Event::CHUNK), 0.0};
  }

 private:
  Stepper &stepper_;
  std::vector<std::shared_ptr<Law>> laws_;
  Rows limits_;
  bool limited_ = false;
  double speed_, period_;
  Eigen::Index n_;
};

}  // namespace

PYBIND11_MODULE(_stepper, m) {
  m.doc() = "Compiled fixed-step physics for robust_ctrl.physics (see NativePhysics).";
  pthread_atfork(nullptr, nullptr, after_fork_in_child);
  std::vector<std::string> joint_types;
  for (const auto &entry : joint_factories()) joint_types.push_back(entry.first);
  m.attr("JOINT_TYPES") = joint_types;
  py::class_<Body, std::shared_ptr<Body>>(m, "Body")
      .def(py::init<const std::vector<std::string> &, const std::vector<int> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &,
                    const std::vector<Vector3> &, const std::vector<double> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &, const Vector3 &,
                    const Vector3 &, const Vector &>(),
           py::arg("kinds"), py::arg("parents"), py::arg("axes"), py::arg("rotations"),
           py::arg("translations"), py::arg("masses"), py::arg("levers"), py::arg("inertias"),
           py::arg("gravity_linear"), py::arg("gravity_angular"), py::arg("armature"))
      .def_property_readonly("nq", &Body::nq)
      .def_property_readonly("nv", &Body::nv)
      .def("aba", &Body::aba, py::arg("q"), py::arg("v"), py::arg("tau"))
      .def("rnea", &Body::rnea, py::arg("Q"), py::arg("V"), py::arg("A"));
  py::class_<Stepper>(m, "Stepper")
      .def(py::init<const std::vector<std::shared_ptr<Body>> &, const Rows &, const Rows &,
                    const Vector &, const std::vector<int> &, bool, bool, bool, double, int, int,
                    LogArray, LogArray, LogArray, bool, double, double, int>(),
           py::arg("bodies"), py::arg("viscous"), py::arg("coulomb"),
           py::arg("smoothing_velocity"), py::arg("plant_of_run"), py::arg("rk4"),
           py::arg("hold_sign"), py::arg("euclidean"), py::arg("step"), py::arg("substeps"),
           py::arg("threads"), py::arg("log_q").noconvert(), py::arg("log_dq").noconvert(),
           py::arg("log_tau").noconvert(), py::arg("auto_step") = false,
           py::arg("q_tolerance") = 1.0, py::arg("dq_tolerance") = 1.0,
           py::arg("max_substeps") = 1)
      .def_property_readonly("nq", &Stepper::nq)
      .def_property_readonly("auto_step", &Stepper::auto_step)
      .def("substep_totals", &Stepper::substep_totals, py::arg("run"))
      .def_property_readonly("nv", &Stepper::nv)
      .def_property_readonly("threads", &Stepper::threads)
      .def_property_readonly("plants", &Stepper::plants)
      .def("advance", &Stepper::advance, py::arg("k"), py::arg("t"));
  py::class_<Law, std::shared_ptr<Law>>(m, "Law")
      .def(py::init<const std::string &, const std::string &, const std::vector<int> &,
                    const std::vector<int> &, const py::dict &, py::object, py::object,
                    py::object, bool, bool>(),
           py::arg("kind"), py::arg("switching"), py::arg("runs"), py::arg("slots"),
           py::arg("gains"), py::arg("state"), py::arg("state_log"), py::arg("nominal"),
           py::arg("additive"), py::arg("compensate"));
  py::class_<ControlLoop>(m, "ControlLoop")
      .def(py::init<Stepper &, std::vector<std::shared_ptr<Law>>, py::object, double, double,
                    Eigen::Index>(),
           py::arg("stepper"), py::arg("laws"), py::arg("limits"), py::arg("speed"),
           py::arg("period"), py::arg("instants"), py::keep_alive<1, 2>())
      .def("run", &ControlLoop::run, py::arg("j0"), py::arg("j1"), py::arg("base"),
           py::arg("q_ref"), py::arg("dq_ref"), py::arg("ddq_ref"));
}
