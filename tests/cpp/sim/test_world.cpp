// Sanity checks of the Bullet world against hand calculations and the KDL model.
// GCC 12 with -march=native reports Eigen's masked 512-bit loads of 3-vectors as out-of-bounds
// reads: a known false positive of -Warray-bounds.
#pragma GCC diagnostic ignored "-Warray-bounds"

#include "sim/world.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <string>

#include "controller/robot_model.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::sim {
namespace {

using gpis_grasp::testing::matrices_near;

const std::string kUrdf = std::string(GPIS_GRASP_URDF_DIR) + "/lwa3_sdh.urdf";
constexpr double kG = 9.81;

Eigen::Isometry3d at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

/// The home posture of the Python layer (robot.HOME_POSTURE), in the URDF's joint order.
Eigen::VectorXd home(const World& w) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(w.num_joints());
  const std::map<std::string, double> h = {{"arm_2", -0.4}, {"arm_4", -1.3}, {"arm_6", -1.4},
                                           {"knuckle", M_PI / 3}, {"finger_12", -M_PI / 6},
                                           {"finger_13", M_PI / 6}, {"finger_22", -M_PI / 6},
                                           {"finger_23", M_PI / 6}, {"thumb_2", -M_PI / 6},
                                           {"thumb_3", M_PI / 6}};
  for (int i = 0; i < w.num_joints(); ++i) {
    const auto it = h.find(w.joint_names()[i]);
    if (it != h.end()) q[i] = it->second;
  }
  return q;
}

int joint(const World& w, const std::string& name) {
  for (int i = 0; i < w.num_joints(); ++i)
    if (w.joint_names()[i] == name) return i;
  throw std::invalid_argument(name);
}

/// A proximal-pad layout (robot.md): 14 x 6 texels on x = 0.0155, z 0.0202..0.0676, normal +x.
TactilePadSpec proximal_pad(const std::string& name, const std::string& link) {
  TactilePadSpec s;
  s.name = name;
  s.link = link;
  s.positions.resize(84, 3);
  s.normals.resize(84, 3);
  s.active = Eigen::VectorXd::Ones(84);
  const double ys[6] = {-0.010, -0.006, -0.002, 0.002, 0.006, 0.010};
  for (int r = 0; r < 14; ++r)
    for (int c = 0; c < 6; ++c) {
      s.positions.row(6 * r + c) << 0.0155, ys[c], 0.0202 + r * (0.0676 - 0.0202) / 13;
      s.normals.row(6 * r + c) << 1, 0, 0;
    }
  return s;
}

TEST(World, BuildsTheUrdfJointsAndLinks) {
  auto w = World::from_urdf_file(kUrdf);
  ASSERT_EQ(w->num_joints(), 14);
  EXPECT_EQ(w->joint_names().front(), "arm_1");
  EXPECT_EQ(w->joint_names()[7], "knuckle");
  EXPECT_EQ(w->num_multibody_links(), 15);  // 14 actuated + the mimic finger_21
  EXPECT_NO_THROW(w->link_index("palm_centre"));
  EXPECT_THROW(w->link_index("nope"), std::invalid_argument);
  EXPECT_THROW(World::from_urdf_file("/no/such.urdf"), FileNotFound);
  EXPECT_THROW(World("<robot name='x'><link name='a'/>", WorldOptions()), std::invalid_argument);
  WorldOptions bad;
  bad.time_step = 0.01;
  EXPECT_THROW(World::from_urdf_file(kUrdf, bad), std::invalid_argument);
  WorldOptions bad_spin;
  bad_spin.link_spinning_friction = -0.001;
  EXPECT_THROW(World::from_urdf_file(kUrdf, bad_spin), std::invalid_argument);
  bad_spin.link_spinning_friction = std::nan("");
  EXPECT_THROW(World::from_urdf_file(kUrdf, bad_spin), std::invalid_argument);
  WorldOptions bad_friction;
  bad_friction.link_friction = -1.0;
  EXPECT_THROW(World::from_urdf_file(kUrdf, bad_friction), std::invalid_argument);
  EXPECT_THROW(w->set_joint_targets(Eigen::VectorXd::Zero(3)), std::invalid_argument);
}

TEST(World, LinkPosesEqualKdlForwardKinematicsForRandomQ) {
  auto w = World::from_urdf_file(kUrdf);
  const auto model = controller::RobotModel::from_urdf_file(kUrdf);
  auto ws = model.make_workspace();
  ASSERT_EQ(model.joint_names(), w->joint_names());
  std::mt19937_64 gen(1058390);
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd q(14);
    for (int i = 0; i < 14; ++i) {
      const double lo = std::max(model.lower_limits()[i], -M_PI), hi = std::min(model.upper_limits()[i], M_PI);
      q[i] = std::uniform_real_distribution<double>(lo, hi)(gen);
    }
    w->set_joint_positions(q);
    model.update(q, ws);
    for (const std::string& link : w->link_names()) {
      const Eigen::Matrix4d bullet = w->link_pose(w->link_index(link)).matrix();
      const Eigen::Matrix4d kdl = model.world_T_frame(ws, model.frame_index(link)).matrix();
      // Both are exact compositions of the same transforms; 1e-9 m / rad allows the rounding of
      // ~15 chained products and of Bullet's quaternion round trip.
      EXPECT_TRUE(matrices_near(bullet, kdl, 1e-9)) << link << " at trial " << trial;
    }
  }
}

TEST(World, RestingBoxContactForcesSumToItsWeight) {
  auto w = World::from_urdf_file(kUrdf);
  const double top = 0.70;
  w->add_box(Eigen::Vector3d(0.8, 1.2, 0.04), at(0.7, 0.0, top - 0.02), 0.0, 0.8);
  const double m = 1.0;
  const int box = w->add_box(Eigen::Vector3d(0.1, 0.08, 0.06), at(0.6, 0.1, top + 0.03 + 0.001), m, 0.8);
  w->step(1000);  // 1 s: drops 1 mm and settles
  double total = 0.0;
  for (const ContactPoint& c : w->contacts())
    if (c.body_a == box || c.body_b == box) total += c.normal_force;
  // At rest the contact impulses balance gravity exactly up to the solver's residual (50
  // iterations leave well under 0.1 %).
  EXPECT_NEAR(total, m * kG, 1e-3 * m * kG);
  const Eigen::Vector3d f = w->body_contact_force(box);
  EXPECT_TRUE(matrices_near(f, Eigen::Vector3d(0, 0, m * kG), 1e-2));
  EXPECT_NEAR(w->body_pose(box).translation().z(), top + 0.03, 1e-3);  // resting on the top
}

TEST(World, MotorsTrackTargetsWithinVelocityEffortAndPositionLimits) {
  auto w = World::from_urdf_file(kUrdf);
  w->set_joint_positions(home(*w));
  const int f12 = joint(*w, "finger_12"), a4 = joint(*w, "arm_4");
  Eigen::VectorXd target = home(*w);
  target[f12] = 3.0;   // beyond the upper limit pi/2
  target[a4] = -0.3;   // a 1 rad step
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

TEST(World, SameCommandsGiveBitIdenticalStates) {
  auto run = [] {
    auto w = World::from_urdf_file(kUrdf);
    w->add_box(Eigen::Vector3d(0.8, 1.2, 0.04), at(0.7, 0.0, 0.68), 0.0, 0.8);
    const int ball = w->add_sphere(0.045, at(0.5, 0.0, 0.75), 0.12, 0.8);
    Eigen::VectorXd q = home(*w);
    w->set_joint_positions(q);
    for (int k = 0; k < 50; ++k) {
      q[1] += 0.004;
      q[3] -= 0.003;
      w->set_joint_targets(q);
      w->step(10);
    }
    Eigen::VectorXd state(17);
    state << w->joint_positions(), w->body_pose(ball).translation();
    return state;
  };
  const Eigen::VectorXd a = run(), b = run();
  EXPECT_TRUE(matrices_near(a, b, 0.0));
}

TEST(World, RaysHitTheSphereOnItsSurface) {
  auto w = World::from_urdf_file(kUrdf);
  const Eigen::Vector3d c(0.6, 0.1, 0.9);
  const double r = 0.05;
  const int s = w->add_sphere(r, at(c.x(), c.y(), c.z()), 0.0, 0.5);
  Points from(3, 3), to(3, 3);
  from << 1.5, 0.1, 0.9, 1.5, 0.12, 0.91, 1.5, 0.5, 0.9;
  to << 0.0, 0.1, 0.9, 0.0, 0.12, 0.91, 0.0, 0.5, 0.9;
  const RayHits h = w->ray_cast(from, to);
  EXPECT_EQ(h.hit[0], 1.0);
  EXPECT_EQ(h.body[0], s);
  EXPECT_TRUE(matrices_near(h.world_p.row(0), Eigen::RowVector3d(c.x() + r, c.y(), c.z()), 1e-6));
  EXPECT_NEAR((h.world_p.row(1).transpose() - c).norm(), r, 1e-6);
  EXPECT_TRUE(matrices_near(h.world_n.row(0), Eigen::RowVector3d(1, 0, 0), 1e-6));
  EXPECT_EQ(h.hit[2], 0.0);
  EXPECT_EQ(h.body[2], -1);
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
  const double t = 0.012;                            // well before the ball reaches 1 rad/s
  EXPECT_NEAR(spin_after(s, t), alpha * t, 0.02 * alpha * t);  // measured: equal to 5 digits
  EXPECT_NEAR(spin_after(s, 1.0), 1.0, 0.05);      // then it turns with the plate
  EXPECT_NEAR(spin_after(0.0, 1.0), 0.0, 0.05);    // point contacts: it does not
}
}  // namespace
}  // namespace gpis_grasp::sim
