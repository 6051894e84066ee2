// Analytic shape potentials: zero set, sign, far value, derivatives against central differences,
// batching and bad input.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "gpis/shapes.hpp"
#include "test_helpers.hpp"

using gpis_grasp::gpis::BoxPotential;
using gpis_grasp::gpis::CylinderPotential;
using gpis_grasp::gpis::Potential;
using gpis_grasp::gpis::potential_profile;
using gpis_grasp::RowMatrixXd;
using gpis_grasp::gpis::ShapePotential;
using gpis_grasp::gpis::SpherePotential;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

namespace {

const Eigen::Vector3d kCentre(0.5, -0.05, 0.76);

std::vector<std::shared_ptr<ShapePotential>> shapes() {
  const Eigen::Matrix3d R =
      (Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  return {std::make_shared<SpherePotential>(kCentre, 0.045),
          std::make_shared<CylinderPotential>(kCentre, 0.035, 0.12),
          std::make_shared<BoxPotential>(kCentre, Eigen::Vector3d(0.06, 0.06, 0.11)),
          std::make_shared<BoxPotential>(kCentre, Eigen::Vector3d(0.06, 0.04, 0.11), R)};
}

/// Points around the centre within `extent`, including some exactly on the axis / centre.
RowMatrixXd sample_points(std::mt19937_64& gen, double extent) {
  RowMatrixXd x = uniform(gen, 40, 3, -extent, extent);
  x.row(0).setZero();                                // the centre
  x.row(1) << 0.0, 0.0, 0.2;                          // on the axis, above
  x.row(2) << 1e-9, 0.0, -0.03;                       // next to the axis, inside
  for (Eigen::Index i = 0; i < x.rows(); ++i) x.row(i) += kCentre.transpose();
  return x;
}

}  // namespace

TEST(PotentialProfile, IsZeroAtTheSurfaceAndTendsToOne) {
  EXPECT_NEAR(potential_profile(0.0).value, 0.0, 1e-15);
  EXPECT_NEAR(potential_profile(0.0).first, 1.0, 1e-15);
  EXPECT_GT(potential_profile(30.0).value, 1.0 - 1e-12);
  EXPECT_LT(potential_profile(-0.5).value, 0.0);
  EXPECT_LT(potential_profile(-1.9).value, 0.0);
}

TEST(ShapePotentials, ZeroOnTheSurfaceNegativeInsidePositiveOutside) {
  const SpherePotential ball(kCentre, 0.045);
  const CylinderPotential can(kCentre, 0.035, 0.12);
  const BoxPotential box(kCentre, Eigen::Vector3d(0.06, 0.06, 0.11));
  const Eigen::Vector3d c = kCentre;
  auto f = [](const Potential& p, const Eigen::Vector3d& x) {
    RowMatrixXd pts = x.transpose();
    return p.evaluate(pts, false).value[0];
  };
  // On the surface: the sphere exactly; a face centre of can and box up to the log-sum-exp's
  // weight of the neighbouring faces, f ~ 2 (smoothing / scale) exp(-b / smoothing) with b the
  // distance to them (0.03 m for the box: 2.5e-4; 0.03 m below the can's top rim: 1.2e-4).
  EXPECT_NEAR(f(ball, c + 0.045 * Eigen::Vector3d(0.6, 0.0, 0.8)), 0.0, 1e-12);
  EXPECT_NEAR(f(can, c + Eigen::Vector3d(0.0, 0.035, 0.0)), 0.0, 2e-6);  // 0.06 m to the rims
  EXPECT_NEAR(f(can, c + Eigen::Vector3d(0.0, 0.0, 0.06)), 0.0, 2e-4);
  EXPECT_NEAR(f(box, c + Eigen::Vector3d(0.03, 0.0, 0.0)), 0.0, 4e-4);
  EXPECT_NEAR(f(box, c + Eigen::Vector3d(0.0, 0.0, -0.055)), 0.0, 6e-4);
  for (const Potential* p : {static_cast<const Potential*>(&ball), static_cast<const Potential*>(&can),
                             static_cast<const Potential*>(&box)}) {
    EXPECT_LT(f(*p, c), -0.1);
    EXPECT_LT(f(*p, c + Eigen::Vector3d(0.01, 0.01, 0.02)), 0.0);
    EXPECT_GT(f(*p, c + Eigen::Vector3d(0.0, 0.1, 0.0)), 0.3);
    EXPECT_GT(f(*p, c + Eigen::Vector3d(2.0, -1.0, 3.0)), 1.0 - 1e-9);
  }
}

TEST(ShapePotentials, GradientAndHessianMatchCentralDifferences) {
  auto gen = seeded_rng();
  const RowMatrixXd x = sample_points(gen, 0.15);
  // h = 1e-6 m: truncation ~h^2 |f'''| (up to ~1e6 near the 5 mm roundings) and rounding
  // ~1e-16 |grad f| / h stay below the 1e-6 (gradient) and 1e-4 (Hessian) relative tolerances.
  const double h = 1e-6;
  for (const auto& shape : shapes()) {
    const auto base = shape->evaluate(x, true, true);
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      Eigen::Vector3d g_fd;
      Eigen::Matrix3d H_fd;
      for (int k = 0; k < 3; ++k) {
        RowMatrixXd xp = x.row(i), xm = x.row(i);
        xp(0, k) += h;
        xm(0, k) -= h;
        const auto vp = shape->evaluate(xp, true), vm = shape->evaluate(xm, true);
        g_fd[k] = (vp.value[0] - vm.value[0]) / (2 * h);
        H_fd.row(k) = (vp.gradient.row(0) - vm.gradient.row(0)) / (2 * h);
      }
      const Eigen::Vector3d g = base.gradient.row(i).transpose();
      const Eigen::Matrix3d H = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
          base.hessian.row(i).data());
      EXPECT_TRUE(matrices_near(g, g_fd, 1e-6 * (1.0 + g.norm()))) << "point " << i;
      EXPECT_TRUE(matrices_near(H, H_fd, 1e-4 * (1.0 + H.norm()))) << "point " << i;
      EXPECT_TRUE(matrices_near(H, H.transpose(), 1e-12 * (1.0 + H.norm()))) << "symmetric " << i;
    }
  }
}

TEST(ShapePotentials, BatchedEqualsOneByOne) {
  auto gen = seeded_rng();
  const RowMatrixXd x = sample_points(gen, 0.3);
  for (const auto& shape : shapes()) {
    const auto all = shape->evaluate(x, true, true);
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      const auto one = shape->evaluate(x.row(i), true, true);
      EXPECT_EQ(one.value[0], all.value[i]);
      EXPECT_TRUE(matrices_near(one.gradient.row(0), all.gradient.row(i), 0.0));
      EXPECT_TRUE(matrices_near(one.hessian.row(0), all.hessian.row(i), 0.0));
    }
  }
}

TEST(ShapePotentials, GradientIsTheOutwardNormalTimesOneOverScaleOnAFace) {
  const BoxPotential box(kCentre, Eigen::Vector3d(0.06, 0.06, 0.11), Eigen::Matrix3d::Identity(),
                         0.1);
  RowMatrixXd x = (kCentre + Eigen::Vector3d(0.0, 0.03, 0.0)).transpose();
  const auto v = box.evaluate(x, true);
  // Profile slope 1 at u = 0 and |grad d| = 1 on a face centre, up to the log-sum-exp weight
  // 2 exp(-0.03 / 0.005) = 0.5 % of the perpendicular faces.
  EXPECT_TRUE(matrices_near(v.gradient.row(0), Eigen::RowVector3d(0.0, 10.0, 0.0), 0.06));
}

TEST(ShapePotentials, BadArgumentsThrowNamingTheArgument) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto message = [](auto&& make) {
    try {
      make();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([] { SpherePotential(kCentre, 0.0); }).find("radius"), std::string::npos);
  EXPECT_NE(message([] { SpherePotential(kCentre, -1.0); }).find("radius"), std::string::npos);
  EXPECT_NE(message([&] { SpherePotential(kCentre, nan); }).find("radius"), std::string::npos);
  EXPECT_NE(message([&] { SpherePotential(Eigen::Vector3d(nan, 0, 0), 0.1); }).find("centre"),
            std::string::npos);
  EXPECT_NE(message([] { SpherePotential(kCentre, 0.1, 0.0); }).find("scale"), std::string::npos);
  EXPECT_NE(message([] { SpherePotential(kCentre, 0.1, 0.1, -1.0); }).find("smoothing"),
            std::string::npos);
  EXPECT_NE(message([] { CylinderPotential(kCentre, 0.03, 0.0); }).find("height"), std::string::npos);
  EXPECT_NE(message([] { CylinderPotential(kCentre, -0.03, 0.1); }).find("radius"), std::string::npos);
  EXPECT_NE(message([] { BoxPotential(kCentre, Eigen::Vector3d(0.1, 0.0, 0.1)); }).find("size[1]"),
            std::string::npos);
  EXPECT_NE(message([] {
              BoxPotential(kCentre, Eigen::Vector3d(0.1, 0.1, 0.1), 2.0 * Eigen::Matrix3d::Identity());
            }).find("world_R_box"),
            std::string::npos);
  const SpherePotential ball(kCentre, 0.045);
  RowMatrixXd bad(1, 3);
  bad << 0.0, nan, 0.0;
  EXPECT_NE(message([&] { ball.evaluate(bad); }).find("points"), std::string::npos);
}

TEST(ShapePotentials, FarAwayTheyAreOneWithZeroDerivatives) {
  // phi tends to 1: where its exp underflows the derivatives are 0, not inf * 0.
  for (double u : {40.0, 1e160, 1e300, std::numeric_limits<double>::infinity()}) {
    EXPECT_EQ(potential_profile(u).value, 1.0) << u;
    EXPECT_EQ(potential_profile(u).first, 0.0) << u;
    EXPECT_EQ(potential_profile(u).second, 0.0) << u;
  }
  for (const auto& s : shapes()) {
    RowMatrixXd x(4, 3);
    x << 1e300, 0.0, 0.0, 1e200, -1e200, 1e200, 0.0, 0.0, -1e155, 1e3, 2e3, -1e3;
    const auto v = s->evaluate(x, true, true);
    EXPECT_TRUE(matrices_near(v.value, Eigen::VectorXd::Ones(4), 0.0));
    EXPECT_TRUE(matrices_near(v.gradient, RowMatrixXd::Zero(4, 3), 0.0));
    EXPECT_TRUE(matrices_near(v.hessian, RowMatrixXd::Zero(4, 9), 0.0));
  }
}
