#pragma once
// Shared gtest helpers: a matrix comparison that prints both sides and their difference, seeded
// generators, the project's robot description and its home posture.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <sstream>
#include <string>

namespace gpis_grasp::testing {

/// Passes when |a - b| <= atol + rtol |b| elementwise; otherwise prints a, b and a - b.
template <class A, class B>
::testing::AssertionResult matrices_near(const Eigen::MatrixBase<A>& a,
                                         const Eigen::MatrixBase<B>& b, double atol,
                                         double rtol = 0.0) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure() << "shapes differ: (" << a.rows() << ", " << a.cols()
                                         << ") vs (" << b.rows() << ", " << b.cols() << ")";
  }
  const Eigen::MatrixXd ad = a.template cast<double>(), bd = b.template cast<double>();
  const Eigen::ArrayXXd err = (ad - bd).array().abs();
  const Eigen::ArrayXXd tol = atol + rtol * bd.array().abs();
  if ((err <= tol).all() && ad.allFinite()) return ::testing::AssertionSuccess();
  std::ostringstream os;
  Eigen::IOFormat fmt(8, 0, ", ", "\n", "[", "]");
  os << "max |a - b| = " << err.maxCoeff() << " (atol " << atol << ", rtol " << rtol << ")\n"
     << "a =\n"
     << ad.format(fmt) << "\nb =\n"
     << bd.format(fmt) << "\na - b =\n"
     << (ad - bd).format(fmt);
  return ::testing::AssertionFailure() << os.str();
}

/// The tests' fixed seed: never time-seeded.
constexpr std::uint64_t kSeed = 1058390;

/// A generator of the test's own, so that its inputs do not depend on which tests ran before it.
inline std::mt19937_64 seeded_rng(std::uint64_t seed = kSeed) { return std::mt19937_64(seed); }

/// An r x c matrix of independent uniform draws in [lo, hi).
inline Eigen::MatrixXd uniform(std::mt19937_64& gen, Eigen::Index r, Eigen::Index c, double lo,
                               double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd m(r, c);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(gen);
  return m;
}

/// The robot description the project writes itself (urdf/lwa3_sdh.urdf).
inline std::string lwa3_sdh_urdf() { return std::string(GPIS_GRASP_URDF_DIR) + "/lwa3_sdh.urdf"; }

/// The home posture of the Python layer (robot.HOME_POSTURE) in the LWA3 + SDH's q order: arm
/// bent over the table, hand open in the tripod.
inline Eigen::VectorXd lwa3_sdh_home() {
  const double pi = 3.14159265358979323846;
  Eigen::VectorXd q(14);
  q << 0.0, -0.4, 0.0, -1.3, 0.0, -1.4, 0.0, pi / 3, -pi / 6, pi / 6, -pi / 6, pi / 6, -pi / 6,
      pi / 6;
  return q;
}

}  // namespace gpis_grasp::testing
