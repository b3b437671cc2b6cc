// A joint motor inside the compiled step: robust_ctrl.engine.motor_step's
// MotorTiming (a plant's constants, computed in Python and handed over as
// they are, so that both engines step on the same doubles) and MotorState
// (one run's applied torque tau_a and the rounded commands in flight), the
// same operations in the same order. Defined in motor.cpp.
#pragma once

#include <vector>

#include "common.hpp"

namespace robust_ctrl_native {

// A plant's motor: per joint the lag tau_m and 1 / tau_m (inf without one),
// the resolution, the whole periods of delay; per piece of the period its
// end, its share of the period and which joints take the newer command
// (pieces, nv: 1 or 0); per fixed step its offset, length, piece and lag
// factors (steps, nv): MotorTiming.fixed_steps.
struct Motor {
  Motor(const Vector &lag, const Vector &rate, const Vector &resolution,
        const std::vector<int> &whole, const std::vector<double> &ends,
        const std::vector<double> &weights, const Rows &newer,
        const std::vector<double> &offsets, const std::vector<double> &lengths,
        const std::vector<int> &piece, const Rows &half, const Rows &full, const Rows &gain);

  Eigen::Index nv() const { return lag.size(); }
  Eigen::Index pieces() const { return static_cast<Eigen::Index>(ends.size()); }

  Vector lag, rate, resolution;
  std::vector<int> whole;
  int depth = 2;
  bool rounds = false, lagged = false;
  std::vector<double> ends, weights;
  Rows newer;
  std::vector<double> offsets, lengths;
  std::vector<int> piece;
  Rows half, full, gain;
};

// One run's motor state: tau_a (nv) and the rounded commands, newest first
// (joint i's at i * depth ..), as MotorState holds them for one run.
struct MotorRun {
  Vector applied;
  std::vector<double> queue;
  bool started = false;
};

// MotorState.take: queue this period's command tau (nv), each piece's u into
// inputs (pieces, nv).
void motor_take(const Motor &m, MotorRun &run, const double *tau, Rows &inputs);

// MotorState.enter: a piece begins under u (nv).
void motor_enter(const Motor &m, MotorRun &run, const double *u);

// MotorState.piece_mean: the sum over pieces of u times the piece's share.
void motor_piece_mean(const Motor &m, const Rows &inputs, Vector &out);

// MotorTiming.stage_factors: exp(-(c h) / tau_m) at each of `count` nodes,
// then tau_m (1 - exp(-h / tau_m)), into out (count + 1, nv); 0 without a lag.
void motor_factors(const Motor &m, double h, const double *nodes, int count, Rows &out);

// MotorState.tail: the mean tau_a over the period tau would start, into out
// (nv); the run's state kept.
void motor_tail(const Motor &m, const MotorRun &run, const double *tau, double period,
                double *out);

}  // namespace robust_ctrl_native
