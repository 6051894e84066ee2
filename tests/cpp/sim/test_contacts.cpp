// Contacts and tactile pads against hand calculations: forces that balance a weight, a motor's
// torque read on the pad that touches, the soft-finger torsional friction.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "sim/contacts.hpp"
#include "sim/fixtures.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::sim {
namespace {

using gpis_grasp::testing::at;
using gpis_grasp::testing::home;
using gpis_grasp::testing::joint;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::proximal_pad;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();
constexpr double kG = 9.81;

TEST(World, RestingBoxContactForcesSumToItsWeight) {
  auto w = World::from_urdf_file(kUrdf);
  const double top = 0.70;
  w->add_box(Eigen::Vector3d(0.8, 1.2, 0.04), at(0.7, 0.0, top - 0.02), 0.0, 0.8);
  const double m = 1.0;
  const int box =
      w->add_box(Eigen::Vector3d(0.1, 0.08, 0.06), at(0.6, 0.1, top + 0.03 + 0.001), m, 0.8);
  w->step(1000);  // 1 s: drops 1 mm and settles
  double total = 0.0;
  for (const ContactPoint& c : w->contacts())
    if (c.body_a == box || c.body_b == box) total += c.normal_force;
  // At rest the contact impulses balance gravity exactly up to the solver's residual (the default
  // 25 iterations leave it under 0.1 %).
  EXPECT_NEAR(total, m * kG, 1e-3 * m * kG);
  const Eigen::Vector3d f = w->body_contact_force(box);
  EXPECT_TRUE(matrices_near(f, Eigen::Vector3d(0, 0, m * kG), 1e-2));
  EXPECT_NEAR(w->body_pose(box).translation().z(), top + 0.03, 1e-3);  // resting on the top
}

TEST(World, PressureAppearsOnThePadThatTouchesAndNowhereElse) {
  WorldOptions no_gravity;  // so that the torque balance below has the motor on one side only
  no_gravity.gravity = 0.0;
  auto w = World::from_urdf_file(kUrdf, no_gravity);
  w->set_tactile_pads({proximal_pad("finger_12_pad", "finger_12_link"),
                       proximal_pad("finger_13_pad", "finger_13_link"),
                       proximal_pad("finger_22_pad", "finger_22_link"),
                       proximal_pad("finger_23_pad", "finger_23_link"),
                       proximal_pad("thumb_2_pad", "thumb_2_link"),
                       proximal_pad("thumb_3_pad", "thumb_3_link")});
  Eigen::VectorXd q = home(*w);
  w->set_joint_positions(q);
  w->step(1);
  ASSERT_NEAR(w->tactile().pressure.sum(), 0.0, 0.0);  // nothing touches yet
  // A static 2 cm cube 3 mm in front of the proximal pad of finger 1, centred on it.
  const Eigen::Isometry3d world_T_link = w->link_pose(w->link_index("finger_12_link"));
  const double lever = 0.044;  // pad centre above the finger_12 joint, along the link's z
  Eigen::Isometry3d world_T_cube = world_T_link;
  world_T_cube.translation() = world_T_link * Eigen::Vector3d(0.0153 + 0.003 + 0.01, 0.0, lever);
  const int cube = w->add_box(Eigen::Vector3d(0.02, 0.02, 0.02), world_T_cube, 0.0, 0.0);
  // Close finger 1's proximal joint into the cube: the motor saturates at its effort.
  q[joint(*w, "finger_12")] += 0.4;
  w->set_joint_targets(q);
  w->step(600);
  w->step(1);  // tactile() averages over the last step() call: read one settled step
  const TactileReading r = w->tactile();
  ASSERT_EQ(r.pressure.rows(), 6);
  EXPECT_GT(r.pressure.row(0).sum(), 0.01);
  for (int p = 1; p < 6; ++p) EXPECT_EQ(r.pressure.row(p).sum(), 0.0) << "pad " << p;
  // Hand calculation: torque balance about the finger_12 axis, without gravity and without
  // friction (the cube's friction is 0), so the normal forces alone balance the saturated motor:
  // sum_i F_i * z_i = effort, z_i the lever of touch i along the link. The texel binning keeps
  // the force (weights sum to one), so the pad's force is the sum of the touches' forces.
  const double effort = w->effort_limits()[joint(*w, "finger_12")];
  const Eigen::Isometry3d link_T_world = w->link_pose(w->link_index("finger_12_link")).inverse();
  double torque = 0.0, force = 0.0;
  for (const Touch& t : r.touches) {
    torque += t.normal_force * (link_T_world * t.world_p).z();
    force += t.normal_force;
  }
  EXPECT_NEAR(torque, effort, 0.02 * effort);  // 2 %: the solver's residual and a 1 ms lag
  EXPECT_NEAR(r.force[0], force, 0.02 * force);
  ASSERT_FALSE(r.touches.empty());
  const Eigen::Vector3d pad_normal = world_T_link.linear() * Eigen::Vector3d::UnitX();
  for (const Touch& t : r.touches) {
    EXPECT_EQ(t.pad, 0);
    EXPECT_EQ(t.body, cube);
    EXPECT_LT(t.world_n.dot(pad_normal), -0.95);  // the cube's face looks back at the pad
  }
}

// Soft-finger contacts against a hand calculation. A ball rests on the axis of a turntable made of
// one robot link; the turntable jumps to 1 rad/s. A point contact on the axis cannot twist the
// ball (lateral friction at the axis has no lever arm); the links' spinning friction s gives the
// torsional torque s_c m g with s_c = s * mu_ball (the ball's own spinning friction is 0), so
// the ball spins up at alpha = s_c g / (2/5 r^2) until it turns with the plate.
TEST(World, SpinningFrictionTwistsAPointContactAsTheHandCalculationSays) {
  const std::string urdf = R"(<robot name='turntable'>
  <link name='base'/>
  <link name='plate'>
    <inertial><mass value='5'/><inertia ixx='0.1' iyy='0.1' izz='0.1' ixy='0' ixz='0' iyz='0'/></inertial>
    <collision><origin xyz='0 0 -0.01'/><geometry><box size='0.4 0.4 0.02'/></geometry></collision>
  </link>
  <joint name='spin' type='revolute'>
    <parent link='base'/><child link='plate'/><origin xyz='0 0 0.5'/><axis xyz='0 0 1'/>
    <limit lower='-100' upper='100' effort='200' velocity='1'/>
  </joint>
</robot>)";
  const double r = 0.05, mu = 0.8, g = 9.81, s = 0.005;
  auto spin_after = [&](double spinning, double seconds) {
    WorldOptions o;
    o.link_spinning_friction = spinning;
    o.setpoint_acceleration = 1e4;  // the plate is at 1 rad/s within a step or two
    World w(urdf, o);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.0, 0.0, 0.5 + r - 1e-4);
    const int ball = w.add_sphere(r, T, 0.2, mu);
    w.step(300);  // settle on the plate
    w.set_joint_targets(Eigen::VectorXd::Constant(1, 50.0));
    w.step(static_cast<int>(std::lround(seconds / o.time_step)));
    return w.body_angular_velocity(ball).z();
  };
  const double alpha = s * mu * g / (0.4 * r * r);  // 39 rad/s^2
  const double t = 0.012;                           // well before the ball reaches 1 rad/s
  EXPECT_NEAR(spin_after(s, t), alpha * t, 0.02 * alpha * t);  // measured: equal to 5 digits
  EXPECT_NEAR(spin_after(s, 1.0), 1.0, 0.05);                  // then it turns with the plate
  EXPECT_NEAR(spin_after(0.0, 1.0), 0.0, 0.05);                // point contacts: it does not
}

}  // namespace
}  // namespace gpis_grasp::sim
