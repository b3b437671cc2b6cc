// Compiled fixed-step physics: robust_ctrl.physics.PythonPhysics's step in
// C++, the same arithmetic in the same order, so that a run stays what the
// Python engine gives to the last bits where both compile ABA alike (a test
// holds them together). One call per control period, substeps included, for
// a batch of runs whose plants may differ (a campaign's draws).
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "body.hpp"
#include "common.hpp"

namespace robust_ctrl_native {

// A process forked after OpenMP started its threads (a campaign's pool
// workers, forked from a parent that stepped a batch on two threads)
// inherits a thread pool whose threads did not survive the fork: GNU
// libgomp then hangs in the first parallel region. The child steps on one
// thread instead, and never enters an OpenMP construct.
inline std::atomic<bool> omp_started{false};
inline std::atomic<bool> omp_inherited{false};
inline void after_fork_in_child() {
  if (omp_started.load()) omp_inherited.store(true);
}

inline int usable_threads(int wanted) {
#ifdef _OPENMP
  if (wanted <= 1 || omp_inherited.load()) return 1;
  omp_started.store(true);
  return wanted;
#else
  static_cast<void>(wanted);
  return 1;
#endif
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
    for (Vector *work : {&v, &torque, &applied, &a1, &a2, &a3, &a4, &v2, &v3, &v4})
      work->resize(model.nv);
  }
  std::vector<pinocchio::Data> datas;
  Vector q, stage_q, v, torque, applied, a1, a2, a3, a4, v2, v3, v4;
};

class Stepper {
 public:
  Stepper(const std::vector<std::shared_ptr<Body>> &bodies, const Rows &viscous,
          const Rows &coulomb, const Vector &smoothing_velocity,
          const std::vector<int> &plant_of_run, bool rk4, bool hold_sign, bool euclidean,
          double h, int substeps, int threads, LogArray log_q, LogArray log_dq,
          LogArray log_tau)
      : rk4_(rk4),
        hold_sign_(hold_sign),
        euclidean_(euclidean),
        h_(h),
        substeps_(substeps),
        threads_(threads),
        logs_(log_q, log_dq, log_tau),
        plant_of_run_(plant_of_run) {
    if (bodies.empty()) throw std::invalid_argument("bodies must hold at least one plant");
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
  }

  int nq() const { return plants_.front().body->nq(); }
  int nv() const { return plants_.front().body->nv(); }
  int threads() const { return threads_; }
  int plants() const { return static_cast<int>(plants_.size()); }
  Logs &logs() { return logs_; }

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
        for (int i = 0; i < substeps_; ++i) {
          w.torque = tau.row(b).transpose();
          step_one(w, plants_[p], w.datas[p]);
        }
        Q_next.row(b) = w.q.transpose();
        V_next.row(b) = w.v.transpose();
      };
      const int threads = usable_threads(static_cast<int>(std::min<Eigen::Index>(threads_, runs)));
      if (threads > 1) {
#ifdef _OPENMP
#pragma omp parallel for num_threads(threads) schedule(static)
        for (Eigen::Index b = 0; b < runs; ++b) run(b, spaces_[omp_get_thread_num()]);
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
  // Friction-loaded ABA at one stage; w.torque already holds a held Coulomb term.
  void acceleration(Workspace &w, const PlantModel &plant, pinocchio::Data &data,
                    const Vector &q, const Vector &v, Vector &out) const {
    w.applied = w.torque - plant.viscous.cwiseProduct(v);
    if (!hold_sign_)
      for (Eigen::Index i = 0; i < v.size(); ++i)
        w.applied[i] -= plant.coulomb[i] * coulomb_direction(plant.smoothing, v[i]);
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
        w.torque[i] = w.torque[i] - plant.coulomb[i] * coulomb_direction(plant.smoothing, w.v[i]);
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

  bool rk4_, hold_sign_, euclidean_;
  double h_;
  int substeps_, threads_;
  Logs logs_;
  std::vector<int> plant_of_run_;
  std::vector<PlantModel> plants_;
  std::vector<Workspace> spaces_;
};

}  // namespace robust_ctrl_native
