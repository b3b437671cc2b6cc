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
  law_ = entry_.make(spec);
  if (law_->needs_nominal() && !spec.nominal)
    throw std::invalid_argument(kind + " needs its nominal Body");
  const bool stateful = law_->stateful();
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
    if (state_.ndim() != 2 || state_.shape(0) != spec.runs || state_.shape(1) != nv_)
      throw std::invalid_argument("state must be (B, nv), one row per run");
    if (log_.ndim() != 3 || log_.shape(2) != nv_)
      throw std::invalid_argument("state_log must be (C + 1, B0, nv)");
    for (int slot : slots)
      if (slot < 0 || slot >= log_.shape(1))
        throw std::invalid_argument("slots must lie in [0, B0)");
  }
  nominal_ = spec.nominal;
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
    const auto r = static_cast<Eigen::Index>(i);
    const double *q = row.Q.row(b).data(), *dq = row.V.row(b).data();
    const double *e = row.E.row(b).data(), *de = row.DE.row(b).data();
    const Point x{row.t, q, dq, row.q_d, row.dq_d, row.ddq_d, e, de, nq, nv};
    double *state = state_.size() ? state_.mutable_data() + r * nv : nullptr;
    law_->torque(r, x, state, row.tau.row(b).data());
    if (state) {
      double *logged = log_.mutable_data() + (row.j * log_.shape(1) + slots_[i]) * nv;
      std::copy(state, state + nv, logged);
      if (!row.last) law_->advance(r, x, state, row.dt);
    }
  }
  entry_.rows += static_cast<long long>(runs_.size());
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
  errors_.mutable_data();  // raises unless writeable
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
}

std::tuple<Eigen::Index, int, double> ControlLoop::run(Eigen::Index j0, Eigen::Index j1,
                                                       Eigen::Index base,
                                                       const Eigen::Ref<const Rows> &q_ref,
                                                       const Eigen::Ref<const Rows> &dq_ref,
                                                       const Eigen::Ref<const Rows> &ddq_ref) {
  Logs &logs = stepper_.logs();
  const Eigen::Index runs = logs.runs, nq = stepper_.nq(), nv = stepper_.nv();
  const RowsIn E(errors_.data(), runs, nv), DE(errors_.data() + runs * nv, runs, nv);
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
    const double t = static_cast<double>(k) * period_;
    const RowsIn Q(logs.q.data() + j * runs * nq, runs, nq);
    const RowsIn V(logs.dq.data() + j * runs * nv, runs, nv);
    Eigen::Map<Rows> tau(logs.tau.mutable_data() + j * runs * nv, runs, nv);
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
    const double peak = stepper_.advance(j, t);
    if (!(peak <= speed_)) return {j, static_cast<int>(Event::DIVERGED), peak};
  }
  return {j1, static_cast<int>(Event::CHUNK), 0.0};
}

void ControlLoop::errors(const double *q_d, const double *dq_d, const RowsIn &Q,
                         const RowsIn &V) {
  const Eigen::Index runs = Q.rows(), nv = V.cols();
  const bool euclidean = stepper_.euclidean();
  const Body &body = stepper_.body();
  double *E = errors_.mutable_data(), *DE = E + runs * nv;
  for (Eigen::Index b = 0; b < runs; ++b) {
    double *e = E + b * nv, *de = DE + b * nv;
    const double *q = Q.row(b).data(), *dq = V.row(b).data();
    if (euclidean)
      for (Eigen::Index n = 0; n < nv; ++n) e[n] = q_d[n] - q[n];
    else
      body.difference(q, q_d, e);
    for (Eigen::Index n = 0; n < nv; ++n) de[n] = dq_d[n] - dq[n];
  }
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
