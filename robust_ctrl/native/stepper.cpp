// Stepper (stepper.hpp): the fixed step, the automatic one and a batch's
// period on OpenMP threads.

#include "stepper.hpp"

namespace robust_ctrl_native {

// Dormand-Prince 5(4), robust_ctrl.engine.auto_step's coefficients and constants:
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
constexpr double SAFETY = 0.9, SHRINK = 0.2, GROW = 5.0;
constexpr double LAND = 1.0 - 1e-6;
}  // namespace dp

Workspace::Workspace(const std::vector<PlantModel> &plants)
    : events(plants.front().body->nv()) {
  const Body &body = *plants.front().body;
  for (const PlantModel &p : plants) datas.emplace_back(*p.body);
  q.resize(body.nq());
  stage_q.resize(body.nq());
  q_new.resize(body.nq());
  for (Vector *work : {&v, &torque, &applied, &a1, &a2, &a3, &a4, &v2, &v3, &v4, &a5, &a6,
                       &a7, &v5, &v6, &v_new, &held, &e_q, &e_v, &gap, &middle, &end, &lagsum,
                       &mean})
    work->resize(body.nv());
  for (Vector &work : stage_torque) work.resize(body.nv());
}

Stepper::Stepper(const std::vector<std::shared_ptr<Body>> &bodies, const Rows &viscous,
                 const Rows &coulomb, const Vector &smoothing_velocity,
                 const std::vector<int> &plant_of_run, bool rk4, bool hold_sign, bool euclidean,
                 double h, int substeps, int threads, LogArray log_q, LogArray log_dq,
                 LogArray log_tau, bool auto_step, double q_tolerance, double dq_tolerance,
                 int max_substeps, const Rows &static_friction, const Rows &stribeck_velocity,
                 const std::vector<std::shared_ptr<Motor>> &motors, py::object log_tau_applied)
    : rk4_(rk4),
      hold_sign_(hold_sign),
      euclidean_(euclidean),
      h_(h),
      substeps_(substeps),
      threads_(threads),
      logs_(log_q, log_dq, log_tau, log_tau_applied),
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
    std::shared_ptr<Motor> motor;
    if (!motors.empty()) {
      check_size("motors", static_cast<Eigen::Index>(motors.size()), count);
      motor = motors[static_cast<std::size_t>(p)];
      if (motor) {
        check_size("motor nv", motor->nv(), first.nv());
        if (!logs_.applied_data)
          throw std::invalid_argument("a plant with a motor needs log_tau_applied");
        if (!auto_step && motor->offsets.empty())
          throw std::invalid_argument("a motor under fixed steps needs its steps");
      }
    }
    PlantModel plant{body, viscous.row(p).transpose(), coulomb.row(p).transpose(),
                     smoothing_velocity[p], motor};
    // none given: Fs = coulomb, vs = 0 (the paper's friction)
    plant.static_friction = plant.coulomb;
    plant.stribeck = Vector::Zero(first.nv());
    if (static_friction.size() > 0) {
      check_size("static_friction rows", static_friction.rows(), count);
      check_size("static_friction columns", static_friction.cols(), first.nv());
      plant.static_friction = static_friction.row(p).transpose();
    }
    if (stribeck_velocity.size() > 0) {
      check_size("stribeck_velocity rows", stribeck_velocity.rows(), count);
      check_size("stribeck_velocity columns", stribeck_velocity.cols(), first.nv());
      plant.stribeck = stribeck_velocity.row(p).transpose();
    }
    for (int i = 0; i < first.nv(); ++i)
      if (plant.stribeck[i] > 0.0 && plant.static_friction[i] > plant.coulomb[i])
        plant.stribeck_joints.push_back(i);
    plants_.push_back(plant);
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
  records_.assign(static_cast<std::size_t>(logs_.runs), AutoRecord{});
  for (std::size_t b = 0; b < records_.size(); ++b) {
    AutoRecord &r = records_[b];
    r.h = period_;
    const Motor *motor = plants_[static_cast<std::size_t>(plant_of_run_[b])].motor.get();
    if (motor) {
      r.motor.applied = Vector::Zero(motor->nv());
      r.motor.queue.assign(static_cast<std::size_t>(motor->nv() * motor->depth), 0.0);
    }
  }
  for (const PlantModel &p : plants_) {
    bool any = false;
    for (Eigen::Index i = 0; i < p.static_friction.size(); ++i)
      any = any || p.static_friction[i] > 0.0;
    locates_.push_back(p.smoothing <= 0.0 && any);
  }
}

double Stepper::advance(Eigen::Index k, double t) {
  static_cast<void>(t);  // time enters only through disturbances, kept in Python
  if (k < 0 || k + 1 >= logs_.instants)
    throw std::invalid_argument("advance: k = " + std::to_string(k) + " outside [0, " +
                                std::to_string(logs_.instants - 1) + ")");
  py::gil_scoped_release release;
  return step_rows(k);
}

double Stepper::step_rows(Eigen::Index k) {
  const Eigen::Index runs = logs_.runs, nv = this->nv();
  const auto run = [&](Eigen::Index b, Workspace &w) { step_run(b, k, w); };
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
  const double *V_next = logs_.dq_data + (k + 1) * runs * nv;
  double peak = 0.0;
  bool not_a_number = false;
  for (Eigen::Index i = 0; i < runs * nv; ++i) {
    const double speed = std::abs(V_next[i]);
    if (std::isnan(speed))
      not_a_number = true;
    else if (speed > peak)
      peak = speed;
  }
  return not_a_number ? std::numeric_limits<double>::quiet_NaN() : peak;
}

void Stepper::step_run(Eigen::Index b, Eigen::Index k, Workspace &w) {
  const Eigen::Index runs = logs_.runs, nq = this->nq(), nv = this->nv();
  const auto p = static_cast<std::size_t>(plant_of_run_[static_cast<std::size_t>(b)]);
  const double *tau = logs_.tau_data + (k * runs + b) * nv;
  const long long calls = w.aba_calls;
  w.q = Eigen::Map<const Vector>(logs_.q_data + (k * runs + b) * nq, nq);
  w.v = Eigen::Map<const Vector>(logs_.dq_data + (k * runs + b) * nv, nv);
  double *applied = plants_[p].motor ? logs_.applied_data + (k * runs + b) * nv : nullptr;
  if (auto_step_ && locates_[p]) {
    event_period(w, p, tau, records_[static_cast<std::size_t>(b)], applied);
  } else if (auto_step_) {
    auto_period(w, p, tau, records_[static_cast<std::size_t>(b)], applied);
  } else if (applied) {
    motor_period(w, plants_[p], w.datas[p], tau, records_[static_cast<std::size_t>(b)].motor,
                 applied);
  } else {
    for (int i = 0; i < substeps_; ++i) {
      w.torque = Eigen::Map<const Vector>(tau, nv);
      step_one(w, plants_[p], w.datas[p], h_);
    }
  }
  Eigen::Map<Vector>(logs_.q_data + ((k + 1) * runs + b) * nq, nq) = w.q;
  Eigen::Map<Vector>(logs_.dq_data + ((k + 1) * runs + b) * nv, nv) = w.v;
  records_[static_cast<std::size_t>(b)].aba_calls += w.aba_calls - calls;
}

void Stepper::finish(Eigen::Index k) {
  if (k < 0 || k >= logs_.instants)
    throw std::invalid_argument("finish: k = " + std::to_string(k) + " outside [0, " +
                                std::to_string(logs_.instants) + ")");
  const Eigen::Index runs = logs_.runs, nv = this->nv();
  for (Eigen::Index b = 0; b < runs; ++b) {
    const auto p = static_cast<std::size_t>(plant_of_run_[static_cast<std::size_t>(b)]);
    const Motor *motor = plants_[p].motor.get();
    if (!motor) continue;
    motor_tail(*motor, records_[static_cast<std::size_t>(b)].motor,
               logs_.tau_data + (k * runs + b) * nv, period_,
               logs_.applied_data + (k * runs + b) * nv);
  }
}

void Stepper::motor_period(Workspace &w, const PlantModel &plant, BodyData &data,
                           const double *tau, MotorRun &run, double *applied) {
  const Motor &m = *plant.motor;
  const Eigen::Index nv = w.v.size();
  motor_take(m, run, tau, w.inputs);
  w.lagsum.setZero();
  int piece = -1;
  for (std::size_t s = 0; s < m.offsets.size(); ++s) {
    if (m.piece[s] != piece) {
      piece = m.piece[s];
      motor_enter(m, run, w.inputs.row(piece).data());
    }
    const auto row = static_cast<Eigen::Index>(s);
    for (Eigen::Index i = 0; i < nv; ++i) {
      const double u = w.inputs(piece, i), gap = run.applied[i] - u;
      w.torque[i] = run.applied[i];
      w.end[i] = u + gap * m.full(row, i);
      w.middle[i] = u + gap * m.half(row, i);
      w.lagsum[i] = w.lagsum[i] + gap * m.gain(row, i);
      run.applied[i] = w.end[i];
    }
    step_one(w, plant, data, m.lengths[s], true);
  }
  motor_piece_mean(m, w.inputs, w.mean);
  for (Eigen::Index i = 0; i < nv; ++i) applied[i] = w.mean[i] + w.lagsum[i] / period_;
}

double Stepper::advance_run(Eigen::Index b, Eigen::Index k, Workspace &w) {
  step_run(b, k, w);
  return peak_of(w.v);
}

void Stepper::acceleration(Workspace &w, const PlantModel &plant, BodyData &data,
                           const Vector &q, const Vector &v, Vector &out) const {
  w.applied = w.torque - plant.viscous.cwiseProduct(v);
  if (!hold_sign_) {
    for (Eigen::Index i = 0; i < v.size(); ++i)
      w.applied[i] -= plant.coulomb[i] * coulomb_direction(plant.smoothing, v[i]);
    for (int i : plant.stribeck_joints)
      w.applied[i] = w.applied[i] -
                     plant.stribeck_excess(i, v[i]) * coulomb_direction(plant.smoothing, v[i]);
  }
  out = plant.body->forward(data, q, v, w.applied);
  ++w.aba_calls;
}

void Stepper::step_one(Workspace &w, const PlantModel &plant, BodyData &data, double h,
                       bool varying) const {
  if (hold_sign_) {
    for (Eigen::Index i = 0; i < w.v.size(); ++i) {
      const double held = plant.coulomb[i] * coulomb_direction(plant.smoothing, w.v[i]);
      w.torque[i] = w.torque[i] - held;
      if (varying) {
        w.middle[i] = w.middle[i] - held;
        w.end[i] = w.end[i] - held;
      }
    }
    for (int i : plant.stribeck_joints) {
      const double extra =
          plant.stribeck_excess(i, w.v[i]) * coulomb_direction(plant.smoothing, w.v[i]);
      w.torque[i] = w.torque[i] - extra;
      if (varying) {
        w.middle[i] = w.middle[i] - extra;
        w.end[i] = w.end[i] - extra;
      }
    }
  }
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
  if (varying) w.torque.swap(w.middle);  // w.torque is read by acceleration
  acceleration(w, plant, data, w.stage_q, w.v2, w.a2);
  w.v3 = w.v + half * w.a2;
  integrate(plant, w.q, half * w.v2, w.stage_q);
  acceleration(w, plant, data, w.stage_q, w.v3, w.a3);
  w.v4 = w.v + h * w.a3;
  integrate(plant, w.q, h * w.v3, w.stage_q);
  if (varying) w.torque.swap(w.end);
  acceleration(w, plant, data, w.stage_q, w.v4, w.a4);
  integrate(plant, w.q, sixth * (w.v + 2.0 * (w.v2 + w.v3) + w.v4), w.stage_q);
  w.v = w.v + sixth * (w.a1 + 2.0 * (w.a2 + w.a3) + w.a4);
  w.q.swap(w.stage_q);
}

double Stepper::peak_of(const Vector &x) {
  double top = 0.0;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double a = std::abs(x[i]);
    if (std::isnan(a)) return a;
    if (a > top) top = a;
  }
  return top;
}

double Stepper::error_ratio(const Workspace &w, double h) const {
  const double worst_q = peak_of(w.e_q) / q_tol_;
  const double worst_v = peak_of(w.e_v) / dq_tol_;
  if (!(std::isfinite(worst_q) && std::isfinite(worst_v)))
    return std::numeric_limits<double>::quiet_NaN();
  const double worst = worst_q >= worst_v ? worst_q : worst_v;
  return worst * period_ / h;
}

double Stepper::step_factor(double ratio) {
  if (std::isnan(ratio)) return 1.0;
  if (ratio <= 0.0) return dp::GROW;
  const double factor = dp::SAFETY * std::pow(ratio, -0.25);
  return factor > dp::GROW ? dp::GROW : (factor < dp::SHRINK ? dp::SHRINK : factor);
}

void Stepper::held_torque(const PlantModel &plant, const double *tau, const Vector &v,
                          Vector &out) const {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    out[i] = tau[i] - plant.coulomb[i] * coulomb_direction(plant.smoothing, v[i]);
  for (int i : plant.stribeck_joints)
    out[i] = out[i] - plant.stribeck_excess(i, v[i]) * coulomb_direction(plant.smoothing, v[i]);
}

void Stepper::auto_period(Workspace &w, std::size_t p, const double *tau,
                          AutoRecord &record, double *applied) const {
  using namespace dp;
  const PlantModel &plant = plants_[p];
  BodyData &data = w.datas[p];
  const double T = period_;
  const Eigen::Index nv = w.v.size();
  double done = 0.0;
  long long taken = 0, rejected = 0;
  bool hit = false;
  // a motor: its pieces (each landed on), its input tau_a, the stage torques
  // of its lag (robust_ctrl.engine.auto_step, robust_ctrl.engine.motor_step)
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
  held_torque(plant, tau, w.v, w.torque);
  acceleration(w, plant, data, w.q, w.v, w.a1);
  double h = record.h;
  // the torque of the last stage (FSAL): the held one without a lag
  const Vector &last_torque = lagged ? w.stage_torque[4] : w.torque;
  // each stage's torque, where a lag makes it vary (the first stage's is
  // read only by a1, computed before the stages)
  const auto at = [&](int n) {
    if (lagged) w.torque = w.stage_torque[n];
  };
  while (true) {
    const double end = motor ? motor->ends[static_cast<std::size_t>(piece)] : T;
    const double remaining = end - done;
    // every piece after this one needs a substep of its own
    const double least =
        (T - done) / static_cast<double>(std::max<long long>(1, max_substeps_ - taken - later + piece));
    const bool forced = h < least;
    if (forced) h = least;
    const double wanted = h;
    const bool last = h >= LAND * remaining;
    if (last) h = remaining;
    if (lagged) {
      motor_factors(*motor, h, nodes, 5, w.factors);
      for (Eigen::Index i = 0; i < nv; ++i) {
        const double u = w.inputs(piece, i);
        w.gap[i] = run.applied[i] - u;
        for (int n = 0; n < 5; ++n) w.stage_torque[n][i] = u + w.gap[i] * w.factors(n, i);
      }
      // in place: entry i is read before it is written
      for (Vector &torque : w.stage_torque)
        held_torque(plant, torque.data(), w.v, torque);
    }
    w.v2 = w.v + h * (A21 * w.a1);
    integrate(plant, w.q, h * (A21 * w.v), w.stage_q);
    at(0);
    acceleration(w, plant, data, w.stage_q, w.v2, w.a2);
    w.v3 = w.v + h * (A31 * w.a1 + A32 * w.a2);
    integrate(plant, w.q, h * (A31 * w.v + A32 * w.v2), w.stage_q);
    at(1);
    acceleration(w, plant, data, w.stage_q, w.v3, w.a3);
    w.v4 = w.v + h * (A41 * w.a1 + A42 * w.a2 + A43 * w.a3);
    integrate(plant, w.q, h * (A41 * w.v + A42 * w.v2 + A43 * w.v3), w.stage_q);
    at(2);
    acceleration(w, plant, data, w.stage_q, w.v4, w.a4);
    w.v5 = w.v + h * (A51 * w.a1 + A52 * w.a2 + A53 * w.a3 + A54 * w.a4);
    integrate(plant, w.q, h * (A51 * w.v + A52 * w.v2 + A53 * w.v3 + A54 * w.v4), w.stage_q);
    at(3);
    acceleration(w, plant, data, w.stage_q, w.v5, w.a5);
    w.v6 = w.v + h * (A61 * w.a1 + A62 * w.a2 + A63 * w.a3 + A64 * w.a4 + A65 * w.a5);
    integrate(plant, w.q,
              h * (A61 * w.v + A62 * w.v2 + A63 * w.v3 + A64 * w.v4 + A65 * w.v5),
              w.stage_q);
    at(4);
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
    ++taken;
    hit = hit || forced;
    const double proposal = std::min(T, h * factor);
    w.q.swap(w.q_new);
    w.v.swap(w.v_new);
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
    held_torque(plant, tau, w.v, w.e_q);  // scratch: the next torque
    bool same = true;
    for (Eigen::Index i = 0; i < nv; ++i) same = same && w.e_q[i] == last_torque[i];
    if (same) {
      w.a1.swap(w.a7);  // FSAL: the last stage is the next substep's first
    } else {
      w.torque = w.e_q;
      acceleration(w, plant, data, w.q, w.v, w.a1);
    }
  }
  if (motor) {
    motor_piece_mean(*motor, w.inputs, w.mean);
    for (Eigen::Index i = 0; i < nv; ++i) applied[i] = w.mean[i] + w.lagsum[i] / T;
  }
  long long *totals = record.totals;
  totals[1] = totals[0] == 0 ? taken : std::min(totals[1], taken);
  totals[2] = std::max(totals[2], taken);
  totals[0] += 1;
  totals[3] += taken;
  totals[4] += hit ? 1 : 0;
  totals[5] += rejected;
}

}  // namespace robust_ctrl_native
