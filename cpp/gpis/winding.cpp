#include "gpis/winding.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {

Eigen::VectorXd winding_numbers(const PointsRef& points, const PointsRef& normals,
                                const Eigen::Ref<const Eigen::VectorXd>& areas,
                                const PointsRef& queries) {
  check_points(points, 3, "points");
  check_points(normals, 3, "normals");
  check_points(queries, 3, "queries");
  const Eigen::Index n = points.rows();
  if (normals.rows() != n || areas.size() != n) {
    throw std::invalid_argument("normals has " + std::to_string(normals.rows()) +
                                " rows and areas " + std::to_string(areas.size()) +
                                " entries: expected one per point (" + std::to_string(n) + ")");
  }
  if (!areas.allFinite() || (areas.array() < 0.0).any()) {
    throw std::invalid_argument("areas must be finite and non-negative");
  }
  // Structure of arrays, the area and 1 / (4 pi) folded into the normals: the inner loop is
  // three multiply-adds, a square root and a division per source.
  const Eigen::ArrayXd px = points.col(0), py = points.col(1), pz = points.col(2);
  const Eigen::ArrayXd scale = areas.array() / (4.0 * M_PI);
  const Eigen::ArrayXd nx = normals.col(0).array() * scale, ny = normals.col(1).array() * scale,
                       nz = normals.col(2).array() * scale;
  const Eigen::Index m = queries.rows();
  Eigen::VectorXd w(m);
#pragma omp parallel for schedule(static)
  for (Eigen::Index j = 0; j < m; ++j) {
    const double qx = queries(j, 0), qy = queries(j, 1), qz = queries(j, 2);
    double sum = 0.0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double rx = px[i] - qx, ry = py[i] - qy, rz = pz[i] - qz;
      const double r2 = rx * rx + ry * ry + rz * rz;
      const double inv = r2 > 1e-24 ? 1.0 / (r2 * std::sqrt(r2)) : 0.0;
      sum += (rx * nx[i] + ry * ny[i] + rz * nz[i]) * inv;
    }
    w[j] = sum;
  }
  return w;
}

}  // namespace gpis_grasp::gpis
