// The motor (motor.hpp): robust_ctrl.engine.motor_step, operation for operation.

#include "motor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace robust_ctrl_native {

Motor::Motor(const Vector &lag_, const Vector &rate_, const Vector &resolution_,
             const std::vector<int> &whole_, const std::vector<double> &ends_,
             const std::vector<double> &weights_, const Rows &newer_,
             const std::vector<double> &offsets_, const std::vector<double> &lengths_,
             const std::vector<int> &piece_, const Rows &half_, const Rows &full_,
             const Rows &gain_)
    : lag(lag_), rate(rate_), resolution(resolution_), whole(whole_), ends(ends_),
      weights(weights_), newer(newer_), offsets(offsets_), lengths(lengths_), piece(piece_),
      half(half_), full(full_), gain(gain_) {
  const Eigen::Index nv = lag.size();
  check_size("motor rate", rate.size(), nv);
  check_size("motor resolution", resolution.size(), nv);
  check_size("motor whole", static_cast<Eigen::Index>(whole.size()), nv);
  if (ends.empty()) throw std::invalid_argument("a motor's period has at least one piece");
  check_size("motor weights", static_cast<Eigen::Index>(weights.size()), pieces());
  check_size("motor newer rows", newer.rows(), pieces());
  check_size("motor newer columns", newer.cols(), nv);
  const auto steps = static_cast<Eigen::Index>(offsets.size());
  check_size("motor lengths", static_cast<Eigen::Index>(lengths.size()), steps);
  check_size("motor piece", static_cast<Eigen::Index>(piece.size()), steps);
  for (const Rows *f : {&half, &full, &gain}) {
    check_size("motor factor rows", f->rows(), steps);
    check_size("motor factor columns", f->cols(), nv);
  }
  for (int p : piece)
    if (p < 0 || p >= pieces()) throw std::invalid_argument("motor piece out of range");
  int deepest = 0;
  for (int m : whole) {
    if (m < 0) throw std::invalid_argument("motor whole periods must be >= 0");
    deepest = std::max(deepest, m);
  }
  depth = deepest + 2;
  for (Eigen::Index i = 0; i < nv; ++i) {
    rounds = rounds || resolution[i] > 0.0;
    lagged = lagged || lag[i] > 0.0;
  }
}

namespace {

double rounded(const Motor &m, Eigen::Index i, double command) {
  const double r = m.resolution[i];
  return r > 0.0 ? r * std::nearbyint(command / r) : command;
}

// each piece's u from a queue (joint-major, newest first)
void inputs_of(const Motor &m, const std::vector<double> &queue, Rows &inputs) {
  const Eigen::Index nv = m.nv();
  inputs.resize(m.pieces(), nv);
  for (Eigen::Index i = 0; i < nv; ++i) {
    const auto at = static_cast<std::size_t>(i * m.depth + m.whole[static_cast<std::size_t>(i)]);
    const double newer = queue[at], older = queue[at + 1];
    for (Eigen::Index p = 0; p < m.pieces(); ++p)
      inputs(p, i) = m.newer(p, i) != 0.0 ? newer : older;
  }
}

}  // namespace

void motor_take(const Motor &m, MotorRun &run, const double *tau, Rows &inputs) {
  const Eigen::Index nv = m.nv();
  const auto depth = static_cast<std::size_t>(m.depth);
  for (Eigen::Index i = 0; i < nv; ++i) {
    const double r = m.rounds ? rounded(m, i, tau[i]) : tau[i];
    double *queue = run.queue.data() + static_cast<std::size_t>(i) * depth;
    if (!run.started) {
      std::fill(queue, queue + depth, r);
      run.applied[i] = r;
    } else {
      for (std::size_t j = depth - 1; j > 0; --j) queue[j] = queue[j - 1];
      queue[0] = r;
    }
  }
  run.started = true;
  inputs_of(m, run.queue, inputs);
}

void motor_enter(const Motor &m, MotorRun &run, const double *u) {
  for (Eigen::Index i = 0; i < m.nv(); ++i)
    if (!(m.lag[i] > 0.0)) run.applied[i] = u[i];
}

void motor_piece_mean(const Motor &m, const Rows &inputs, Vector &out) {
  const Eigen::Index nv = m.nv();
  out.resize(nv);
  for (Eigen::Index i = 0; i < nv; ++i) out[i] = inputs(0, i) * m.weights[0];
  for (Eigen::Index p = 1; p < m.pieces(); ++p)
    for (Eigen::Index i = 0; i < nv; ++i)
      out[i] = out[i] + inputs(p, i) * m.weights[static_cast<std::size_t>(p)];
}

void motor_factors(const Motor &m, double h, const double *nodes, int count, Rows &out) {
  const Eigen::Index nv = m.nv();
  out.setZero(count + 1, nv);
  for (Eigen::Index i = 0; i < nv; ++i) {
    if (!(m.lag[i] > 0.0)) continue;
    const double rate = m.rate[i];
    for (int n = 0; n < count; ++n) out(n, i) = std::exp(-(nodes[n] * h) * rate);
    out(count, i) = m.lag[i] * -std::expm1(-h * rate);
  }
}

void motor_tail(const Motor &m, const MotorRun &run, const double *tau, double period,
                double *out) {
  const Eigen::Index nv = m.nv();
  const auto depth = static_cast<std::size_t>(m.depth);
  std::vector<double> queue(static_cast<std::size_t>(nv) * depth);
  Vector applied(nv);
  for (Eigen::Index i = 0; i < nv; ++i) {
    const double r = m.rounds ? rounded(m, i, tau[i]) : tau[i];
    double *mine = queue.data() + static_cast<std::size_t>(i) * depth;
    if (run.started) {
      const double *theirs = run.queue.data() + static_cast<std::size_t>(i) * depth;
      mine[0] = r;
      for (std::size_t j = 1; j < depth; ++j) mine[j] = theirs[j - 1];
      applied[i] = run.applied[i];
    } else {
      std::fill(mine, mine + depth, r);
      applied[i] = r;
    }
  }
  Rows inputs, factors;
  inputs_of(m, queue, inputs);
  Vector lagsum = Vector::Zero(nv), mean;
  const double one = 1.0;
  double start = 0.0;
  for (Eigen::Index p = 0; p < m.pieces(); ++p) {
    const double end = m.ends[static_cast<std::size_t>(p)];
    for (Eigen::Index i = 0; i < nv; ++i)
      if (!(m.lag[i] > 0.0)) applied[i] = inputs(p, i);
    motor_factors(m, end - start, &one, 1, factors);
    for (Eigen::Index i = 0; i < nv; ++i) {
      const double gap = applied[i] - inputs(p, i);
      lagsum[i] = lagsum[i] + gap * factors(1, i);
      applied[i] = inputs(p, i) + gap * factors(0, i);
    }
    start = end;
  }
  motor_piece_mean(m, inputs, mean);
  for (Eigen::Index i = 0; i < nv; ++i) out[i] = mean[i] + lagsum[i] / period;
}

}  // namespace robust_ctrl_native
