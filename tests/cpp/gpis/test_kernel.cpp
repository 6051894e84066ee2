// Kernel derivatives against central differences, and the paper's squared-exponential formulas.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "gpis/kernel.hpp"
#include "test_helpers.hpp"

using namespace gpis_grasp::gpis;
using gpis_grasp::RowMatrixXd;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

namespace {

std::vector<Kernel> all_kernels() {
  return {SquaredExponential(0.3, 1.7), ThinPlate(2.0, 0.8), Matern52(0.4, 1.3)};
}

double phi(const Kernel& k, const Eigen::Vector3d& d) { return k.radial(d.squaredNorm()).g0; }

Eigen::Vector3d grad_phi(const Kernel& k, const Eigen::Vector3d& d) {
  return k.radial(d.squaredNorm()).g1 * d;
}

Eigen::Matrix3d hess_phi(const Kernel& k, const Eigen::Vector3d& d) {
  const Radial g = k.radial(d.squaredNorm());
  return g.g1 * Eigen::Matrix3d::Identity() + g.g2 * d * d.transpose();
}

// Third derivative contracted with a direction v: sum_c T_abc v_c.
Eigen::Matrix3d third_phi_dot(const Kernel& k, const Eigen::Vector3d& d, const Eigen::Vector3d& v) {
  const Radial g = k.radial(d.squaredNorm());
  const double dv = d.dot(v);
  return g.g2 * (Eigen::Matrix3d::Identity() * dv + d * v.transpose() + v * d.transpose()) +
         g.g3 * dv * d * d.transpose();
}

}  // namespace

TEST(Kernel, FirstDerivativeMatchesCentralDifferences) {
  auto gen = seeded_rng();
  // Step 1e-6 on O(1) functions: truncation O(h^2) = 1e-12, rounding O(eps / h) = 1e-10.
  const double h = 1e-6;
  for (const Kernel& k : all_kernels()) {
    for (int t = 0; t < 20; ++t) {
      const Eigen::Vector3d d = uniform(gen, 3, 1, -0.6, 0.6);
      Eigen::Vector3d fd;
      for (int a = 0; a < 3; ++a) {
        Eigen::Vector3d e = Eigen::Vector3d::Unit(a) * h;
        fd(a) = (phi(k, d + e) - phi(k, d - e)) / (2 * h);
      }
      EXPECT_TRUE(matrices_near(grad_phi(k, d), fd, 1e-8)) << k.name();
    }
  }
}

TEST(Kernel, SecondDerivativeMatchesCentralDifferences) {
  auto gen = seeded_rng();
  const double h = 1e-6;
  for (const Kernel& k : all_kernels()) {
    for (int t = 0; t < 20; ++t) {
      const Eigen::Vector3d d = uniform(gen, 3, 1, -0.6, 0.6);
      Eigen::Matrix3d fd;
      for (int a = 0; a < 3; ++a) {
        Eigen::Vector3d e = Eigen::Vector3d::Unit(a) * h;
        fd.col(a) = (grad_phi(k, d + e) - grad_phi(k, d - e)) / (2 * h);
      }
      // Derivatives of order 2 scale like variance / l^2 ~ 10: allow 1e-7.
      EXPECT_TRUE(matrices_near(hess_phi(k, d), fd, 1e-7)) << k.name();
    }
  }
}

TEST(Kernel, ThirdDerivativeMatchesCentralDifferences) {
  auto gen = seeded_rng();
  const double h = 1e-6;
  for (const Kernel& k : all_kernels()) {
    for (int t = 0; t < 20; ++t) {
      const Eigen::Vector3d d = uniform(gen, 3, 1, -0.6, 0.6);
      const Eigen::Vector3d v = uniform(gen, 3, 1, -1, 1);
      const Eigen::Matrix3d fd = (hess_phi(k, d + h * v) - hess_phi(k, d - h * v)) / (2 * h);
      // Third derivatives reach variance / l^3 ~ 60: allow 1e-6.
      EXPECT_TRUE(matrices_near(third_phi_dot(k, d, v), fd, 1e-6)) << k.name();
    }
  }
}

TEST(Kernel, SquaredExponentialMatchesThePapersCovariances) {
  // Paper section II-C with the corrected denominator: d^2 k / dx_i dx_j has sigma_w^4 below.
  const double sw = 0.3, sp2 = 1.7;
  const Kernel k = SquaredExponential(sw, sp2);
  const Eigen::Vector3d xi(0.1, -0.2, 0.05), xj(-0.15, 0.1, 0.2);
  const Eigen::Vector3d d = xi - xj;
  const double kg = sp2 * std::exp(-d.squaredNorm() / (2 * sw * sw));
  Eigen::Matrix<double, 4, 4> block;
  covariance_block(k.radial(d.squaredNorm()), d.data(), 3, true, true, block.data(), 4);
  EXPECT_NEAR(block(0, 0), kg, 1e-15);
  for (int b = 0; b < 3; ++b) EXPECT_NEAR(block(0, 1 + b), d(b) * kg / (sw * sw), 1e-14);
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      const double expected = ((a == b ? sw * sw : 0.0) - d(a) * d(b)) * kg / std::pow(sw, 4);
      EXPECT_NEAR(block(1 + a, 1 + b), expected, 1e-13);
    }
  }
}

TEST(Kernel, LengthScaleDerivativeMatchesCentralDifferences) {
  auto gen = seeded_rng();
  // d/dlog(l) of the value, value-gradient and gradient-gradient covariances.
  const double h = 1e-6;
  for (const Kernel& k : all_kernels()) {
    for (int t = 0; t < 10; ++t) {
      const Eigen::Vector3d d = uniform(gen, 3, 1, -0.6, 0.6);
      Eigen::Matrix4d analytic, plus, minus;
      covariance_block(k.radial_dlog_length_scale(d.squaredNorm()), d.data(), 3, true, true,
                       analytic.data(), 4);
      const double l = k.length_scale();
      const Kernel kp = k.with_parameters(l * std::exp(h), k.variance());
      const Kernel km = k.with_parameters(l * std::exp(-h), k.variance());
      covariance_block(kp.radial(d.squaredNorm()), d.data(), 3, true, true, plus.data(), 4);
      covariance_block(km.radial(d.squaredNorm()), d.data(), 3, true, true, minus.data(), 4);
      EXPECT_TRUE(matrices_near(analytic, (plus - minus) / (2 * h), 1e-7)) << k.name();
    }
  }
}

TEST(Kernel, JointCovarianceIsSymmetricPositiveSemidefinite) {
  auto gen = seeded_rng();
  for (const Kernel& k : all_kernels()) {
    const Eigen::MatrixXd pts = uniform(gen, 12, 3, -0.5, 0.5);
    const Eigen::MatrixXd K = k.joint_covariance(pts, true);
    EXPECT_TRUE(matrices_near(K, K.transpose(), 1e-12)) << k.name();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(K);
    EXPECT_GE(es.eigenvalues().minCoeff(), -1e-9 * es.eigenvalues().maxCoeff()) << k.name();
  }
}

TEST(Kernel, VectorisedRadialEqualsScalar) {
  auto gen = seeded_rng();
  for (const Kernel& k : all_kernels()) {
    Eigen::VectorXd r2 = uniform(gen, 33, 1, 0.0, 0.5);
    r2(0) = 0.0;
    r2(1) = 1e-20;
    Eigen::VectorXd g0(33), g1(33), g2(33), g3(33);
    k.radial(r2.data(), 33, g0.data(), g1.data(), g2.data(), g3.data());
    for (int i = 0; i < 33; ++i) {
      const Radial g = k.radial(r2(i));
      EXPECT_NEAR(g0(i), g.g0, 1e-14 * (1 + std::abs(g.g0)));
      EXPECT_NEAR(g1(i), g.g1, 1e-13 * (1 + std::abs(g.g1)));
      EXPECT_NEAR(g2(i), g.g2, 1e-12 * (1 + std::abs(g.g2)));
      EXPECT_NEAR(g3(i), g.g3, 1e-12 * (1 + std::abs(g.g3)));
    }
  }
}

TEST(Kernel, RejectsNonPositiveHyperparameters) {
  EXPECT_THROW(SquaredExponential(0.0), std::invalid_argument);
  EXPECT_THROW(Matern52(-1.0), std::invalid_argument);
  EXPECT_THROW(ThinPlate(1.0, std::nan("")), std::invalid_argument);
}

TEST(Kernel, FarFieldUnderflowsToZeroInsteadOfOverflowing) {
  // Beyond where exp underflows every radial function is 0, scalar and vectorised alike (Eigen's
  // vectorised exp alone would give about 5.6e-309 there, which powers of d then blow up).
  for (const Kernel& k : {Kernel(SquaredExponential(0.3, 1.7)), Kernel(Matern52(0.4, 1.3))}) {
    const std::vector<double> r2{1e6, 1e100, 1e200, 1e306, 1e308, 1.7e308};
    const Eigen::Index n = static_cast<Eigen::Index>(r2.size());
    Eigen::ArrayXd g0(n), g1(n), g2(n), g3(n);
    k.radial(r2.data(), n, g0.data(), g1.data(), g2.data(), g3.data());
    for (Eigen::Index i = 0; i < n; ++i) {
      const Radial g = k.radial(r2[static_cast<std::size_t>(i)]);
      const Radial h = k.radial_dlog_length_scale(r2[static_cast<std::size_t>(i)]);
      for (double v : {g.g0, g.g1, g.g2, g.g3, h.g0, h.g1, h.g2, g0[i], g1[i], g2[i], g3[i]}) {
        EXPECT_EQ(v, 0.0) << k.name() << " at r2 = " << r2[static_cast<std::size_t>(i)];
      }
    }
  }
  // Just inside the vectorised exp's range the values are what they always were.
  const Kernel se = SquaredExponential(1.0);
  const double r2 = 2.0 * 709.0;
  double g0, g1, g2;
  se.radial(&r2, 1, &g0, &g1, &g2, nullptr);
  EXPECT_GT(g0, 0.0);
  EXPECT_NEAR(g0 / se.radial(r2).g0, 1.0, 1e-12);
}

TEST(Kernel, ThinPlateRangeIsRelativeToItsRadius) {
  EXPECT_EQ(ThinPlate(2.0).max_coordinate(), 2e49);
  EXPECT_TRUE(std::isinf(SquaredExponential(0.3).max_coordinate()));
  EXPECT_TRUE(std::isinf(Matern52(0.3).max_coordinate()));
  EXPECT_TRUE(std::isinf(ThinPlate(2.0).far_squared_distance()));
  // Beyond the far distance the vectorised radial functions are exact zeros.
  for (const Kernel& k : {Kernel(SquaredExponential(0.3)), Kernel(Matern52(0.4))}) {
    const double r2 = k.far_squared_distance();
    double g0, g1, g2, g3;
    k.radial(&r2, 1, &g0, &g1, &g2, &g3);
    EXPECT_EQ(g0, 0.0) << k.name();
    EXPECT_EQ(g1, 0.0) << k.name();
    EXPECT_EQ(g2, 0.0) << k.name();
    EXPECT_EQ(g3, 0.0) << k.name();
  }
}
