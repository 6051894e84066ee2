#pragma once
// Shared gtest helpers: a matrix comparison that prints both sides and their difference.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <random>
#include <sstream>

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

/// A fixed-seed generator: tests are never time-seeded.
inline std::mt19937_64& rng() {
  static std::mt19937_64 gen(1058390);
  return gen;
}

inline Eigen::MatrixXd uniform(Eigen::Index r, Eigen::Index c, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd m(r, c);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng());
  return m;
}

}  // namespace gpis_grasp::testing
