#pragma once
/// @file How the robot description becomes a Bullet btMultiBody: one multibody link per movable
/// URDF joint, carrying every link rigidly attached to that joint's child (fixed joints merge
/// links), with their inertials combined and their collision geometry in one frame.
///
/// multibody_layout() is the Bullet-free part (tested on its own); World builds the btMultiBody
/// from it. Frames: a body's frame is the URDF frame of its primary link (the movable joint's
/// child; the root link for the base); Bullet's link frames are the principal inertial frames
/// body_T_com.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "robot/description.hpp"

namespace gpis_grasp::sim {

/// A URDF link as seen from the body (multibody link) it is rigidly part of.
struct LinkInfo {
  std::string name;
  int body = -1;                  ///< multibody link index, -1 for the base
  Eigen::Isometry3d body_T_link;  ///< fixed offset from the body's primary link frame
};

/// One btMultiBody link: a movable URDF joint and everything rigidly attached to its child.
struct BodyInfo {
  std::string joint;    ///< movable URDF joint (empty for the base)
  std::string primary;  ///< URDF child link of the joint (the root link for the base)
  int parent = -1;      ///< parent multibody link (-1: the base)
  double mass = 0.0;
  Eigen::Vector3d com = Eigen::Vector3d::Zero();      ///< centre of mass in the body frame
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();  ///< about the com, body axes
  Eigen::Isometry3d body_T_com = Eigen::Isometry3d::Identity();      ///< principal inertial frame
  Eigen::Vector3d principal = Eigen::Vector3d::Zero();               ///< principal moments (kg m^2)
  Eigen::Isometry3d parent_T_joint = Eigen::Isometry3d::Identity();  ///< in the parent body frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< joint axis in the joint (= body) frame
  bool prismatic = false;
  int actuated = -1;        ///< index into q of the joint driving this one
  double multiplier = 1.0;  ///< q_body = multiplier * q[actuated] + offset
  double offset = 0.0;
  double lower = -INFINITY, upper = INFINITY;
  double effort = 0.0, velocity = 0.0;
  std::vector<std::pair<Eigen::Isometry3d, robot::Geometry>> collisions;  ///< body_T_geometry
};

/// The robot as the simulation sees it: actuated joints with their limits, URDF links and
/// multibody links.
struct MultibodyLayout {
  /// Actuated joints in q order (the description's) and their limits, shape (n,): position limits
  /// +-inf for continuous joints; velocity and effort 1 where the URDF gives none (or <= 0).
  std::vector<std::string> joint_names;
  Eigen::VectorXd lower, upper, velocity, effort;
  std::vector<LinkInfo> links;  ///< every URDF link, parent first (the description's order)
  std::vector<std::string> link_names;
  std::map<std::string, int> link_index;
  std::vector<BodyInfo> bodies;         ///< index 0 = base, i + 1 = multibody link i
  std::vector<int> primary_link_of_mb;  ///< multibody link (+1) -> URDF link index
};

/// Merges the description's links into multibody links. Massless movable bodies get 1 g and
/// 1e-7 kg m^2 (a zero mass would make the articulated-body inertia singular); principal moments
/// are at least 1e-9 kg m^2.
MultibodyLayout multibody_layout(const robot::Description& description);

}  // namespace gpis_grasp::sim
