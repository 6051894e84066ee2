#pragma once
/// @file The observations a GPIS is conditioned on, and their checks: surface points (f = 0),
/// other known values, and surface normals (gradient observations), each with its own noise.
///
/// Everything here checks shapes and values at the edge and throws std::invalid_argument naming
/// the argument and the sizes; the GP itself then trusts what it holds.

#include <Eigen/Core>
#include <optional>

#include "common/arrays.hpp"

namespace gpis_grasp::gpis {

/// The observations as given (normals normalised), kept so that nothing the user gave is lost.
struct Observations {
  RowMatrixXd points;           ///< (n, d)
  RowMatrixXd normals;          ///< (n, d); rows of observations without a normal are zero
  Eigen::VectorXi has_normal;   ///< (n,) 1 where a normal (gradient observation) was given
  Eigen::VectorXd values;       ///< (n,) observed f; 0 for surface points
  Eigen::VectorXd value_noise;  ///< (n,) value noise variance as given
  RowMatrixXd gradient_noise;   ///< (n, d) per-axis gradient noise variance as given
  Eigen::VectorXd input_noise;  ///< (n,) first-order input-noise variance g^T Sigma_x g
};

/// The largest magnitude of an observation's coordinates and values: squared distances between
/// points stay finite, and so do the GP's weights for any noise the jitter allows.
constexpr double kMaxMagnitude = 1e150;

/// Checks that points (k, d) have d in {1, 2, 3}, the GP's dimension `dim` when it has one
/// (dim > 0), and finite entries of magnitude at most kMaxMagnitude.
void check_observation_points(const PointsRef& points, int dim);

/// Observations from the arguments of Gpis::add (see there), checked, normals normalised, input
/// noise zero. Precondition: check_observation_points passed and points has at least one row.
Observations make_observations(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
                               const std::optional<Eigen::VectorXd>& values,
                               const Eigen::VectorXd& value_noise,
                               const RowMatrixXd& gradient_noise);

/// Checks a point covariance for k points of dimension d: (k, d) diagonal or (k, d*d) full,
/// row-major, finite.
void check_point_covariance(const RowMatrixXd& point_covariance, Eigen::Index k, Eigen::Index d);

/// First-order input-noise variance max(0, g_i^T Sigma_i g_i) per point, Sigma_i row i of a checked
/// point_covariance, g (k, d) the gradients (McHutchon & Rasmussen 2011, paper ref. [5]). Throws
/// std::invalid_argument when a Sigma_i is not symmetric with a non-negative diagonal, or (full
/// layout) not positive semi-definite.
Eigen::VectorXd input_noise_variance(const RowMatrixXd& point_covariance, const RowMatrixXd& g);

/// Checks observations as another GPIS holds them (Gpis::observations()) for a GP of dimension
/// `dim` (0: none yet): one row per point in every field, unit normals where has_normal is 1 and
/// zero rows elsewhere, finite values, non-negative variances.
void check_observations(const Observations& o, int dim);

/// a followed by b (a may be empty).
Observations concatenate(const Observations& a, const Observations& b);

}  // namespace gpis_grasp::gpis
