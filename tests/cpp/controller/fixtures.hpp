#pragma once
// Shapes the controller's tests plug in: a GPIS of a ball from surface points with normals.
#include <Eigen/Core>
#include <cmath>
#include <memory>
#include <optional>

#include "gpis/gpis.hpp"
#include "gpis/kernel.hpp"

namespace gpis_grasp::testing {

/// A GPIS of a ball (radius r at c) from `count` surface points with normals (a Fibonacci sphere).
inline std::shared_ptr<gpis::Gpis> ball_gpis(const Eigen::Vector3d& c, double r, int count) {
  auto g = std::make_shared<gpis::Gpis>(gpis::SquaredExponential(0.1, 1.0), 1.0);
  RowMatrixXd pts(count, 3), nrm(count, 3);
  const double golden = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < count; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / count, rr = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d n(rr * std::cos(golden * i), rr * std::sin(golden * i), z);
    nrm.row(i) = n.transpose();
    pts.row(i) = (c + r * n).transpose();
  }
  g->add(pts, nrm, std::nullopt, Eigen::VectorXd::Constant(count, 1e-4),
         RowMatrixXd::Constant(count, 3, 1e-2), std::nullopt);
  return g;
}

}  // namespace gpis_grasp::testing
