// The closed loop compiled: robust_ctrl.closed_loop.batch's per-period work for
// a batch on the native engine. Every law group computes its runs' torques
// (a compiled twin, law.hpp; or, for a law without one, a Python callback
// for its runs only), the effort limits clip them, the Stepper advances
// every run one period. Sensed or delayed runs see what a Python callback
// measured for the row (the sensors' noise stays numpy's, from each run's
// own stream). The Python loop still owns every exception: run() returns at
// the first event (a non-finite torque, a run stopped by a Python law, a
// state past the divergence limit, the last instant) and the Python loop
// takes that row from there. Defined in loop.cpp.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include "common.hpp"
#include "law.hpp"
#include "pybind.hpp"
#include "stepper.hpp"

namespace robust_ctrl_native {

enum class Event { CHUNK = 0, TORQUE = 1, DIVERGED = 2, DONE = 3 };

// Rows a batch's threads walk its runs through between two meetings
// (ControlLoop::walk; an event undoes at most one slice), and rows a thread
// walks a run through before it takes the least advanced free run again.
constexpr Eigen::Index WALK_SLICE = 1024, WALK_UNIT = 32;

// One control instant of the batch, as the groups see it.
struct Row {
  Eigen::Index j;                        // chunk row
  double t;                              // its time, s
  const double *q_d, *dq_d, *ddq_d;      // reference (nq,), (nv,), (nv,)
  const RowsIn &Q, &V;                   // measured states (B, nq), (B, nv)
  const RowsIn &E, &DE;                  // their errors q_d (-) q, dq_d - dq, (B, nv)
  Eigen::Map<Rows> &tau;                 // torques (B, nv), written
  double dt;                             // control period, s
  bool last;                             // the run's last instant: no advance
};

// The runs of one law in a batch, and how they compute.
class Group {
 public:
  virtual ~Group() = default;
  // Checked against the batch it is to run in (sizes, rows of its logs).
  virtual void check(const Stepper &stepper, Eigen::Index runs, Eigen::Index instants) const = 0;
  // Torques of this group's runs at `row`, their states logged and (unless
  // last) advanced by dt. True when the Python loop must take the rest of
  // the row (a Python law stopped a run: the batch's groups change). A
  // LawGroup's runs without the GIL (ControlLoop::run counts its rows).
  virtual bool control(const Row &row) = 0;
};

// The runs whose laws have no compiled twin: a Python callable computes
// their torques (and advances their states) at chunk row j, writing them
// into the logs itself; it returns True when it stopped a run.
class CallbackGroup : public Group {
 public:
  explicit CallbackGroup(py::function compute) : compute_(std::move(compute)) {}

  void check(const Stepper &, Eigen::Index, Eigen::Index) const override {}

  bool control(const Row &row) override { return compute_(row.j).cast<bool>(); }

 private:
  py::function compute_;
};

// A group whose law has a compiled twin: per-run gains (B, nv), state (B, nv)
// written in place.
class LawGroup : public Group {
 public:
  LawGroup(const std::string &kind, const std::string &switching, const std::vector<int> &runs,
           const std::vector<int> &slots, const py::dict &gains, py::object state,
           py::object state_log, py::object nominal, const py::dict &flags);

  void check(const Stepper &stepper, Eigen::Index runs, Eigen::Index instants) const override;

  bool control(const Row &row) override;

  // The batch's runs this group computes.
  const std::vector<int> &runs() const { return runs_; }

  // One twin of the law per thread (0 .. threads - 1), for run_one: a law's
  // scratch (its nominal BodyData) is not to be shared between threads.
  void split(int threads);

  // Run runs()[i] at chunk row j, on thread `thread`'s twin: what control
  // does for it, the same operations. Thread-safe for distinct runs.
  void run_one(int thread, std::size_t i, Eigen::Index j, const Point &x, double *tau,
               double dt, bool last);

  // The law states as they are now (save), put back (restore): a walk ahead
  // that is undone (ControlLoop::walk).
  void save();
  void restore();

  // `instants` rows of every run counted as computed (law_rows()), and the
  // twins' RNEA calls since the last count (nominal_calls()). GIL held.
  void count(long long instants) {
    entry_.rows += instants * static_cast<long long>(runs_.size());
    long long calls = 0;
    for (const auto &law : laws_) calls += law->nominal_calls();
    entry_.nominal_calls += calls - nominal_counted_;
    nominal_counted_ = calls;
  }

 private:
  std::vector<int> runs_, slots_;
  LawEntry &entry_;
  LawSpec spec_;
  std::vector<std::unique_ptr<Law>> laws_;  // laws_[0] for control, one per thread
  Eigen::Index nv_ = -1;
  LogArray state_, log_;
  double *state_data_ = nullptr, *log_data_ = nullptr;
  std::vector<double> saved_;
  std::shared_ptr<Body> nominal_;
  long long nominal_counted_ = 0;  // of the twins' nominal_calls(), what count() has added
};

class ControlLoop {
 public:
  // measure: None (the laws see the true state), or a Python callable
  // measure(j) -> t_seen that writes what the laws see at chunk row j into
  // seen_q (B, nq), seen_dq (B, nv) and seen_reference (1, nq + 2 nv: q_d,
  // dq_d, ddq_d end to end), and returns the time of that measurement
  // (earlier under a delay). errors: None, or a (2, B, nv) array the loop
  // writes each row's errors E and DE into (before any group computes, so a
  // Python callback reads them rather than taking the differences again).
  ControlLoop(Stepper &stepper, std::vector<std::shared_ptr<Group>> groups, py::object limits,
              double speed, double period, Eigen::Index instants, py::object measure,
              py::object seen_q, py::object seen_dq, py::object seen_reference,
              py::object errors);

  // Walks chunk rows j0 .. j1 - 1 (control instants base + j) until an
  // event; returns (row, event, peak): CHUNK (row j1 reached), TORQUE (row
  // j's torques computed, not yet clipped: a non-finite one among them, or
  // a Python law stopped a run),
  // DIVERGED (row j stepped, peak > speed or NaN) or DONE (the last
  // instant's torques computed and clipped).
  std::tuple<Eigen::Index, int, double> run(Eigen::Index j0, Eigen::Index j1, Eigen::Index base,
                                            const Eigen::Ref<const Rows> &q_ref,
                                            const Eigen::Ref<const Rows> &dq_ref,
                                            const Eigen::Ref<const Rows> &ddq_ref);

 private:
  // run's rows j0 .. j1 - 1 in lock, every run at each row; `computed` counts
  // the rows whose torques the groups computed. With the GIL released
  // unless a row calls Python (python_).
  std::tuple<Eigen::Index, int, double> lock_rows(Eigen::Index j0, Eigen::Index j1,
                                                  Eigen::Index base,
                                                  const Eigen::Ref<const Rows> &q_ref,
                                                  const Eigen::Ref<const Rows> &dq_ref,
                                                  const Eigen::Ref<const Rows> &ddq_ref,
                                                  Eigen::Index &computed);

  // Walks rows j0 .. j1 - 1 (all before the last instant) with each thread
  // taking a run through WALK_UNIT rows at a time, no meeting per row (the
  // runs of an all-compiled batch are independent); true when no run met
  // an event. Otherwise every law state and step record is put back
  // as at j0 and false returned: the rows are then walked in lock (the
  // event's row, and every run's state at it, exactly as they would be).
  bool walk(Eigen::Index j0, Eigen::Index j1, Eigen::Index base, const Eigen::Ref<const Rows> &q_ref,
            const Eigen::Ref<const Rows> &dq_ref, const Eigen::Ref<const Rows> &ddq_ref,
            int threads);

  // Run b at chunk row j of walk, on thread `thread`; false at an event.
  bool walk_row(Eigen::Index b, Eigen::Index j, Eigen::Index base, const double *q_d,
                const double *dq_d, const double *ddq_d, int thread);

  // Run b's errors e = q_d (-) q and de = dq_d - dq into e, de (nv,).
  void error_of(const double *q_d, const double *dq_d, const double *q, const double *dq,
                double *e, double *de) const;

  static LogArray seen_buffer(py::object array, const char *name, Eigen::Index rows,
                              Eigen::Index cols);

  // The errors E (errors_[0]) and DE (errors_[1]) of states Q (B, nq), V (B, nv) against one reference:
  // q_d (-) q on the joints' manifold (pinocchio::difference; q_d - q where
  // every joint is Euclidean, as the Python loop's Batch._difference), dq_d - dq.
  void errors(const double *q_d, const double *dq_d, const RowsIn &Q, const RowsIn &V);

  Stepper &stepper_;
  std::vector<std::shared_ptr<Group>> groups_;
  py::function measure_;
  LogArray seen_q_, seen_dq_, seen_reference_;  // written by measure_, read here
  Rows limits_;
  LogArray errors_;  // the row's E and DE, (2, B, nv): computed once per instant
  double *errors_data_ = nullptr, *tau_data_ = nullptr;  // for use without the GIL
  bool limited_ = false;
  // whether a row calls Python (a measure, a callback group): the lock's rows
  // then hold the GIL, released only around the physics
  bool python_ = true;
  double speed_, period_;
  Eigen::Index n_;
  // run b's law group and its index there (null group: no law computes it);
  // empty unless the batch can be walked run by run (walk): every group
  // compiled, none measured
  std::vector<std::pair<LawGroup *, std::size_t>> owner_;
};

}  // namespace robust_ctrl_native
