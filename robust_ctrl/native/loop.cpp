// The closed loop's groups and ControlLoop (loop.hpp).

#include "loop.hpp"

namespace robust_ctrl_native {

LawGroup::LawGroup(const std::string &kind, const std::string &switching,
                   const std::vector<int> &runs, const std::vector<int> &slots,
                   const py::dict &gains, py::object state, py::object state_log,
                   py::object nominal, const py::dict &flags)
    : runs_(runs), slots_(slots), entry_(law_entry(kind)) {
  if (slots.size() != runs.size())
    throw std::invalid_argument("slots must have one entry per run");
  LawSpec spec;
  spec.kind = kind;
  spec.runs = static_cast<Eigen::Index>(runs.size());
  spec.switching = Switching(switching);
  Eigen::Index nv = -1;
  for (const auto &item : gains) {
    const std::string name = item.first.cast<std::string>();
    Rows values = item.second.cast<Rows>();
    if (values.rows() != spec.runs)
      throw std::invalid_argument("gain " + name + " must have one row per run");
    if (nv < 0) nv = values.cols();
    check_size(("gain " + name + " columns").c_str(), values.cols(), nv);
    spec.gains[name] = std::move(values);
  }
  if (nv < 0) throw std::invalid_argument(kind + " has no gains");
  spec.nv = nv_ = nv;
  for (const auto &item : flags)
    spec.flags[item.first.cast<std::string>()] = item.second.cast<bool>();
  if (!nominal.is_none()) spec.nominal = nominal.cast<std::shared_ptr<Body>>();
  if (spec.nominal) check_size("nominal nv", spec.nominal->nv(), nv_);
  laws_.push_back(entry_.make(spec));
  if (laws_[0]->needs_nominal() && !spec.nominal)
    throw std::invalid_argument(kind + " needs its nominal Body");
  const bool stateful = laws_[0]->stateful();
  if (stateful != !state.is_none())
    throw std::invalid_argument(kind + (stateful ? " needs" : " has no") + " state");
  if (stateful) {
    // written in place: a converted copy would leave the controllers' views behind
    if (!py::isinstance<LogArray>(state) || !py::isinstance<LogArray>(state_log))
      throw std::invalid_argument("state and state_log must be C-contiguous float64 arrays");
    state_ = state.cast<LogArray>();
    log_ = state_log.cast<LogArray>();
    state_data_ = state_.mutable_data();
    log_data_ = log_.mutable_data();
    if (state_.ndim() != 2 || state_.shape(0) != spec.runs || state_.shape(1) != nv_)
      throw std::invalid_argument("state must be (B, nv), one row per run");
    if (log_.ndim() != 3 || log_.shape(2) != nv_)
      throw std::invalid_argument("state_log must be (C + 1, B0, nv)");
    for (int slot : slots)
      if (slot < 0 || slot >= log_.shape(1))
        throw std::invalid_argument("slots must lie in [0, B0)");
  }
  nominal_ = spec.nominal;
  spec_ = spec;
}

void LawGroup::split(int threads) {
  while (static_cast<int>(laws_.size()) < threads) laws_.push_back(entry_.make(spec_));
}

void LawGroup::run_one(int thread, std::size_t i, Eigen::Index j, const Point &x, double *tau,
                       double dt, bool last) {
  Law &law = *laws_[static_cast<std::size_t>(thread)];
  const auto r = static_cast<Eigen::Index>(i);
  double *state = state_data_ ? state_data_ + r * nv_ : nullptr;
  law.torque(r, x, state, tau);
  if (state) {
    double *logged = log_data_ + (j * log_.shape(1) + slots_[i]) * nv_;
    std::copy(state, state + nv_, logged);
    if (!last) law.advance(r, x, state, dt);
  }
}

void LawGroup::save() {
  if (state_data_) saved_.assign(state_data_, state_data_ + state_.size());
}

void LawGroup::restore() {
  if (state_data_) std::copy(saved_.begin(), saved_.end(), state_data_);
}

void LawGroup::check(const Stepper &stepper, Eigen::Index runs, Eigen::Index instants) const {
  check_size("law nv", nv_, stepper.nv());
  if (nominal_) check_size("nominal nq", nominal_->nq(), stepper.nq());
  for (int b : runs_)
    if (b < 0 || b >= runs) throw std::invalid_argument("law runs must lie in [0, B)");
  if (state_.size()) check_size("state_log rows", log_.shape(0), instants);
}

bool LawGroup::control(const Row &row) {
  const Eigen::Index nv = row.tau.cols(), nq = row.Q.cols();
  for (std::size_t i = 0; i < runs_.size(); ++i) {
    const Eigen::Index b = runs_[i];
    const double *q = row.Q.row(b).data(), *dq = row.V.row(b).data();
    const double *e = row.E.row(b).data(), *de = row.DE.row(b).data();
    const Point x{row.t, q, dq, row.q_d, row.dq_d, row.ddq_d, e, de, nq, nv};
    run_one(0, i, row.j, x, row.tau.row(b).data(), row.dt, row.last);
  }
  return false;
}

ControlLoop::ControlLoop(Stepper &stepper, std::vector<std::shared_ptr<Group>> groups,
                         py::object limits, double speed, double period, Eigen::Index instants,
                         py::object measure, py::object seen_q, py::object seen_dq,
                         py::object seen_reference, py::object errors)
    : stepper_(stepper), groups_(std::move(groups)), speed_(speed), period_(period),
      n_(instants) {
  if (!measure.is_none()) {
    measure_ = measure.cast<py::function>();
    const Eigen::Index runs = stepper.logs().runs;
    seen_q_ = seen_buffer(seen_q, "seen_q", runs, stepper.nq());
    seen_dq_ = seen_buffer(seen_dq, "seen_dq", runs, stepper.nv());
    seen_reference_ = seen_buffer(seen_reference, "seen_reference", 1,
                                  stepper.nq() + 2 * stepper.nv());
  }
  const Eigen::Index runs = stepper.logs().runs, nv = stepper.nv();
  if (errors.is_none()) {
    errors_ = LogArray(std::vector<py::ssize_t>{2, runs, nv});
  } else {
    if (!py::isinstance<LogArray>(errors))
      throw std::invalid_argument("errors must be a C-contiguous float64 array");
    errors_ = errors.cast<LogArray>();
    if (errors_.ndim() != 3 || errors_.shape(0) != 2 || errors_.shape(1) != runs ||
        errors_.shape(2) != nv)
      throw std::invalid_argument("errors must be (2, " + std::to_string(runs) + ", " +
                                  std::to_string(nv) + ")");
  }
  errors_data_ = errors_.mutable_data();  // raises unless writeable
  tau_data_ = stepper.logs().tau.mutable_data();
  for (const auto &group : groups_) {
    if (!group) throw std::invalid_argument("laws must not hold None");
    group->check(stepper, stepper.logs().runs, stepper.logs().instants);
  }
  if (!limits.is_none()) {
    limits_ = limits.cast<Rows>();
    limited_ = true;
    check_size("limits rows", limits_.rows(), stepper.logs().runs);
    check_size("limits columns", limits_.cols(), stepper.nv());
  }
  python_ = static_cast<bool>(measure_);
  for (const auto &group : groups_) python_ = python_ || !dynamic_cast<LawGroup *>(group.get());
  // a measured batch, or one with a Python callback, walks in lock: those
  // see every run at once, row by row
  if (measure_) return;
  std::vector<std::pair<LawGroup *, std::size_t>> owner(static_cast<std::size_t>(runs),
                                                         {nullptr, 0});
  for (const auto &group : groups_) {
    auto *laws = dynamic_cast<LawGroup *>(group.get());
    if (!laws) return;
    for (std::size_t i = 0; i < laws->runs().size(); ++i) {
      auto &slot = owner[static_cast<std::size_t>(laws->runs()[i])];
      if (slot.first) return;  // a run in two groups: their order matters
      slot = {laws, i};
    }
  }
  for (const auto &group : groups_) static_cast<LawGroup *>(group.get())->split(stepper.threads());
  owner_ = std::move(owner);
}

std::tuple<Eigen::Index, int, double> ControlLoop::run(Eigen::Index j0, Eigen::Index j1,
                                                       Eigen::Index base,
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
  if (!owner_.empty()) {
    const int threads = usable_threads(static_cast<int>(std::min<Eigen::Index>(stepper_.threads(), runs)));
    // the last instant (no advance, DONE) is the lock's
    const Eigen::Index ahead = std::min(j1, n_ - base);
    // in slices: a thread slowed by other work holds the rest up for at most one run's slice
    while (threads > 1 && j0 < ahead) {
      const Eigen::Index end = std::min(ahead, j0 + WALK_SLICE);
      if (!walk(j0, end, base, q_ref, dq_ref, ddq_ref, threads)) break;
      j0 = end;
    }
  }
  Eigen::Index computed = 0;
  const auto count = [&] {
    for (const auto &group : groups_)
      if (auto *laws = dynamic_cast<LawGroup *>(group.get())) laws->count(computed);
  };
  std::tuple<Eigen::Index, int, double> result;
  try {
    if (python_) {
      result = lock_rows(j0, j1, base, q_ref, dq_ref, ddq_ref, computed);
    } else {
      py::gil_scoped_release release;
      result = lock_rows(j0, j1, base, q_ref, dq_ref, ddq_ref, computed);
    }
  } catch (...) {  // the GIL is held again here: the rows computed still count
    count();
    throw;
  }
  count();
  return result;
}

std::tuple<Eigen::Index, int, double> ControlLoop::lock_rows(
    Eigen::Index j0, Eigen::Index j1, Eigen::Index base, const Eigen::Ref<const Rows> &q_ref,
    const Eigen::Ref<const Rows> &dq_ref, const Eigen::Ref<const Rows> &ddq_ref,
    Eigen::Index &computed) {
  Logs &logs = stepper_.logs();
  const Eigen::Index runs = logs.runs, nq = stepper_.nq(), nv = stepper_.nv();
  const RowsIn E(errors_data_, runs, nv), DE(errors_data_ + runs * nv, runs, nv);
  for (Eigen::Index j = j0; j < j1; ++j) {
    const Eigen::Index k = base + j;
    const bool last = k >= n_;
    const double t = static_cast<double>(k) * period_;
    const RowsIn Q(logs.q_data + j * runs * nq, runs, nq);
    const RowsIn V(logs.dq_data + j * runs * nv, runs, nv);
    Eigen::Map<Rows> tau(tau_data_ + j * runs * nv, runs, nv);
    bool handed = false;
    if (measure_) {
      const double seen_t = measure_(j).cast<double>();
      const RowsIn seen_Q(seen_q_.data(), runs, nq), seen_V(seen_dq_.data(), runs, nv);
      const double *q_d = seen_reference_.data(), *dq_d = q_d + nq, *ddq_d = dq_d + nv;
      errors(q_d, dq_d, seen_Q, seen_V);
      const Row row{j, seen_t, q_d, dq_d, ddq_d, seen_Q, seen_V, E, DE, tau, period_, last};
      for (auto &group : groups_) handed = group->control(row) || handed;
    } else {
      const double *q_d = q_ref.row(j).data(), *dq_d = dq_ref.row(j).data();
      errors(q_d, dq_d, Q, V);
      const Row row{j, t, q_d, dq_d, ddq_ref.row(j).data(), Q, V, E, DE, tau, period_, last};
      for (auto &group : groups_) handed = group->control(row) || handed;
    }
    ++computed;
    if (handed) return {j, static_cast<int>(Event::TORQUE), 0.0};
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
    const double peak = python_ ? stepper_.advance(j, t) : stepper_.step_rows(j);
    if (!(peak <= speed_)) return {j, static_cast<int>(Event::DIVERGED), peak};
  }
  return {j1, static_cast<int>(Event::CHUNK), 0.0};
}

void ControlLoop::errors(const double *q_d, const double *dq_d, const RowsIn &Q,
                         const RowsIn &V) {
  const Eigen::Index runs = Q.rows(), nv = V.cols();
  double *E = errors_data_, *DE = E + runs * nv;
  for (Eigen::Index b = 0; b < runs; ++b)
    error_of(q_d, dq_d, Q.row(b).data(), V.row(b).data(), E + b * nv, DE + b * nv);
}

void ControlLoop::error_of(const double *q_d, const double *dq_d, const double *q,
                           const double *dq, double *e, double *de) const {
  const Eigen::Index nv = stepper_.nv();
  if (stepper_.euclidean())
    for (Eigen::Index n = 0; n < nv; ++n) e[n] = q_d[n] - q[n];
  else
    stepper_.body().difference(q, q_d, e);
  for (Eigen::Index n = 0; n < nv; ++n) de[n] = dq_d[n] - dq[n];
}

bool ControlLoop::walk(Eigen::Index j0, Eigen::Index j1, Eigen::Index base,
                       const Eigen::Ref<const Rows> &q_ref, const Eigen::Ref<const Rows> &dq_ref,
                       const Eigen::Ref<const Rows> &ddq_ref, int threads) {
  const Eigen::Index runs = stepper_.logs().runs;
  for (const auto &group : groups_) static_cast<LawGroup *>(group.get())->save();
  const std::vector<AutoRecord> records = stepper_.records();
  // thread t walks its own block of runs, one run after another (the logs
  // put a row's runs side by side: blocks keep two threads' writes on
  // different cache lines); once through, it takes other blocks' runs from
  // their far end
  const Eigen::Index span = (runs + threads - 1) / threads;
  // the earliest row at which a run met an event (or threw): no run need walk past it
  std::atomic<Eigen::Index> first{j1};
  const auto lower = [&first](Eigen::Index j) {
    Eigen::Index seen = first.load();
    while (j < seen && !first.compare_exchange_weak(seen, j)) {
    }
  };
  // each run's next row, and whether a thread holds it (for good once the
  // run is through): runs are taken WALK_UNIT rows at a time, so a thread
  // that other work holds up keeps the others from at most the run it holds
  std::vector<Eigen::Index> next(static_cast<std::size_t>(runs), j0);
  std::unique_ptr<std::atomic<bool>[]> held(new std::atomic<bool>[static_cast<std::size_t>(runs)]);
  for (Eigen::Index b = 0; b < runs; ++b) held[b].store(false);
  std::atomic<Eigen::Index> open{runs};  // runs not yet through
  std::atomic<int> waiting{0};           // threads that found no free run
  const auto unit = [&](Eigen::Index b, int thread) {  // run b held by the caller
    auto &j = next[static_cast<std::size_t>(b)];
    try {
      for (const Eigen::Index end = j + WALK_UNIT; j < end && j < first.load(); ++j)
        if (!walk_row(b, j, base, q_ref.row(j).data(), dq_ref.row(j).data(),
                      ddq_ref.row(j).data(), thread)) {
          lower(j);
          break;
        }
    } catch (...) {  // the lock's walk raises it again, with the GIL held
      lower(j0);
    }
  };
  {
    py::gil_scoped_release release;
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
    {
#ifdef _OPENMP
      const int thread = omp_get_thread_num();
#else
      const int thread = 0;
#endif
      std::vector<Eigen::Index> order;  // own block first, then the others' far ends
      for (Eigen::Index b = thread * span; b < std::min(runs, (thread + 1) * span); ++b)
        order.push_back(b);
      for (int other = 1; other < threads; ++other) {
        const Eigen::Index block = (thread + other) % threads;
        for (Eigen::Index b = std::min(runs, (block + 1) * span) - 1; b >= block * span; --b)
          order.push_back(b);
      }
      // a thread with no free run waits for one: a run a slowed thread
      // releases goes to it, not back to the slowed thread
      Eigen::Index passed = -1;
      bool waits = false;
      while (open.load() > 0) {
        Eigen::Index pick = -1;
        for (const Eigen::Index b : order) {
          bool free = false;
          if (b != passed && !held[b].load(std::memory_order_relaxed) &&
              held[b].compare_exchange_strong(free, true, std::memory_order_acquire)) {
            pick = b;
            break;
          }
        }
        passed = -1;
        if (pick < 0) {
          if (!waits) waiting.fetch_add(1);
          waits = true;
          std::this_thread::yield();
          continue;
        }
        if (waits) waiting.fetch_sub(1);
        waits = false;
        unit(pick, thread);
        if (next[static_cast<std::size_t>(pick)] >= first.load()) {
          open.fetch_sub(1);  // through: held for good
          continue;
        }
        held[pick].store(false, std::memory_order_release);
        if (waiting.load() > 0) passed = pick;
      }
      if (waits) waiting.fetch_sub(1);
    }
  }
  if (first.load() == j1) {
    for (const auto &group : groups_) static_cast<LawGroup *>(group.get())->count(j1 - j0);
    return true;
  }
  for (const auto &group : groups_) static_cast<LawGroup *>(group.get())->restore();
  stepper_.restore(records);
  return false;
}

bool ControlLoop::walk_row(Eigen::Index b, Eigen::Index j, Eigen::Index base, const double *q_d,
                           const double *dq_d, const double *ddq_d, int thread) {
  Logs &logs = stepper_.logs();
  const Eigen::Index runs = logs.runs, nq = stepper_.nq(), nv = stepper_.nv();
  const double t = static_cast<double>(base + j) * period_;
  const double *q = logs.q_data + (j * runs + b) * nq, *dq = logs.dq_data + (j * runs + b) * nv;
  double *e = errors_data_ + b * nv, *de = errors_data_ + (runs + b) * nv;
  error_of(q_d, dq_d, q, dq, e, de);
  double *tau = tau_data_ + (j * runs + b) * nv;
  const auto &[group, i] = owner_[static_cast<std::size_t>(b)];
  if (group) group->run_one(thread, i, j, Point{t, q, dq, q_d, dq_d, ddq_d, e, de, nq, nv}, tau,
                            period_, false);
  if (limited_) {
    for (Eigen::Index n = 0; n < nv; ++n)
      if (!std::isfinite(tau[n])) return false;
    for (Eigen::Index n = 0; n < nv; ++n) {
      const double top = limits_(b, n), x = tau[n];
      const double low = (x < -top) ? -top : x;
      tau[n] = (top < low) ? top : low;
    }
  }
  return stepper_.advance_run(b, j, stepper_.space(thread)) <= speed_;
}

LogArray ControlLoop::seen_buffer(py::object array, const char *name, Eigen::Index rows,
                                  Eigen::Index cols) {
  if (!py::isinstance<LogArray>(array))
    throw std::invalid_argument(std::string(name) + " must be a C-contiguous float64 array");
  LogArray out = array.cast<LogArray>();
  if (out.ndim() != 2 || out.shape(0) != rows || out.shape(1) != cols)
    throw std::invalid_argument(std::string(name) + " must be (" + std::to_string(rows) +
                                ", " + std::to_string(cols) + ")");
  return out;
}

}  // namespace robust_ctrl_native
