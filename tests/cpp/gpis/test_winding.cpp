// Generalised winding numbers of oriented point clouds: inside and outside a sampled sphere, the
// wall of a hollow ball (points facing both ways), the direct sum term by term, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "gpis/winding.hpp"

using gpis_grasp::RowMatrixXd;
using gpis_grasp::gpis::winding_numbers;

namespace {

/// n points of a Fibonacci lattice on the sphere of radius r about the origin (outward unit
/// normals in `normals`, each point's share of the area in `areas`).
RowMatrixXd sphere(int n, double r, RowMatrixXd& normals, Eigen::VectorXd& areas) {
  RowMatrixXd p(n, 3);
  normals.resize(n, 3);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n;
    const double s = std::sqrt(1.0 - z * z);
    normals.row(i) << s * std::cos(golden * i), s * std::sin(golden * i), z;
    p.row(i) = r * normals.row(i);
  }
  areas = Eigen::VectorXd::Constant(n, 4.0 * M_PI * r * r / n);
  return p;
}

}  // namespace

TEST(Winding, OneInsideASampledSphereAndZeroOutside) {
  RowMatrixXd n;
  Eigen::VectorXd a;
  const RowMatrixXd p = sphere(4000, 0.3, n, a);
  RowMatrixXd q(6, 3);
  q << 0, 0, 0, 0.1, -0.05, 0.2, 0.27, 0, 0, 0.33, 0, 0, 0, 0.6, 0, -2, 1, 0.5;
  const Eigen::VectorXd w = winding_numbers(p, n, a, q);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(w[j], 1.0, 2e-3) << "inside, query " << j;
  for (int j = 3; j < 6; ++j) EXPECT_NEAR(w[j], 0.0, 2e-3) << "outside, query " << j;
}

TEST(Winding, TheWallOfAHollowBallIsInsideAndItsHollowOutside) {
  // outer surface facing out, inner surface facing in (towards the hollow): the points of the
  // inner wall face away from those of the outer, as across a thin plate
  RowMatrixXd n_out, n_in;
  Eigen::VectorXd a_out, a_in;
  const RowMatrixXd outer = sphere(4000, 0.3, n_out, a_out);
  const RowMatrixXd inner = sphere(3000, 0.25, n_in, a_in);
  RowMatrixXd p(7000, 3), n(7000, 3);
  p << outer, inner;
  n << n_out, -n_in;
  Eigen::VectorXd a(7000);
  a << a_out, a_in;
  RowMatrixXd q(3, 3);
  q << 0.0, 0.0, 0.0, 0.0, 0.275, 0.0, 0.5, 0.0, 0.0;
  const Eigen::VectorXd w = winding_numbers(p, n, a, q);
  EXPECT_NEAR(w[0], 0.0, 5e-3);  // the hollow
  EXPECT_NEAR(w[1], 1.0, 1e-2);  // the wall, 1.5 sample spacings from both surfaces
  EXPECT_NEAR(w[2], 0.0, 5e-3);  // outside
}

TEST(Winding, IsTheDirectSumOfEachPointsSolidAngle) {
  RowMatrixXd p(3, 3), n(3, 3), q(2, 3);
  p << 1, 0, 0, 0, 2, 0, 0, 0, -1;
  n << 1, 0, 0, 0.6, 0.8, 0, 0, 0, -1;
  q << 0.1, 0.2, 0.3, -1, 0.5, 2;
  Eigen::VectorXd a(3);
  a << 0.01, 0.02, 0.5;
  const Eigen::VectorXd w = winding_numbers(p, n, a, q);
  for (int j = 0; j < 2; ++j) {
    double want = 0.0;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d r = (p.row(i) - q.row(j)).transpose();
      want += a[i] * r.dot(n.row(i).transpose()) / (4.0 * M_PI * std::pow(r.norm(), 3));
    }
    EXPECT_NEAR(w[j], want, 1e-14 * std::max(1.0, std::abs(want)));
  }
  // a query on a point: that point adds nothing, the others their terms
  const Eigen::VectorXd on = winding_numbers(p, n, a, p.topRows(1));
  EXPECT_TRUE(std::isfinite(on[0]));
}

TEST(Winding, BadInputIsRefusedByName) {
  RowMatrixXd p = RowMatrixXd::Zero(4, 3), n = RowMatrixXd::Ones(4, 3), q = RowMatrixXd::Ones(2, 3);
  Eigen::VectorXd a = Eigen::VectorXd::Ones(4);
  EXPECT_THROW(winding_numbers(p, n.topRows(3), a, q), std::invalid_argument);
  EXPECT_THROW(winding_numbers(p, n, a.head(3), q), std::invalid_argument);
  a[2] = -1.0;
  EXPECT_THROW(winding_numbers(p, n, a, q), std::invalid_argument);
  a[2] = 1.0;
  p(1, 1) = std::nan("");
  try {
    winding_numbers(p, n, a, q);
    FAIL() << "NaN accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("points row 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(winding_numbers(RowMatrixXd::Zero(4, 2), n, a, q), std::invalid_argument);
}
