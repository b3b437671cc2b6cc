// The automatic step's Coulomb friction events (stepper.hpp): reversals,
// sticking and breaking free located to the tolerance, stuck joints held by
// an active set. robust_ctrl.engine.friction_events and AutoStep.event_period
// in C++, operation for operation (the module docstrings document the
// arithmetic).

#include <algorithm>

#include "stepper.hpp"

namespace robust_ctrl_native {

namespace {
// Dormand-Prince 5(4) (stepper.cpp's dp) and its dense output (DOPRI5's d_i).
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
constexpr double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                 D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                 D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;
constexpr double LAND = 1.0 - 1e-6;
constexpr double EVENT_SHARE = 1e-3;
constexpr int ROOT_ITERATIONS = 60;
constexpr int REVERSAL = 0, BREAKAWAY = 1;

// Python's max(a, b) and min(a, b): a unless b is strictly beyond it.
double py_max(double a, double b) { return b > a ? b : a; }
double py_min(double a, double b) { return b < a ? b : a; }

bool contains(const std::vector<int> &list, int x) {
  return std::find(list.begin(), list.end(), x) != list.end();
}

int index_of(const std::vector<int> &list, int x) {
  return static_cast<int>(std::find(list.begin(), list.end(), x) - list.begin());
}

// friction_events.dense_coefficients, into c[0..3]
void dense_coefficients(const Vector &y0, const Vector &y1, const Vector &k1,
                        const Vector &k3, const Vector &k4, const Vector &k5,
                        const Vector &k6, const Vector &k7, double h, Vector *c) {
  c[0] = y1 - y0;
  c[1] = h * k1 - c[0];
  c[2] = c[0] - h * k7 - c[1];
  c[3] = h * (D1 * k1 + D3 * k3 + D4 * k4 + D5 * k5 + D6 * k6 + D7 * k7);
}

// friction_events.dense_offset
void dense_offset(const Vector *c, double theta, Vector &out) {
  const double rest = 1.0 - theta;
  out = theta * (c[0] + rest * (c[1] + theta * (c[2] + rest * c[3])));
}

// friction_events.dense_entry
double dense_entry(const Vector *c, int i, double theta) {
  const double rest = 1.0 - theta;
  return theta * (c[0][i] + rest * (c[1][i] + theta * (c[2][i] + rest * c[3][i])));
}

// friction_events.illinois
template <class G>
double illinois(G function, double g0, double g1, double span) {
  double lo = 0.0, hi = 1.0, glo = g0, ghi = g1;
  int side = 0;
  for (int n = 0; n < ROOT_ITERATIONS; ++n) {
    if ((hi - lo) * span <= 1.0) break;
    double mid = lo + (hi - lo) * (glo / (glo - ghi));
    if (!(lo < mid && mid < hi)) mid = 0.5 * (lo + hi);
    if (!(lo < mid && mid < hi)) break;
    const double gm = function(mid);
    if (gm > 0.0) {
      lo = mid;
      glo = gm;
      if (side == 1) ghi = 0.5 * ghi;
      side = 1;
    } else {
      hi = mid;
      ghi = gm;
      if (side == -1) glo = 0.5 * glo;
      side = -1;
    }
  }
  return hi;
}

// friction_events.solve_spd on the k x k row-major block, in place; x into rhs
void solve_spd(std::vector<double> &a, std::vector<double> &b, std::size_t k) {
  for (std::size_t p = 0; p < k; ++p)
    for (std::size_t r = p + 1; r < k; ++r) {
      const double m = a[r * k + p] / a[p * k + p];
      for (std::size_t c = p + 1; c < k; ++c) a[r * k + c] = a[r * k + c] - m * a[p * k + c];
      b[r] = b[r] - m * b[p];
    }
  for (std::size_t p = k; p-- > 0;) {
    double s = b[p];
    for (std::size_t c = p + 1; c < k; ++c) s = s - a[p * k + c] * b[c];
    b[p] = s / a[p * k + p];
  }
}
}  // namespace

EventSpace::EventSpace(Eigen::Index nv) {
  for (Vector *work : {&stage_torque, &pushed, &a0, &tangent, &dense_q, &dense_v, &offset})
    work->resize(nv);
  columns.resize(nv, nv);
}

void Stepper::constrained(Workspace &w, const PlantModel &plant, BodyData &data,
                          const Vector &q, const Vector &v, Vector &out,
                          std::vector<double> &needed) const {
  EventSpace &ev = w.events;
  ev.stage_torque = w.torque;
  for (int i : plant.stribeck_joints)
    if (w.held[i] != 0.0)
      ev.stage_torque[i] = ev.stage_torque[i] - plant.stribeck_excess(i, v[i]) * w.held[i];
  w.applied = ev.stage_torque - plant.viscous.cwiseProduct(v);
  ev.a0 = plant.body->forward(data, q, v, w.applied);
  ++w.aba_calls;
  needed.clear();
  const std::size_t k = ev.stuck.size();
  if (k == 0) {
    out = ev.a0;
    return;
  }
  for (std::size_t c = 0; c < k; ++c) {
    ev.pushed = ev.stage_torque;
    const int j = ev.stuck[c];
    ev.pushed[j] = ev.pushed[j] + 1.0;
    w.applied = ev.pushed - plant.viscous.cwiseProduct(v);
    ev.columns.row(static_cast<Eigen::Index>(c)) =
        (plant.body->forward(data, q, v, w.applied) - ev.a0).transpose();
    ++w.aba_calls;
  }
  ev.block.assign(k * k, 0.0);
  ev.rhs.resize(k);
  for (std::size_t r = 0; r < k; ++r) {
    for (std::size_t c = 0; c < k; ++c)
      ev.block[r * k + c] = ev.columns(static_cast<Eigen::Index>(c), ev.stuck[r]);
    ev.rhs[r] = ev.a0[ev.stuck[r]];
  }
  solve_spd(ev.block, ev.rhs, k);
  out = ev.a0;
  for (std::size_t c = 0; c < k; ++c)
    out = out - ev.columns.row(static_cast<Eigen::Index>(c)).transpose() * ev.rhs[c];
  for (int j : ev.stuck) out[j] = 0.0;
  needed = ev.rhs;
}

void Stepper::settle(Workspace &w, const PlantModel &plant, BodyData &data,
                     const double *tau) const {
  EventSpace &ev = w.events;
  const Eigen::Index nv = w.v.size();
  for (Eigen::Index passes = 0; passes <= nv; ++passes) {
    for (Eigen::Index i = 0; i < nv; ++i) w.torque[i] = tau[i] - plant.coulomb[i] * w.held[i];
    constrained(w, plant, data, w.q, w.v, w.a1, ev.need1);
    if (passes == nv) break;
    int worst = -1;
    double excess = 0.0;
    for (std::size_t c = 0; c < ev.stuck.size(); ++c) {
      const double over = std::abs(ev.need1[c]) - plant.static_friction[ev.stuck[c]];
      if (over > excess) {
        worst = static_cast<int>(c);
        excess = over;
      }
    }
    if (worst >= 0) {
      const int j = ev.stuck[static_cast<std::size_t>(worst)];
      ev.stuck.erase(ev.stuck.begin() + worst);
      w.held[j] = ev.need1[static_cast<std::size_t>(worst)] > 0.0 ? 1.0 : -1.0;
      continue;
    }
    int wrong = -1;
    for (Eigen::Index j = 0; j < nv; ++j)
      if (plant.static_friction[j] > 0.0 && w.v[j] == 0.0 && w.held[j] != 0.0 &&
          w.held[j] * w.a1[j] < 0.0 && !contains(ev.released, static_cast<int>(j))) {
        wrong = static_cast<int>(j);
        break;
      }
    if (wrong < 0) return;
    w.held[wrong] = 0.0;
    ev.stuck.push_back(wrong);
    std::sort(ev.stuck.begin(), ev.stuck.end());
  }
}

void Stepper::event_trial(Workspace &w, const PlantModel &plant, BodyData &data, double h,
                          bool lagged) const {
  EventSpace &ev = w.events;
  // each stage's torque, where a lag makes it vary (w.torque is read by
  // constrained; the first stage's only by a1, computed before the trial)
  const auto at = [&](int n) {
    if (lagged) w.torque = w.stage_torque[n];
  };
  w.v2 = w.v + h * (A21 * w.a1);
  integrate(plant, w.q, h * (A21 * w.v), w.stage_q);
  at(0);
  constrained(w, plant, data, w.stage_q, w.v2, w.a2, ev.needed);
  w.v3 = w.v + h * (A31 * w.a1 + A32 * w.a2);
  integrate(plant, w.q, h * (A31 * w.v + A32 * w.v2), w.stage_q);
  at(1);
  constrained(w, plant, data, w.stage_q, w.v3, w.a3, ev.needed);
  w.v4 = w.v + h * (A41 * w.a1 + A42 * w.a2 + A43 * w.a3);
  integrate(plant, w.q, h * (A41 * w.v + A42 * w.v2 + A43 * w.v3), w.stage_q);
  at(2);
  constrained(w, plant, data, w.stage_q, w.v4, w.a4, ev.needed);
  w.v5 = w.v + h * (A51 * w.a1 + A52 * w.a2 + A53 * w.a3 + A54 * w.a4);
  integrate(plant, w.q, h * (A51 * w.v + A52 * w.v2 + A53 * w.v3 + A54 * w.v4), w.stage_q);
  at(3);
  constrained(w, plant, data, w.stage_q, w.v5, w.a5, ev.needed);
  w.v6 = w.v + h * (A61 * w.a1 + A62 * w.a2 + A63 * w.a3 + A64 * w.a4 + A65 * w.a5);
  integrate(plant, w.q, h * (A61 * w.v + A62 * w.v2 + A63 * w.v3 + A64 * w.v4 + A65 * w.v5),
            w.stage_q);
  at(4);
  constrained(w, plant, data, w.stage_q, w.v6, w.a6, ev.needed);
  w.v_new = w.v + h * (B1 * w.a1 + B3 * w.a3 + B4 * w.a4 + B5 * w.a5 + B6 * w.a6);
  integrate(plant, w.q, h * (B1 * w.v + B3 * w.v3 + B4 * w.v4 + B5 * w.v5 + B6 * w.v6),
            w.q_new);
  constrained(w, plant, data, w.q_new, w.v_new, w.a7, ev.need7);
  w.e_q = h * (E1 * w.v + E3 * w.v3 + E4 * w.v4 + E5 * w.v5 + E6 * w.v6 + E7 * w.v_new);
  w.e_v = h * (E1 * w.a1 + E3 * w.a3 + E4 * w.a4 + E5 * w.a5 + E6 * w.a6 + E7 * w.a7);
}

double Stepper::first_event(Workspace &w, const PlantModel &plant, BodyData &data, double s,
                            double h, int &joint, int &kind, const Motor *lag,
                            Eigen::Index piece) const {
  static_cast<void>(s);  // time enters only through disturbances, kept in Python
  EventSpace &ev = w.events;
  const double span = h * event_rate(w) / EVENT_SHARE;
  dense_coefficients(w.v, w.v_new, w.a1, w.a3, w.a4, w.a5, w.a6, w.a7, h, ev.cv);
  double best = std::numeric_limits<double>::infinity();
  joint = -1;
  kind = REVERSAL;
  for (int j : ev.reversing) {
    const double g0 = w.held[j] * w.v[j], g1 = w.held[j] * w.v_new[j];
    double theta = 1.0;  // released from rest this substep: taken whole
    if (!(g0 <= 0.0))
      theta = illinois(
          [&](double th) { return w.held[j] * (w.v[j] + dense_entry(ev.cv, j, th)); }, g0, g1,
          span);
    if (theta < best) {
      best = theta;
      joint = j;
      kind = REVERSAL;
    }
  }
  if (!ev.breaking.empty()) {
    ev.tangent = h * (B1 * w.v + B3 * w.v3 + B4 * w.v4 + B5 * w.v5 + B6 * w.v6);
    dense_coefficients(Vector::Zero(w.v.size()), ev.tangent, w.v, w.v3, w.v4, w.v5, w.v6,
                       w.v_new, h, ev.cq);
    for (int j : ev.breaking) {
      const auto c = static_cast<std::size_t>(index_of(ev.stuck, j));
      const double band = plant.static_friction[j];
      const auto breakaway = [&](double th) {
        if (lag) {
          // the lag's applied torque at s + th h: AutoStep.torque_at
          motor_factors(*lag, h, &th, 1, ev.lag_at);
          for (Eigen::Index i = 0; i < w.v.size(); ++i)
            w.torque[i] = w.inputs(piece, i) + w.gap[i] * ev.lag_at(0, i) -
                          plant.coulomb[i] * w.held[i];
        }
        dense_offset(ev.cq, th, ev.offset);
        integrate(plant, w.q, ev.offset, ev.q_pin);
        dense_offset(ev.cv, th, ev.offset);
        ev.dense_v = w.v + ev.offset;
        constrained(w, plant, data, ev.q_pin, ev.dense_v, ev.dense_q, ev.needed);
        return band - std::abs(ev.needed[c]);
      };
      const double g0 = band - std::abs(ev.need1[c]);
      const double theta = g0 <= 0.0 ? 1.0 : illinois(breakaway, g0, -1.0, span);
      if (theta < best) {
        best = theta;
        joint = j;
        kind = BREAKAWAY;
      }
    }
  }
  return best;
}

double Stepper::event_rate(const Workspace &w) const {
  return py_max(py_max(peak_of(w.a1), peak_of(w.a7)) / dq_tol_,
                py_max(peak_of(w.v), peak_of(w.v_new)) / q_tol_);
}

void Stepper::count(AutoRecord &record, long long taken, bool hit, long long rejected) {
  long long *totals = record.totals;
  totals[1] = totals[0] == 0 ? taken : std::min(totals[1], taken);
  totals[2] = std::max(totals[2], taken);
  totals[0] += 1;
  totals[3] += taken;
  totals[4] += hit ? 1 : 0;
  totals[5] += rejected;
}

void Stepper::event_period(Workspace &w, std::size_t p, const double *tau,
                           AutoRecord &record, double *applied) const {
  const PlantModel &plant = plants_[p];
  BodyData &data = w.datas[p];
  EventSpace &ev = w.events;
  const double T = period_;
  const Eigen::Index nv = w.v.size();
  double done = 0.0;
  long long taken = 0, rejected = 0;
  bool hit = false;
  // a motor: its pieces, its input tau_a, its lag's stage torques (AutoStep.pieces, lag)
  const Motor *motor = plant.motor.get();
  MotorRun &run = record.motor;
  const bool lagged = motor && motor->lagged;
  const long long later = motor ? motor->pieces() - 1 : 0;
  long long piece = 0;
  if (motor) {
    motor_take(*motor, run, tau, w.inputs);
    motor_enter(*motor, run, w.inputs.row(0).data());
    w.lagsum.setZero();
    tau = run.applied.data();
  }
  static const double nodes[5] = {C2, C3, C4, C5, 1.0};
  ev.stuck.clear();
  ev.released.clear();
  for (Eigen::Index j = 0; j < nv; ++j) {
    w.held[j] = sign_of(w.v[j]);
    if (plant.static_friction[j] > 0.0 && w.v[j] == 0.0) ev.stuck.push_back(static_cast<int>(j));
  }
  settle(w, plant, data, tau);
  double h = record.h;
  bool pinned = false;
  int pinned_joint = -1, pinned_kind = REVERSAL;
  double found = 0.0;
  while (true) {
    const double end = motor ? motor->ends[static_cast<std::size_t>(piece)] : T;
    const double remaining = end - done;
    // every piece after this one needs a substep of its own
    const long long left = max_substeps_ - taken - later + piece;
    const double least = (T - done) / static_cast<double>(std::max<long long>(1, left));
    const bool forced = h < least && (!pinned || left <= 1);
    if (forced) h = least;
    const double wanted = h;
    const bool last = h >= LAND * remaining;
    if (last) h = remaining;
    if (lagged) {
      motor_factors(*motor, h, nodes, 5, w.factors);
      for (Eigen::Index i = 0; i < nv; ++i) {
        const double u = w.inputs(piece, i);
        w.gap[i] = run.applied[i] - u;
        for (int n = 0; n < 5; ++n)
          w.stage_torque[n][i] = u + w.gap[i] * w.factors(n, i) - plant.coulomb[i] * w.held[i];
      }
    }
    event_trial(w, plant, data, h, lagged);
    const double ratio = error_ratio(w, h);
    const double factor = step_factor(ratio);
    if (!forced && ratio > 1.0) {
      ++rejected;
      h = h * std::min(1.0, factor);
      pinned = false;
      continue;
    }
    if (pinned && pinned_kind == REVERSAL &&
        std::abs(w.v_new[pinned_joint]) * event_rate(w) > EVENT_SHARE * std::abs(w.a7[pinned_joint]))
      pinned = false;  // the long substep's dense output missed: located again
    ev.reversing.clear();
    ev.breaking.clear();
    for (Eigen::Index j = 0; j < nv; ++j)
      if (plant.static_friction[j] > 0.0 && w.held[j] != 0.0 && w.held[j] * w.v_new[j] <= 0.0)
        ev.reversing.push_back(static_cast<int>(j));
    for (std::size_t c = 0; c < ev.stuck.size(); ++c)
      if (std::abs(ev.need7[c]) > plant.static_friction[ev.stuck[c]])
        ev.breaking.push_back(ev.stuck[c]);
    if (!pinned && !forced && (!ev.reversing.empty() || !ev.breaking.empty())) {
      const double theta = first_event(w, plant, data, done, h, pinned_joint, pinned_kind,
                                       lagged ? motor : nullptr, piece);
      pinned = true;
      if (theta < 1.0) {
        ++rejected;
        found = h;
        h = h * theta;
        continue;
      }
    }
    ++taken;
    hit = hit || forced;
    double proposal = py_min(T, h * factor);
    w.q.swap(w.q_new);
    w.v.swap(w.v_new);
    const bool changed = !ev.reversing.empty() || !ev.breaking.empty() || pinned;
    ev.released.clear();
    if (changed) {
      if (pinned) {
        proposal = py_min(T, py_max(proposal, found - h));
        if (pinned_kind == REVERSAL && !contains(ev.reversing, pinned_joint))
          ev.reversing.push_back(pinned_joint);
        if (pinned_kind == BREAKAWAY && !contains(ev.breaking, pinned_joint))
          ev.breaking.push_back(pinned_joint);
      }
      for (int j : ev.breaking) {
        const auto c = static_cast<std::size_t>(index_of(ev.stuck, j));
        w.held[j] = ev.need7[c] > 0.0 ? 1.0 : -1.0;
        ev.released.push_back(j);
      }
      ev.stuck.erase(std::remove_if(ev.stuck.begin(), ev.stuck.end(),
                                    [&](int j) { return contains(ev.released, j); }),
                     ev.stuck.end());
      for (int j : ev.reversing) {
        if (forced && !pinned) {
          // taken whole: it slides on past the crossing
          w.held[j] = sign_of(w.v[j]);
          if (w.held[j] != 0.0) continue;
        }
        w.v[j] = 0.0;
        w.held[j] = 0.0;
        ev.stuck.push_back(j);
      }
      std::sort(ev.stuck.begin(), ev.stuck.end());
    }
    pinned = false;
    if (lagged)
      for (Eigen::Index i = 0; i < nv; ++i) {
        w.lagsum[i] = w.lagsum[i] + w.gap[i] * w.factors(5, i);
        run.applied[i] = w.inputs(piece, i) + w.gap[i] * w.factors(4, i);
      }
    if (last && piece == later) {
      record.h = wanted > h ? std::max(wanted, proposal) : proposal;
      break;
    }
    if (last) {
      done = end;
      ++piece;
      motor_enter(*motor, run, w.inputs.row(piece).data());
      h = wanted > h ? std::max(wanted, proposal) : proposal;
    } else {
      done = done + h;
      h = proposal;
    }
    bool moved = changed;
    if (motor && !moved) {
      // a delayed command taking over at a piece's end moves the applied
      // torque at once: the friction state is settled there
      const Vector &last_torque = lagged ? w.stage_torque[4] : w.torque;
      for (Eigen::Index i = 0; i < nv; ++i)
        moved = moved || tau[i] - plant.coulomb[i] * w.held[i] != last_torque[i];
    }
    if (moved) {
      settle(w, plant, data, tau);
    } else {
      w.a1.swap(w.a7);  // FSAL
      ev.need1.swap(ev.need7);
    }
  }
  if (motor) {
    motor_piece_mean(*motor, w.inputs, w.mean);
    for (Eigen::Index i = 0; i < nv; ++i) applied[i] = w.mean[i] + w.lagsum[i] / T;
  }
  count(record, taken, hit, rejected);
}

}  // namespace robust_ctrl_native
