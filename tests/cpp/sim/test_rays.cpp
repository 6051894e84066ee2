// Ray casts: hits on an analytic sphere, misses, robot links, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "sim/fixtures.hpp"
#include "sim/rays.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::sim {
namespace {

using gpis_grasp::testing::at;
using gpis_grasp::testing::home;
using gpis_grasp::testing::joint;
using gpis_grasp::testing::matrices_near;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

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

TEST(World, RaysHitRobotLinksAndNameTheLink) {
  auto w = World::from_urdf_file(kUrdf);  // the arm upright at q = 0
  w->step(1);  // the broadphase learns where the links are in a physics step
  const Eigen::Isometry3d world_T_palm = w->link_pose(w->link_index("palm_link"));
  // The centre of the palm's collision box (urdf/lwa3_sdh.urdf), in world.
  const Eigen::Vector3d p = world_T_palm * Eigen::Vector3d(-0.0095, 0.0, 0.0355);
  Points from(1, 3), to(1, 3);
  from << p.x() + 1.0, p.y(), p.z();
  to << p.x() - 1.0, p.y(), p.z();
  const RayHits h = w->ray_cast(from, to);
  ASSERT_EQ(h.hit[0], 1.0);
  EXPECT_EQ(h.body[0], -1);
  ASSERT_GE(h.link[0], 0);
  // The palm is fixed to arm_7_link: one collider, reported as the link its movable joint moves.
  EXPECT_EQ(w->link_names()[static_cast<std::size_t>(h.link[0])], "arm_7_link");
  EXPECT_GT(h.fraction[0], 0.0);
  EXPECT_LT(h.fraction[0], 0.5);
}

TEST(World, RaysWithMismatchedOrNonFiniteEndsAreRejected) {
  auto w = World::from_urdf_file(kUrdf);
  EXPECT_THROW(w->ray_cast(Points::Zero(2, 3), Points::Zero(3, 3)), std::invalid_argument);
  Points bad = Points::Zero(1, 3);
  bad(0, 1) = std::nan("");
  EXPECT_THROW(w->ray_cast(bad, Points::Zero(1, 3)), std::invalid_argument);
  EXPECT_EQ(w->ray_cast(Points::Zero(0, 3), Points::Zero(0, 3)).hit.size(), 0);
}

}  // namespace
}  // namespace gpis_grasp::sim
