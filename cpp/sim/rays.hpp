#pragma once
/// @file Batched ray casts against everything in the world (the stereo camera's rays).

#include <Eigen/Core>

#include "common/arrays.hpp"

namespace gpis_grasp::sim {

/// Results of N ray casts.
struct RayHits {
  Eigen::VectorXd hit;   ///< (N,) 1 when the ray hit something, else 0
  Points world_p;        ///< (N, 3) hit points (ray end when no hit)
  Points world_n;        ///< (N, 3) surface normals at the hits (zero when no hit)
  Eigen::VectorXi body;  ///< (N,) object id hit, -1 for a robot link or no hit
  /// (N,) robot link index hit, -1 otherwise. Links fixed to one another share a collider and
  /// report the child link of the movable joint that carries them (the palm: arm_7_link).
  Eigen::VectorXi link;
  Eigen::VectorXd fraction;  ///< (N,) hit fraction along the ray in [0, 1] (1 when no hit)
};

}  // namespace gpis_grasp::sim
