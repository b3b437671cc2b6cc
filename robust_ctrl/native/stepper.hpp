// Compiled physics: robust_ctrl.engine.physics.PythonPhysics's fixed step and
// robust_ctrl.engine.auto_step's automatic one in C++, the same arithmetic in
// the same order, so that a run stays what the Python engine gives to the
// last bits where both compile ABA alike (a test holds them together). One
// call per control period, substeps included, for a batch of runs whose
// plants may differ (a campaign's draws). Defined in stepper.cpp.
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
#include "motor.hpp"
#include "pybind.hpp"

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
// in place: row k + 1 of q and dq is what advance(k) integrates to; row k of
// tau_applied (a motor's mean applied torque, when given) too.
struct Logs {
  Logs(LogArray q_, LogArray dq_, LogArray tau_, py::object applied_)
      : q(q_), dq(dq_), tau(tau_) {
    const std::initializer_list<const py::array *> arrays = {&q, &dq, &tau};
    for (const py::array *a : arrays)
      if (a->ndim() != 3) throw std::invalid_argument("logs must be (T, B, n) arrays");
    instants = q.shape(0);
    runs = q.shape(1);
    if (dq.shape(0) != instants || tau.shape(0) != instants || dq.shape(1) != runs ||
        tau.shape(1) != runs)
      throw std::invalid_argument("logs q, dq and tau must have the same (T, B)");
    q_data = q.mutable_data();  // raises unless writeable
    dq_data = dq.mutable_data();
    tau_data = tau.data();
    if (!applied_.is_none()) {
      if (!py::isinstance<LogArray>(applied_))
        throw std::invalid_argument("log_tau_applied must be a C-contiguous float64 array");
      applied = applied_.cast<LogArray>();
      if (applied.ndim() != 3 || applied.shape(0) != instants || applied.shape(1) != runs ||
          applied.shape(2) != tau.shape(2))
        throw std::invalid_argument("log_tau_applied must have the shape of log_tau");
      applied_data = applied.mutable_data();
    }
  }
  LogArray q, dq, tau, applied;  // references held: the buffers outlive the stepper's use
  // their data, for use without the GIL
  double *q_data = nullptr, *dq_data = nullptr, *applied_data = nullptr;
  const double *tau_data = nullptr;
  Eigen::Index instants = 0, runs = 0;
};

// One run's plant: its body, its friction and its motor (null: ideal).
struct PlantModel {
  std::shared_ptr<Body> body;
  Vector viscous, coulomb;
  double smoothing = 0.0;  // 0: sgn; else the tanh velocity scale
  std::shared_ptr<Motor> motor;  // none: the paper's motor
  // static friction Fs (>= coulomb) and Stribeck velocity vs (0: none);
  // the joints with a Stribeck curve (vs > 0, Fs > coulomb), ascending
  Vector static_friction, stribeck;
  std::vector<int> stribeck_joints;
  // (Fs - coulomb) exp(-(dq / vs)^2) of joint i: JointFriction.stribeck_excess
  double stribeck_excess(int i, double dq) const {
    const double ratio = dq / stribeck[i];
    const double gap = static_friction[i] - coulomb[i];
    return gap * std::exp(-(ratio * ratio));
  }
};

// The friction state and scratch of the automatic step's events
// (robust_ctrl.engine.friction_events), one per workspace.
struct EventSpace {
  explicit EventSpace(Eigen::Index nv);
  std::vector<int> stuck, released, reversing, breaking;
  std::vector<double> needed, need1, need7, block, rhs;
  Vector stage_torque, pushed, a0, tangent, dense_q, dense_v, offset;
  Rows columns;  // (nv, nv): Minv's columns of the stuck joints
  // the continuous extension's coefficients (ydiff, bspl, r4, r5) of v and q
  Vector cv[4], cq[4];
  Vector q_pin;  // a configuration on the dense output
  Rows lag_at;   // a motor's lag factor at a point of the dense output (2, nv)
};

// What one thread needs to step one run: a BodyData per plant and the stages.
struct Workspace {
  explicit Workspace(const std::vector<PlantModel> &plants);
  std::vector<BodyData> datas;
  Vector q, stage_q, v, torque, applied, a1, a2, a3, a4, v2, v3, v4;
  // the automatic step's further stages (robust_ctrl.engine.auto_step)
  Vector q_new, a5, a6, a7, v5, v6, v_new, held, e_q, e_v;
  EventSpace events;
  // a motor's: each piece's u, the lag's gap, the torque at a step's middle
  // and end, the lag's integral, the stage torques t2 .. t6 and factors
  Rows inputs, factors;
  Vector gap, middle, end, lagsum, mean;
  Vector stage_torque[5];
  // ABA calls made on this workspace (Stepper::step_run gives each run its share)
  long long aba_calls = 0;
};

// One run's record carried from period to period: the automatic step's next
// trial step and (periods, min, max, total, limit hits, rejected) substeps,
// the state of its motor (if its plant has one) and, at any step, the ABA
// calls its physics made (rejected substeps included).
struct AutoRecord {
  double h = 0.0;
  long long totals[6] = {0, 0, 0, 0, 0, 0};
  MotorRun motor;
  long long aba_calls = 0;
};

class Stepper {
 public:
  Stepper(const std::vector<std::shared_ptr<Body>> &bodies, const Rows &viscous,
          const Rows &coulomb, const Vector &smoothing_velocity,
          const std::vector<int> &plant_of_run, bool rk4, bool hold_sign, bool euclidean,
          double h, int substeps, int threads, LogArray log_q, LogArray log_dq,
          LogArray log_tau, bool auto_step, double q_tolerance, double dq_tolerance,
          int max_substeps, const Rows &static_friction, const Rows &stribeck_velocity,
          const std::vector<std::shared_ptr<Motor>> &motors, py::object log_tau_applied);

  int nq() const { return plants_.front().body->nq(); }
  int nv() const { return plants_.front().body->nv(); }
  int threads() const { return threads_; }
  int plants() const { return static_cast<int>(plants_.size()); }
  bool auto_step() const { return auto_step_; }
  // Whether every joint is Euclidean: q (+) v is q + v and q1 (-) q0 is q1 - q0.
  bool euclidean() const { return euclidean_; }
  // The batch's first plant's body: its joints (the same for every plant) are
  // what the configuration difference needs.
  const Body &body() const { return *plants_.front().body; }
  Logs &logs() { return logs_; }

  // (periods, min, max, total, limit hits, rejected) of run b's automatic step.
  std::vector<long long> substep_totals(Eigen::Index b) const {
    if (b < 0 || b >= logs_.runs) throw std::invalid_argument("substep_totals: run out of range");
    const AutoRecord &r = records_[static_cast<std::size_t>(b)];
    return std::vector<long long>(r.totals, r.totals + 6);
  }

  // ABA calls run b's physics has made (every stage of every substep tried).
  long long aba_calls(Eigen::Index b) const {
    if (b < 0 || b >= logs_.runs) throw std::invalid_argument("aba_calls: run out of range");
    return records_[static_cast<std::size_t>(b)].aba_calls;
  }

  // Integrates every run from log row k to row k + 1 (substeps fixed steps
  // under the held torques of row k); returns max |dq| of row k + 1 (NaN if
  // any is NaN). Runs are independent, so any thread count gives the same bits.
  double advance(Eigen::Index k, double t);

  // Row k's applied torque of every run with a motor, the run's last row:
  // the mean over the period its command would start (motor_tail).
  void finish(Eigen::Index k);

  // advance's work, without its check of k and with the GIL as the caller
  // holds it: the compiled loop, which releases the GIL once for its rows.
  double step_rows(Eigen::Index k);

  // Run b alone from log row k to row k + 1 on workspace w, as advance steps
  // it (no check of k: the caller's); returns max |dq| of its row k + 1 (NaN
  // if any is NaN). Thread-safe for distinct runs on distinct workspaces.
  double advance_run(Eigen::Index b, Eigen::Index k, Workspace &w);

  // The workspace of OpenMP thread i (0 <= i < threads()).
  Workspace &space(int i) { return spaces_[static_cast<std::size_t>(i)]; }

  // Every run's automatic-step record, to put back after a walk ahead that
  // is undone (ControlLoop::walk).
  const std::vector<AutoRecord> &records() const { return records_; }
  void restore(const std::vector<AutoRecord> &records) { records_ = records; }

 private:
  // Friction-loaded ABA at one stage; w.torque already holds a held Coulomb term.
  void acceleration(Workspace &w, const PlantModel &plant, BodyData &data,
                    const Vector &q, const Vector &v, Vector &out) const;

  // q (+) dv into out; dv an Eigen expression, evaluated once, into no temporary.
  template <typename Tangent>
  void integrate(const PlantModel &plant, const Vector &q, const Eigen::MatrixBase<Tangent> &dv,
                 Vector &out) const {
    if (euclidean_) {
      out = q + dv;
      return;
    }
    // one per thread (runs on OpenMP threads share a plant): sized at its first use
    thread_local Vector tangent;
    tangent = dv;
    plant.body->integrate(q, tangent, out);
  }

  // One fixed step h of (w.q, w.v) in place, under w.torque; with `varying`
  // (a motor's lag), w.middle and w.end at RK4's middle and last stages.
  void step_one(Workspace &w, const PlantModel &plant, BodyData &data, double h,
                bool varying = false) const;

  // One period of fixed steps under run b's motor (PythonPhysics._motor_period).
  void motor_period(Workspace &w, const PlantModel &plant, BodyData &data, const double *tau,
                    MotorRun &run, double *applied);

  // Run b from row k to row k + 1 on workspace w (the period's arithmetic).
  void step_run(Eigen::Index b, Eigen::Index k, Workspace &w);

  // max |x| over x, NaN if any is NaN (np.max(np.abs(x))).
  static double peak_of(const Vector &x);

  // auto_step.error_ratio
  double error_ratio(const Workspace &w, double h) const;

  // auto_step.step_factor
  static double step_factor(double ratio);

  // tau less the Coulomb term at w.v (Stribeck excess included), into out:
  // PlantStep.held_torque.
  void held_torque(const PlantModel &plant, const double *tau, const Vector &v,
                   Vector &out) const;

  // One control period of (w.q, w.v) in automatic substeps: auto_step.AutoStep.advance,
  // operation for operation.
  // With a motor, its mean applied torque over the period into `applied`.
  void auto_period(Workspace &w, std::size_t p, const double *tau, AutoRecord &record,
                   double *applied) const;

  // The same under the sign model with friction, events located
  // (AutoStep.event_period; friction_events.cpp).
  // With a motor, its mean applied torque over the period into `applied`.
  void event_period(Workspace &w, std::size_t p, const double *tau, AutoRecord &record,
                    double *applied) const;

  // friction_events: StickSlip.acceleration at (q, v) under w.torque, w.held and
  // w.events.stuck, into out; the needed torques into needed.
  void constrained(Workspace &w, const PlantModel &plant, BodyData &data, const Vector &q,
                   const Vector &v, Vector &out, std::vector<double> &needed) const;

  // StickSlip.settle at (w.q, w.v): w.held, w.events.stuck, w.torque, w.a1, need1.
  void settle(Workspace &w, const PlantModel &plant, BodyData &data, const double *tau) const;

  // One Dormand-Prince trial of (w.q, w.v) over h under the constrained
  // model: auto_step.dormand_prince (w.q_new, w.v_new, stages, e_q, e_v;
  // the last stage's needed torques into need7). `lagged`: stages 2 .. 7
  // under w.stage_torque (a motor's lag), else all under w.torque.
  void event_trial(Workspace &w, const PlantModel &plant, BodyData &data, double h,
                   bool lagged) const;

  // AutoStep.first_event: theta in (0, 1], and the joint and kind. `lag`: a
  // lagged motor, whose applied torque at each point of the dense output
  // (piece `piece`'s input, gap w.gap) the breakaway test takes.
  double first_event(Workspace &w, const PlantModel &plant, BodyData &data, double s,
                     double h, int &joint, int &kind, const Motor *lag,
                     Eigen::Index piece) const;

  // AutoStep.event_rate of the trial in w
  double event_rate(const Workspace &w) const;

  // AutoStep.count
  static void count(AutoRecord &record, long long taken, bool hit, long long rejected);

  bool rk4_, hold_sign_, euclidean_;
  double h_;
  int substeps_, threads_;
  Logs logs_;
  std::vector<int> plant_of_run_;
  bool auto_step_;
  double q_tol_, dq_tol_;
  int max_substeps_;
  double period_ = 0.0;
  std::vector<bool> locates_;
  std::vector<AutoRecord> records_;
  std::vector<PlantModel> plants_;
  std::vector<Workspace> spaces_;
};

}  // namespace robust_ctrl_native
