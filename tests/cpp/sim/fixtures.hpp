#pragma once
// Helpers of the simulation tests: poses, the home posture by joint name, a proximal-pad layout.
#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

#include "sim/world.hpp"

namespace gpis_grasp::testing {

/// A pose without rotation at (x, y, z).
inline Eigen::Isometry3d at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

/// The home posture of the Python layer (robot.HOME_POSTURE), looked up by joint name in w's q.
inline Eigen::VectorXd home(const sim::World& w) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(w.num_joints());
  const std::map<std::string, double> h = {{"arm_2", -0.4},          {"arm_4", -1.3},
                                           {"arm_6", -1.4},          {"knuckle", M_PI / 3},
                                           {"finger_12", -M_PI / 6}, {"finger_13", M_PI / 6},
                                           {"finger_22", -M_PI / 6}, {"finger_23", M_PI / 6},
                                           {"thumb_2", -M_PI / 6},   {"thumb_3", M_PI / 6}};
  for (int i = 0; i < w.num_joints(); ++i) {
    const auto it = h.find(w.joint_names()[i]);
    if (it != h.end()) q[i] = it->second;
  }
  return q;
}

/// Index of an actuated joint of w; throws for an unknown name.
inline int joint(const sim::World& w, const std::string& name) {
  for (int i = 0; i < w.num_joints(); ++i)
    if (w.joint_names()[i] == name) return i;
  throw std::invalid_argument(name);
}

/// A proximal-pad layout (robot.md): 14 x 6 texels on x = 0.0155, z 0.0202..0.0676, normal +x.
inline sim::TactilePadSpec proximal_pad(const std::string& name, const std::string& link) {
  sim::TactilePadSpec s;
  s.name = name;
  s.link = link;
  s.positions.resize(84, 3);
  s.normals.resize(84, 3);
  s.active = Eigen::VectorXd::Ones(84);
  const double ys[6] = {-0.010, -0.006, -0.002, 0.002, 0.006, 0.010};
  for (int r = 0; r < 14; ++r)
    for (int c = 0; c < 6; ++c) {
      s.positions.row(6 * r + c) << 0.0155, ys[c], 0.0202 + r * (0.0676 - 0.0202) / 13;
      s.normals.row(6 * r + c) << 1, 0, 0;
    }
  return s;
}

}  // namespace gpis_grasp::testing
