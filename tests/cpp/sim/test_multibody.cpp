// The robot as a btMultiBody from its description: joints, links, merged bodies, link poses against
// the kinematic model.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "controller/robot_model.hpp"
#include "sim/fixtures.hpp"
#include "sim/multibody.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::sim {
namespace {

using gpis_grasp::testing::at;
using gpis_grasp::testing::home;
using gpis_grasp::testing::joint;
using gpis_grasp::testing::matrices_near;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

// Two branches from the base: a revolute arm with a tool fixed to it (one body, two links), and a
// massless continuous spinner carrying a mimic joint that follows the arm's joint.
const char* kTwoBranches = R"(<robot name='two_branches'>
  <link name='base'>
    <inertial><origin xyz='0 0 0.1'/><mass value='2'/>
      <inertia ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'/></inertial>
  </link>
  <joint name='b' type='revolute'>
    <parent link='base'/><child link='arm'/><origin xyz='0 0 0.5'/><axis xyz='0 0 2'/>
    <limit lower='-1' upper='1' effort='5' velocity='2'/>
  </joint>
  <link name='arm'>
    <inertial><origin xyz='0.1 0 0'/><mass value='1'/>
      <inertia ixx='0.001' iyy='0.001' izz='0.001' ixy='0' ixz='0' iyz='0'/></inertial>
    <collision><geometry><box size='0.3 0.05 0.05'/></geometry></collision>
  </link>
  <joint name='tool_mount' type='fixed'>
    <parent link='arm'/><child link='tool'/><origin xyz='0.2 0 0'/>
  </joint>
  <link name='tool'>
    <inertial><mass value='1'/>
      <inertia ixx='0.001' iyy='0.001' izz='0.001' ixy='0' ixz='0' iyz='0'/></inertial>
    <collision><geometry><sphere radius='0.02'/></geometry></collision>
  </link>
  <joint name='a' type='continuous'>
    <parent link='base'/><child link='spinner'/><origin xyz='0 0.3 0'/><axis xyz='1 0 0'/>
  </joint>
  <link name='spinner'/>
  <joint name='follower' type='revolute'>
    <parent link='spinner'/><child link='leaf'/><axis xyz='0 1 0'/>
    <limit lower='-1' upper='1' effort='3' velocity='1'/>
    <mimic joint='b' multiplier='-2' offset='0.1'/>
  </joint>
  <link name='leaf'/>
  <transmission name='t'><joint name='b'/></transmission>
</robot>)";

TEST(Multibody, ActuatedJointsAndLimitsInTheDescriptionsOrder) {
  const MultibodyLayout m = multibody_layout(robot::parse_urdf(kTwoBranches));
  ASSERT_EQ(m.joint_names, (std::vector<std::string>{"b", "a"}));  // b once, the transmission aside
  EXPECT_EQ(m.lower[0], -1.0);
  EXPECT_EQ(m.upper[0], 1.0);
  EXPECT_EQ(m.lower[1], -INFINITY);  // continuous
  EXPECT_EQ(m.upper[1], INFINITY);
  EXPECT_EQ(m.velocity[0], 2.0);
  EXPECT_EQ(m.effort[0], 5.0);
  EXPECT_EQ(m.velocity[1], 1.0);  // no <limit>: 1 rad/s and 1 N m
  EXPECT_EQ(m.effort[1], 1.0);
}

TEST(Multibody, FixedJointsMergeLinksIntoOneBody) {
  const MultibodyLayout m = multibody_layout(robot::parse_urdf(kTwoBranches));
  EXPECT_EQ(m.link_names, (std::vector<std::string>{"base", "arm", "tool", "spinner", "leaf"}));
  ASSERT_EQ(m.bodies.size(), 4u);  // the base and one per movable joint, the mimic included
  const LinkInfo& tool = m.links[static_cast<std::size_t>(m.link_index.at("tool"))];
  const LinkInfo& arm = m.links[static_cast<std::size_t>(m.link_index.at("arm"))];
  EXPECT_EQ(tool.body, arm.body);
  EXPECT_TRUE(matrices_near(tool.body_T_link.translation(), Eigen::Vector3d(0.2, 0, 0), 0.0));
  const BodyInfo& b = m.bodies[static_cast<std::size_t>(arm.body) + 1];
  EXPECT_EQ(b.joint, "b");
  EXPECT_EQ(b.primary, "arm");
  EXPECT_EQ(b.collisions.size(), 2u);  // the arm's box and the tool's sphere
  // Two 1 kg masses at x = 0.1 and 0.2: 2 kg at 0.15, each 0.05 m off the centre of mass, so the
  // parallel-axis terms add 2 * 1 * 0.05^2 about y and z.
  EXPECT_NEAR(b.mass, 2.0, 1e-15);
  EXPECT_TRUE(matrices_near(b.com, Eigen::Vector3d(0.15, 0, 0), 1e-15));
  EXPECT_TRUE(matrices_near(b.principal, Eigen::Vector3d(0.002, 0.007, 0.007), 1e-12));
  EXPECT_TRUE(matrices_near(b.axis, Eigen::Vector3d::UnitZ(), 0.0));  // normalised
  EXPECT_TRUE(matrices_near(b.parent_T_joint.translation(), Eigen::Vector3d(0, 0, 0.5), 0.0));
  EXPECT_EQ(m.primary_link_of_mb[static_cast<std::size_t>(arm.body) + 1], m.link_index.at("arm"));
  // A massless movable body gets 1 g so that the articulated-body inertia stays regular.
  const LinkInfo& spinner = m.links[static_cast<std::size_t>(m.link_index.at("spinner"))];
  EXPECT_EQ(m.bodies[static_cast<std::size_t>(spinner.body) + 1].mass, 1e-3);
  EXPECT_EQ(m.bodies[0].mass, 2.0);  // the fixed base keeps its own
}

TEST(Multibody, MimicJointsFollowTheirActuatedJoint) {
  const MultibodyLayout m = multibody_layout(robot::parse_urdf(kTwoBranches));
  const LinkInfo& leaf = m.links[static_cast<std::size_t>(m.link_index.at("leaf"))];
  const BodyInfo& f = m.bodies[static_cast<std::size_t>(leaf.body) + 1];
  EXPECT_EQ(f.joint, "follower");
  EXPECT_EQ(f.actuated, 0);  // joint b
  EXPECT_EQ(f.multiplier, -2.0);
  EXPECT_EQ(f.offset, 0.1);
  World w(kTwoBranches);
  ASSERT_EQ(w.num_multibody_links(), 3);
  w.set_joint_positions(Eigen::Vector2d(0.3, 0.2));
  const Eigen::VectorXd all = w.multibody_joint_positions();
  std::vector<double> sorted(all.data(), all.data() + all.size());
  std::sort(sorted.begin(), sorted.end());
  EXPECT_NEAR(sorted[0], -2.0 * 0.3 + 0.1, 1e-15);
  EXPECT_NEAR(sorted[1], 0.2, 1e-15);
  EXPECT_NEAR(sorted[2], 0.3, 1e-15);
}

TEST(Multibody, WorldAndKinematicModelShareOneQOrder) {
  for (const std::string& xml : {std::string(kTwoBranches), robot::read_urdf_file(kUrdf)}) {
    const robot::Description d = robot::parse_urdf(xml);
    const World w(d);
    const controller::RobotModel model = controller::RobotModel::from_description(d);
    EXPECT_EQ(w.joint_names(), model.joint_names());
    EXPECT_EQ(w.joint_names(), d.actuated_names());
  }
  auto w = World::from_urdf_file(kUrdf);
  ASSERT_EQ(w->num_joints(), 14);
  EXPECT_EQ(w->joint_names().front(), "arm_1");
  EXPECT_EQ(w->joint_names()[7], "knuckle");
  EXPECT_EQ(w->num_multibody_links(), 15);  // 14 actuated + the mimic finger_21
  EXPECT_NO_THROW(w->link_index("palm_centre"));
  EXPECT_THROW(w->link_index("nope"), std::invalid_argument);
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
      const double lo = std::max(model.lower_limits()[i], -M_PI),
                   hi = std::min(model.upper_limits()[i], M_PI);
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

}  // namespace
}  // namespace gpis_grasp::sim
