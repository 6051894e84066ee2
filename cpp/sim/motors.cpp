// Joint motors: the motors and limit constraints of the multibody, the set-point profile that
// drives them, and the joint-space state and commands of the World.
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace gpis_grasp::sim {

void add_motors(World::Impl& m, double time_step) {
  const int nl = m.mb->getNumLinks();
  const double dt = time_step;
  for (int i = 0; i < nl; ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    const double max_impulse = b.effort * dt;
    auto motor = std::make_unique<btMultiBodyJointMotor>(m.mb.get(), i, 0.0, max_impulse);
    motor->setPositionTarget(0.0, m.kp);
    motor->setVelocityTarget(0.0, m.kd);
    m.world->addMultiBodyConstraint(motor.get());
    m.motors.push_back(std::move(motor));
    if (std::isfinite(b.lower) && std::isfinite(b.upper)) {
      m.limits.push_back(
          std::make_unique<btMultiBodyJointLimitConstraint>(m.mb.get(), i, b.lower, b.upper));
    } else {
      m.limits.push_back(nullptr);
    }
    m.limit_active.push_back(0);
  }
}

void World::Impl::apply_setpoints() {
  for (int i = 0; i < mb->getNumLinks(); ++i) {
    const BodyInfo& b = bodies[i + 1];
    if (b.actuated < 0) continue;
    const double s = b.multiplier * setpoint[b.actuated] + b.offset;
    const double v = b.multiplier * setpoint_velocity[b.actuated];
    motors[i]->setPositionTarget(s, kp);
    motors[i]->setVelocityTarget(v, kd);
  }
}

// Trapezoidal set-point profile: the motors are never asked to move faster than the URDF allows,
// nor to accelerate faster than `acc` (a step target would jerk the whole arm).
void World::Impl::advance_setpoints(double dt, double acc) {
  const int njoints = static_cast<int>(joint_names.size());
  for (int j = 0; j < njoints; ++j) {
    const double err = target[j] - setpoint[j];
    double& v = setpoint_velocity[j];
    // Fastest velocity from which the profile can still stop at the target.
    const double v_stop = std::sqrt(2.0 * acc * std::abs(err));
    const double v_want = std::copysign(std::min(velocity[j], v_stop), err);
    v += std::clamp(v_want - v, -acc * dt, acc * dt);
    double step = v * dt;
    if ((err >= 0 && step > err) || (err <= 0 && step < err)) {  // arrive without overshoot
      step = err;
      v = err / dt;
    }
    setpoint[j] += step;
  }
}

void World::Impl::update_limits() {
  constexpr double kLimitBand = 0.05;  // rad (or m); a joint moves <= 0.002 per 1 ms step
  for (int i = 0; i < mb->getNumLinks(); ++i) {
    if (!limits[static_cast<std::size_t>(i)]) continue;
    const BodyInfo& b = bodies[static_cast<std::size_t>(i) + 1];
    const double q = mb->getJointPos(i);
    const bool near = q < b.lower + kLimitBand || q > b.upper - kLimitBand;
    char& active = limit_active[static_cast<std::size_t>(i)];
    if (near && !active) world->addMultiBodyConstraint(limits[static_cast<std::size_t>(i)].get());
    if (!near && active)
      world->removeMultiBodyConstraint(limits[static_cast<std::size_t>(i)].get());
    active = near;
  }
}

namespace {
void check_q(const Eigen::Ref<const Eigen::VectorXd>& q, int n, const char* name) {
  if (q.size() != n)
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(q.size()) +
                                " entries, expected " + std::to_string(n));
  if (!q.allFinite()) throw std::invalid_argument(std::string(name) + " has non-finite entries");
}
}  // namespace

void World::set_joint_positions(const Eigen::Ref<const Eigen::VectorXd>& q) {
  Impl& m = *impl_;
  check_q(q, num_joints(), "q");
  const Eigen::VectorXd qc = q.cwiseMax(m.lower).cwiseMin(m.upper);
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    const double qi = b.actuated < 0 ? 0.0 : b.multiplier * qc[b.actuated] + b.offset;
    m.mb->setJointPos(i, qi);
    m.mb->setJointVel(i, 0.0);
  }
  m.target = qc;
  m.setpoint = qc;
  m.setpoint_velocity = Eigen::VectorXd::Zero(qc.size());
  m.apply_setpoints();
  m.forward_kinematics();
}

void World::set_joint_targets(const Eigen::Ref<const Eigen::VectorXd>& q_target) {
  check_q(q_target, num_joints(), "q_target");
  impl_->target = q_target.cwiseMax(impl_->lower).cwiseMin(impl_->upper);
}

Eigen::VectorXd World::joint_setpoints() const { return impl_->setpoint; }

Eigen::VectorXd World::joint_positions() const {
  const Impl& m = *impl_;
  Eigen::VectorXd q(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated])
      q[b.actuated] = m.mb->getJointPos(i);
  }
  return q;
}

Eigen::VectorXd World::joint_velocities() const {
  const Impl& m = *impl_;
  Eigen::VectorXd v(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated])
      v[b.actuated] = m.mb->getJointVel(i);
  }
  return v;
}

Eigen::VectorXd World::multibody_joint_positions() const {
  const Impl& m = *impl_;
  Eigen::VectorXd q(m.mb->getNumLinks());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) q[i] = m.mb->getJointPos(i);
  return q;
}

Eigen::VectorXd World::joint_motor_torques() const {
  const Impl& m = *impl_;
  Eigen::VectorXd t = Eigen::VectorXd::Zero(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated])
      t[b.actuated] = m.motors[i]->getAppliedImpulse(0) / options_.time_step;
  }
  return t;
}

}  // namespace gpis_grasp::sim
