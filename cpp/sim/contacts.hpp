#pragma once
/// @file Contacts and touch: contact points between bodies after a physics step, and the tactile
/// pads that bin the contacts on robot links onto texels (the SDH's pressure sensors).
///
/// Frames: world unless named otherwise; texels are fixed in a URDF link frame. Forces in N.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/arrays.hpp"

namespace gpis_grasp::sim {

/// One tactile pad: texels fixed in a URDF link frame.
struct TactilePadSpec {
  std::string name;        ///< e.g. "finger_12_pad"
  std::string link;        ///< URDF link the texels are fixed in, e.g. "finger_12_link"
  Points positions;        ///< texel centres in the link frame, shape (T, 3)
  Points normals;          ///< unit outward texel normals in the link frame, shape (T, 3)
  Eigen::VectorXd active;  ///< 1 for texels that report, 0 otherwise, shape (T,)
  double texel_area = 3.4e-3 * 3.4e-3;  ///< m^2, area each texel integrates over
  double full_scale = 1.925e6;  ///< pressure (Pa) that reads 1.0 (the SDH's 4095 steps x 470 Pa)
  double spread = 2.0e-3;  ///< std. deviation (m) of the Gaussian that bins a contact onto texels
  double reach = 6.0e-3;   ///< contacts farther than this from every active texel do not register
};

/// A contact point between two bodies at the end of the last physics step.
struct ContactPoint {
  int body_a = -1;  ///< object id of A, -1 if A is a robot link
  /// Robot link index of A (into World::link_names()), -1 if A is an object; links fixed to one
  /// another report the child link of the movable joint that carries them.
  int link_a = -1;
  int body_b = -1;
  int link_b = -1;
  Eigen::Vector3d world_p_a;  ///< contact point on A
  Eigen::Vector3d world_p_b;  ///< contact point on B
  Eigen::Vector3d world_n_b;  ///< unit contact normal on B, pointing from B towards A
  double normal_force = 0.0;  ///< N, >= 0: applied impulse / time step of the last step
  double distance = 0.0;      ///< signed separation (negative: penetration), m
};

/// One touch seen by a pad: where the object was touched and the object's outward normal there.
struct Touch {
  int pad = -1;   ///< index into the pads given to set_tactile_pads
  int body = -1;  ///< object id touched (-1 for none of the objects, e.g. another robot link)
  Eigen::Vector3d world_p;    ///< contact point on the object's surface
  Eigen::Vector3d world_n;    ///< unit outward normal of the object there
  double normal_force = 0.0;  ///< N
};

/// Tactile state: the mean over the physics steps of the last World::step call.
struct TactileReading {
  RowMatrixXd pressure;        ///< (P, T) texel readings in [0, 1] (fraction of full scale)
  Eigen::VectorXd force;       ///< (P,) normal force registered by each pad (N), texel-binned
  std::vector<Touch> touches;  ///< touches of the last physics step, one per contact point on a pad
};

}  // namespace gpis_grasp::sim
