// The world core: options, bodies, stepping, determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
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

std::string message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(World, DefaultOptionsAreTheGraspsPhysics) {
  const WorldOptions o;
  EXPECT_EQ(o.time_step, 1e-3);
  EXPECT_EQ(o.solver_iterations, 25);
  EXPECT_EQ(o.setpoint_acceleration, 40.0);
  auto w = World::from_urdf_file(kUrdf);
  EXPECT_EQ(w->options().solver_iterations, 25);
  EXPECT_EQ(w->time_step(), 1e-3);
}

TEST(World, BadOptionsAndUrdfsAreNamed) {
  EXPECT_NE(message([] { World::from_urdf_file("/no/such.urdf"); }).find("/no/such.urdf"),
            std::string::npos);
  EXPECT_THROW(World::from_urdf_file("/no/such.urdf"), FileNotFound);
  EXPECT_THROW(World("<robot name='x'><link name='a'/>", WorldOptions()), std::invalid_argument);
  auto bad = [](void (*edit)(WorldOptions&)) {
    WorldOptions o;
    edit(o);
    return message([&] { World::from_urdf_file(kUrdf, o); });
  };
  EXPECT_NE(bad([](WorldOptions& o) { o.time_step = 0.01; }).find("options.time_step"),
            std::string::npos);
  EXPECT_NE(bad([](WorldOptions& o) { o.solver_iterations = 0; }).find("solver_iterations"),
            std::string::npos);
  EXPECT_NE(
      bad([](WorldOptions& o) { o.setpoint_acceleration = 0.0; }).find("setpoint_acceleration"),
      std::string::npos);
  EXPECT_NE(bad([](WorldOptions& o) { o.motor_position_gain = 1.5; }).find("motor_position_gain"),
            std::string::npos);
  EXPECT_NE(bad([](WorldOptions& o) { o.link_friction = -1.0; }).find("link_friction"),
            std::string::npos);
  EXPECT_NE(bad([](WorldOptions& o) {
              o.link_spinning_friction = -0.001;
            }).find("link_spinning_friction"),
            std::string::npos);
  EXPECT_NE(bad([](WorldOptions& o) {
              o.link_spinning_friction = std::nan("");
            }).find("link_spinning_friction"),
            std::string::npos);
  // Non-finite physics would step into all-NaN states.
  EXPECT_NE(bad([](WorldOptions& o) { o.gravity = std::nan(""); }).find("options.gravity"),
            std::string::npos);
  for (double v : {std::nan(""), HUGE_VAL, -HUGE_VAL}) {
    WorldOptions o;
    o.gravity = v;
    EXPECT_THROW(World::from_urdf_file(kUrdf, o), std::invalid_argument) << v;
    o = WorldOptions();
    o.setpoint_acceleration = v;
    EXPECT_THROW(World::from_urdf_file(kUrdf, o), std::invalid_argument) << v;
    o = WorldOptions();
    o.motor_velocity_gain = v;
    EXPECT_THROW(World::from_urdf_file(kUrdf, o), std::invalid_argument) << v;
  }
}

TEST(World, BodiesKeepTheirKindMassAndPose) {
  auto w = World::from_urdf_file(kUrdf);
  const int box = w->add_box(Eigen::Vector3d(0.1, 0.2, 0.3), at(1.0, 0.0, 0.5), 0.0, 0.5);
  const int ball = w->add_sphere(0.05, at(1.0, 1.0, 2.0), 0.3, 0.5);
  const int can = w->add_cylinder(0.03, 0.1, at(-1.0, 1.0, 2.0), 0.2, 0.5);
  Points cube(8, 3);
  for (int i = 0; i < 8; ++i) cube.row(i) << (i & 1) - 0.5, ((i >> 1) & 1) - 0.5, (i >> 2) - 0.5;
  const int hull = w->add_convex_hull(0.1 * cube, at(-1.0, -1.0, 2.0), 0.1, 0.5);
  const int floor = w->add_ground_plane(0.0, 1.0);
  EXPECT_EQ(w->num_bodies(), 5);
  EXPECT_EQ(w->body_kind(box), ShapeKind::Box);
  EXPECT_EQ(w->body_kind(ball), ShapeKind::Sphere);
  EXPECT_EQ(w->body_kind(can), ShapeKind::Cylinder);
  EXPECT_EQ(w->body_kind(hull), ShapeKind::ConvexHull);
  EXPECT_EQ(w->body_kind(floor), ShapeKind::Plane);
  EXPECT_EQ(w->body_mass(ball), 0.3);
  EXPECT_TRUE(matrices_near(w->body_pose(ball).matrix(), at(1.0, 1.0, 2.0).matrix(), 0.0));
  Eigen::Isometry3d T = at(0.3, 0.8, 1.5);
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  w->set_body_pose(ball, T);
  EXPECT_TRUE(matrices_near(w->body_pose(ball).matrix(), T.matrix(), 1e-15));
  EXPECT_TRUE(w->body_linear_velocity(ball).isZero(0.0));
  // A free ball falls: after 0.1 s it has lost g t^2 / 2 (Bullet integrates semi-implicitly:
  // g dt^2 n (n + 1) / 2 for n steps, 0.5 mm more than the continuous value here).
  w->step(100);
  EXPECT_NEAR(w->body_pose(ball).translation().z(), 1.5 - 0.5 * 9.81 * 0.1 * 0.1, 1e-3);
  EXPECT_NEAR(w->time(), 0.1, 1e-12);
  EXPECT_EQ(w->steps(), 100);
}

TEST(World, BadBodiesAreNamed) {
  auto w = World::from_urdf_file(kUrdf);
  EXPECT_NE(message([&] {
              w->add_box(Eigen::Vector3d(0.1, -0.1, 0.1), at(0, 0, 0), 1.0, 0.5);
            }).find("size"),
            std::string::npos);
  EXPECT_THROW(w->add_sphere(HUGE_VAL, at(0, 0, 0), 1.0, 0.5), std::invalid_argument);
  EXPECT_THROW(w->add_cylinder(0.1, HUGE_VAL, at(0, 0, 0), 1.0, 0.5), std::invalid_argument);
  EXPECT_NE(message([&] { w->add_sphere(0.1, at(0, 0, 0), -1.0, 0.5); }).find("mass"),
            std::string::npos);
  EXPECT_NE(message([&] { w->add_sphere(0.1, at(0, 0, 0), 1.0, -0.5); }).find("friction"),
            std::string::npos);
  Eigen::Isometry3d skew = at(0, 0, 0);
  skew.linear()(0, 1) = 0.5;
  EXPECT_NE(message([&] { w->add_sphere(0.1, skew, 1.0, 0.5); }).find("world_T_body"),
            std::string::npos);
  EXPECT_NE(message([&] {
              w->add_convex_hull(Points::Zero(3, 3), at(0, 0, 0), 1.0, 0.5);
            }).find("at least 4"),
            std::string::npos);
  EXPECT_NE(message([&] { w->body_pose(3); }).find("body 3 out of range"), std::string::npos);
  EXPECT_NE(message([&] { w->step(0); }).find("n must be >= 1"), std::string::npos);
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

}  // namespace
}  // namespace gpis_grasp::sim
