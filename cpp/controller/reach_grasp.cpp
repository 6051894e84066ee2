#include "controller/reach_grasp.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpis_grasp::controller {

namespace {

TaskParameters with_default_posture(TaskParameters p) {
  if (p.posture_target.size() == 0) p.posture_target = ReachGraspController::default_hand_posture();
  return p;
}

void check_gain(double v, const char* name) {
  if (!std::isfinite(v) || v < 0.0) {
    throw std::invalid_argument(std::string(name) + " must be finite and >= 0, got " + std::to_string(v));
  }
}

/// g with its default W filled in; throws std::invalid_argument for a bad gain (n: joints).
ReachGraspGains checked_gains(ReachGraspGains g, int n) {
  if (!(g.dt > 0.0) || !std::isfinite(g.dt)) throw std::invalid_argument("dt must be > 0");
  if (!(g.max_step > 0.0)) throw std::invalid_argument("max_step must be > 0");
  check_gain(g.palm_position, "palm_position");
  check_gain(g.palm_step, "palm_step");
  check_gain(g.palm_gradient_ref, "palm_gradient_ref");
  if (!std::isfinite(g.palm_depth) || g.palm_depth > 0.0)
    throw std::invalid_argument("palm_depth must be finite and <= 0, got " + std::to_string(g.palm_depth));
  check_gain(g.hand_axis, "hand_axis");
  check_gain(g.thumb_height, "thumb_height");
  check_gain(g.tip_surface, "tip_surface");
  check_gain(g.tip_palm_near, "tip_palm_near");
  check_gain(g.opposition, "opposition");
  check_gain(g.opposition_floor, "opposition_floor");
  check_gain(g.tip_alignment, "tip_alignment");
  check_gain(g.proximal_alignment, "proximal_alignment");
  check_gain(g.joint_limits, "joint_limits");
  check_gain(g.table_collision, "table_collision");
  check_gain(g.object_collision, "object_collision");
  check_gain(g.finger_collision, "finger_collision");
  check_gain(g.posture, "posture");
  check_gain(g.tactile, "tactile");
  check_gain(g.acceleration_weight, "acceleration_weight");
  if (!std::isfinite(g.tactile_target)) throw std::invalid_argument("tactile_target must be finite");
  if (!(g.tactile_near > 0.0)) throw std::invalid_argument("tactile_near must be > 0");
  if (!(g.tip_press >= 0.0) || !std::isfinite(g.tip_press) || !(g.tip_press_near > 0.0)) {
    throw std::invalid_argument("tip_press must be finite and >= 0, tip_press_near > 0");
  }
  if (g.W.size() == 0) {
    if (n != 14) throw std::invalid_argument("W must be given for a robot with other than 14 joints");
    g.W.resize(14);
    g.W << 0.1, 0.1, 0.2, 0.2, 0.2, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1;
  }
  if (g.W.size() != n || !(g.W.array() > 0.0).all() || !g.W.allFinite()) {
    throw std::invalid_argument("W must have " + std::to_string(n) + " finite entries > 0");
  }
  return g;
}

}  // namespace

Eigen::VectorXd ReachGraspController::default_hand_posture() {
  const double pi = 3.14159265358979323846;
  Eigen::VectorXd q(7);
  q << pi / 3, -pi / 6, pi / 6, -pi / 6, pi / 6, -pi / 6, pi / 6;
  return q;
}

ReachGraspController::ReachGraspController(const RobotModel& model,
                                           std::shared_ptr<const gpis::Potential> potential,
                                           double table_z, ReachGraspGains gains, GraspFrames frames,
                                           TaskParameters params)
    : tasks_(model, std::move(frames), with_default_posture(std::move(params))),
      table_z_(table_z),
      gains_(std::move(gains)),
      solver_(model.num_joints()) {
  const int n = model.num_joints();
  if (!std::isfinite(table_z)) throw std::invalid_argument("table_z must be finite");
  delta_ = Eigen::VectorXd::Zero(n);
  delta_prev_ = Eigen::VectorXd::Zero(n);
  saved_delta_ = delta_;
  saved_delta_prev_ = delta_prev_;
  set_gains(std::move(gains_));  // checks them against n = delta_.size()
  set_potential(std::move(potential));
}

void ReachGraspController::set_gains(ReachGraspGains gains) {
  gains_ = checked_gains(std::move(gains), static_cast<int>(delta_.size()));
  H_ = gains_.dynamic ? Eigen::VectorXd(gains_.acceleration_weight * gains_.W) : Eigen::VectorXd();
}

void ReachGraspController::set_potential(std::shared_ptr<const gpis::Potential> potential) {
  if (!potential) throw std::invalid_argument("potential must not be None/null");
  if (potential->dim() != 3) {
    throw std::invalid_argument("potential has dim " + std::to_string(potential->dim()) + ", expected 3");
  }
  potential_ = std::move(potential);
}

void ReachGraspController::blend(bool have_pressure) {
  std::vector<TaskVariable>& t = tasks_.tasks();
  const GraspState& s = tasks_.state();
  const ReachGraspGains& g = gains_;
  const double f_palm = s.f[GraspTasks::kPalm];
  const double far = std::max(f_palm, 0.0);

  // Palm: a step along the normalised field, precision prop. to f(palm) (slows as f -> 0).
  const Eigen::Vector3d grad = s.grad_f.row(GraspTasks::kPalm).transpose();
  const double gn = grad.norm();
  TaskVariable& palm = t[kPalmPosition];
  palm.y_target = palm.y;
  if (gn > 1e-12) {
    const double step = g.palm_gradient_ref > 0.0 ? g.palm_step * std::min(1.0, gn / g.palm_gradient_ref)
                                                  : g.palm_step;
    palm.y_target -= (step / gn) * grad;
  }
  palm.rho.setConstant(g.palm_position * std::max(f_palm - g.palm_depth, 0.0));
  t[kHandAxis].rho.setConstant(g.hand_axis * far);
  t[kThumbHeight].rho.setConstant(g.thumb_height);
  t[kOpposition].rho.setConstant(g.opposition * far + g.opposition_floor);

  const double pi = 3.14159265358979323846;
  const double together =
      std::clamp(1.0 - s.f.segment<3>(GraspTasks::kTip0).maxCoeff() / g.tip_press_near, 0.0, 1.0);
  const double palm_gate = g.tip_palm_near > 0.0 ? std::clamp(1.0 - far / g.tip_palm_near, 0.0, 1.0) : 1.0;
  for (int k = 0; k < 3; ++k) {
    const double near = palm_gate * std::max(1.0 - s.f[GraspTasks::kTip0 + k], 0.0);
    t[kTipSurface].rho[k] = g.tip_surface * near;
    double target = 0.0;
    if (have_pressure && g.tip_press > 0.0) {
      const TaskVariable& tac = t[kTactile];
      const double p = tac.y[k] + tac.y[k + 3];  // finger k's tip and proximal pads
      const double lack = g.tactile_target > 0.0 ? std::clamp(1.0 - p / g.tactile_target, 0.0, 1.0) : 0.0;
      target = -g.tip_press * lack * together;
    }
    t[kTipSurface].y_target[k] = target;
    t[kTipAlignment].rho[k] = g.tip_alignment * near;
    const double f_pad = s.f[GraspTasks::kProximal0 + k];
    t[kProximalAlignment].rho[k] = std::max(g.proximal_alignment * std::sin(pi * f_pad), 0.0);
  }
  t[kJointLimits].rho.setConstant(g.joint_limits);
  t[kTableCollision].rho.setConstant(g.table_collision);
  t[kObjectCollision].rho.setConstant(g.object_collision);
  t[kFingerCollision].rho.setConstant(g.finger_collision);
  t[kPosture].rho.setConstant(g.posture);
  TaskVariable& tac = t[kTactile];
  tac.y_target.setConstant(g.tactile_target);
  for (int k = 0; k < 6; ++k) {
    const int i = k < 3 ? GraspTasks::kTipPad0 + k : GraspTasks::kProximal0 + (k - 3);
    const double ramp = std::clamp(1.0 - s.f[i] / g.tactile_near, 0.0, 1.0);
    tac.rho[k] = have_pressure ? g.tactile * ramp : 0.0;
  }
}

void ReachGraspController::step_into(const Eigen::Ref<const Eigen::VectorXd>& q,
                                     const Eigen::Ref<const Eigen::VectorXd>& dq,
                                     const Eigen::Ref<const Eigen::VectorXd>& pressure,
                                     Eigen::Ref<Eigen::VectorXd> q_next) {
  const int n = tasks_.model().num_joints();
  if (q_next.size() != n) {
    throw std::invalid_argument("q_next has " + std::to_string(q_next.size()) + " entries, expected " +
                                std::to_string(n));
  }
  if (dq.size() != 0 && (dq.size() != n || !dq.allFinite())) {
    throw std::invalid_argument("dq must have " + std::to_string(n) + " finite entries or none");
  }
  // A refused step (bad q or pressure, a non-finite potential, an overflowing step) leaves the
  // tasks, the last step and q_next as they were.
  tasks_.save();
  saved_delta_ = delta_;
  saved_delta_prev_ = delta_prev_;
  const double saved_clamp_scale = clamp_scale_;
  try {
    tasks_.update(q, *potential_, table_z_, pressure);  // checks q and pressure
    blend(pressure.size() != 0);
    if (gains_.dynamic && dq.size() == n) delta_prev_ = dq * gains_.dt;
    solver_.solve(tasks_.tasks(), gains_.W,
                  gains_.dynamic ? Eigen::Ref<const Eigen::VectorXd>(H_)
                                 : Eigen::Ref<const Eigen::VectorXd>(empty_),
                  delta_prev_, delta_);
    clamp_scale_ = StepSolver::clamp_step(delta_, gains_.max_step);
    if (!delta_.allFinite()) {
      throw std::runtime_error(
          "the controller's step is not finite for this q (the tasks' errors or Jacobians "
          "overflowed); the controller and q_next are left as they were");
    }
  } catch (...) {
    tasks_.restore();
    delta_ = saved_delta_;
    delta_prev_ = saved_delta_prev_;
    clamp_scale_ = saved_clamp_scale;
    throw;
  }
  q_next = q + delta_;
  StepSolver::clamp_to_limits(q_next, tasks_.model().lower_limits(), tasks_.model().upper_limits());
  // Without a measured velocity the dynamic form assumes the last step was executed.
  delta_prev_ = q_next - q;
}

Eigen::VectorXd ReachGraspController::step(const Eigen::Ref<const Eigen::VectorXd>& q,
                                           const Eigen::Ref<const Eigen::VectorXd>& dq,
                                           const Eigen::Ref<const Eigen::VectorXd>& pressure) {
  Eigen::VectorXd q_next(tasks_.model().num_joints());
  step_into(q, dq, pressure, q_next);
  return q_next;
}

}  // namespace gpis_grasp::controller
