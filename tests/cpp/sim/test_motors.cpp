// Joint motors: the set-point profile, tracking within the URDF limits, mimic joints.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "sim/fixtures.hpp"
#include "sim/world.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::sim {
namespace {

using gpis_grasp::testing::at;
using gpis_grasp::testing::home;
using gpis_grasp::testing::joint;
using gpis_grasp::testing::matrices_near;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

TEST(World, MotorsTrackTargetsWithinVelocityEffortAndPositionLimits) {
  auto w = World::from_urdf_file(kUrdf);
  w->set_joint_positions(home(*w));
  const int f12 = joint(*w, "finger_12"), a4 = joint(*w, "arm_4");
  Eigen::VectorXd target = home(*w);
  target[f12] = 3.0;  // beyond the upper limit pi/2
  target[a4] = -0.3;  // a 1 rad step
  w->set_joint_targets(target);
  const Eigen::VectorXd vmax = w->velocity_limits(), emax = w->effort_limits();
  double peak_ratio = 0.0, torque_ratio = 0.0;
  for (int k = 0; k < 2000; ++k) {  // 2.09 rad at 1.5 rad/s plus ramps: about 1.55 s
    w->step(1);
    const Eigen::VectorXd v = w->joint_velocities(), t = w->joint_motor_torques();
    for (int i = 0; i < 14; ++i) {
      peak_ratio = std::max(peak_ratio, std::abs(v[i]) / vmax[i]);
      torque_ratio = std::max(torque_ratio, std::abs(t[i]) / emax[i]);
    }
  }
  const Eigen::VectorXd q = w->joint_positions();
  // The set point moves at the velocity limit; the stiff motor follows it with a small lag, so
  // the velocity may exceed the limit by a few per cent while catching up.
  EXPECT_LE(peak_ratio, 1.05);
  EXPECT_LE(torque_ratio, 1.0 + 1e-9);  // the motor impulse is clamped to effort * dt
  EXPECT_LE(q[f12], M_PI / 2 + 1e-3);   // the target was clipped; limits are constraints
  EXPECT_NEAR(q[f12], M_PI / 2, 1e-2);
  EXPECT_NEAR(q[a4], -0.3, 1e-2);
  EXPECT_NEAR(w->joint_setpoints()[f12], M_PI / 2, 1e-12);
}

TEST(World, MimicJointFollowsTheKnuckle) {
  auto w = World::from_urdf_file(kUrdf);
  w->set_joint_positions(home(*w));
  Eigen::VectorXd target = home(*w);
  const int kn = joint(*w, "knuckle");
  target[kn] = 0.2;
  w->set_joint_targets(target);
  w->step(1500);
  const Eigen::VectorXd all = w->multibody_joint_positions();
  // The multibody has one joint more than q (finger_21): exactly two joints sit at 0.2 rad.
  int matches = 0;
  for (int i = 0; i < all.size(); ++i) matches += std::abs(all[i] - 0.2) < 5e-3;
  EXPECT_EQ(matches, 2);  // the knuckle and its mimic both at 0.2 rad
  EXPECT_NEAR(w->joint_positions()[kn], 0.2, 5e-3);
}

TEST(World, SetPointsFollowATrapezoidBoundedByAccelerationAndVelocity) {
  WorldOptions o;
  o.setpoint_acceleration = 20.0;
  auto w = World::from_urdf_file(kUrdf, o);
  const Eigen::VectorXd q0 = home(*w);
  w->set_joint_positions(q0);
  EXPECT_TRUE(matrices_near(w->joint_setpoints(), q0, 0.0));
  const int f12 = joint(*w, "finger_12");
  Eigen::VectorXd target = q0;
  target[f12] += 1.0;  // 1 rad at vmax 1.5 rad/s (robot.md), a = 20 rad/s^2: 75 ms ramps
  w->set_joint_targets(target);
  const double dt = w->time_step(), vmax = w->velocity_limits()[f12];
  double s_prev = q0[f12], v_prev = 0.0, v_peak = 0.0;
  int arrived = -1;
  for (int k = 0; k < 1000; ++k) {
    w->step(1);
    const double s = w->joint_setpoints()[f12], v = (s - s_prev) / dt;
    // Velocity within its limit; acceleration within the option's, except on the step that lands
    // exactly on the target (it stops there without overshoot).
    EXPECT_LE(std::abs(v), vmax * (1 + 1e-12)) << "step " << k;
    if (s != target[f12]) {
      EXPECT_LE(std::abs(v - v_prev), 20.0 * dt * (1 + 1e-9)) << "step " << k;
    }
    EXPECT_LE(s, target[f12]) << "step " << k;
    if (arrived < 0 && s == target[f12]) arrived = k;
    v_peak = std::max(v_peak, v);
    s_prev = s;
    v_prev = v;
  }
  EXPECT_NEAR(v_peak, vmax, 1e-9);  // the cruise phase is reached
  // 1 rad: 2 ramps of vmax / a and a cruise of (1 - vmax^2 / a) / vmax, about 742 ms in all.
  const double expected = 2 * vmax / 20.0 + (1.0 - vmax * vmax / 20.0) / vmax;
  EXPECT_NEAR(arrived * dt, expected, 0.01);
  // The other joints' set points never moved.
  Eigen::VectorXd others = w->joint_setpoints() - q0;
  others[f12] = 0.0;
  EXPECT_TRUE(others.isZero(0.0));
  EXPECT_THROW(w->set_joint_positions(Eigen::VectorXd::Zero(3)), std::invalid_argument);
  EXPECT_THROW(w->set_joint_targets(Eigen::VectorXd::Zero(3)), std::invalid_argument);
  Eigen::VectorXd nan_target = q0;
  nan_target[2] = std::nan("");
  EXPECT_THROW(w->set_joint_targets(nan_target), std::invalid_argument);
}

}  // namespace
}  // namespace gpis_grasp::sim
