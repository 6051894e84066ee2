#pragma once
/// @file The robot description read once from a URDF: links with inertials and collision
/// geometry, joints, mimic couplings and the actuated joints in the one q order that the kinematic
/// model (controller) and the simulated robot (sim) both use.
///
/// urdfdom parses; this unit copies what urdfdom read into plain structs and settles the questions
/// urdfdom leaves open: the order of q (document order of the URDF's <joint> elements, which
/// urdfdom forgets: it keeps joints in a name-sorted map), mimic chains resolved to the actuated
/// joint that drives them, and the checks both consumers need (supported joint types, non-zero
/// axes, mimics that lead to an actuated joint). Numbers are kept exactly as urdfdom parsed them
/// (quaternions are not renormalised, limits are not defaulted): each consumer converts them the
/// way its library expects.
///
/// Frames: a joint's origin is parent_link_T_joint; its axis is in the joint frame; an inertial or
/// a collision origin is link_T_inertial / link_T_geometry. Lengths in m, masses in kg.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace gpis_grasp::robot {

/// A URDF file that does not exist or cannot be read (Python: FileNotFoundError).
class FileNotFound : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A URDF <origin>: translation and rotation as urdfdom parsed them (the quaternion urdfdom made
/// from rpy, coefficients untouched).
struct Pose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
};

enum class GeometryType { Box, Cylinder, Sphere, Mesh };

/// A URDF <geometry>. Only the members of its type are meaningful.
struct Geometry {
  GeometryType type = GeometryType::Box;
  Eigen::Vector3d box_size = Eigen::Vector3d::Zero();    ///< full edge lengths (Box)
  double radius = 0.0;                                   ///< Cylinder, Sphere
  double length = 0.0;                                   ///< Cylinder, along the geometry's z
  std::string mesh_filename;                             ///< Mesh
  Eigen::Vector3d mesh_scale = Eigen::Vector3d::Ones();  ///< Mesh
};

/// One <collision> of a link.
struct Collision {
  Pose origin;  ///< link_T_geometry
  Geometry geometry;
};

/// A link's <inertial>: mass and the inertia tensor about the centre of mass, in the inertial
/// frame.
struct Inertial {
  Pose origin;  ///< link_T_inertial (its translation is the centre of mass)
  double mass = 0.0;
  double ixx = 0.0, ixy = 0.0, ixz = 0.0, iyy = 0.0, iyz = 0.0, izz = 0.0;
};

struct Link {
  std::string name;
  std::optional<Inertial> inertial;
  std::vector<Collision> collisions;  ///< in document order
  int parent_joint = -1;              ///< index into Description::joints, -1 for the root
  std::vector<int> child_joints;      ///< indices into Description::joints, ascending (q order)
};

/// Joint types the project supports (urdfdom's floating and planar are rejected).
enum class JointType { Fixed, Revolute, Continuous, Prismatic };

/// A joint's <limit>, as written.
struct JointLimits {
  double lower = 0.0, upper = 0.0;  ///< rad or m
  double effort = 0.0;              ///< N m or N
  double velocity = 0.0;            ///< rad/s or m/s
};

/// A joint's <mimic>, as written: q_this = multiplier * q_joint + offset.
struct JointMimic {
  std::string joint;
  double multiplier = 1.0;
  double offset = 0.0;
};

struct Joint {
  std::string name;
  JointType type = JointType::Fixed;
  int parent_link = -1;  ///< index into Description::links
  int child_link = -1;   ///< index into Description::links
  Pose origin;           ///< parent_link_T_joint (= the child link's frame at q = 0)
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();  ///< in the joint frame, as written (not unit)
  std::optional<JointLimits> limits;  ///< absent for fixed joints and unlimited continuous ones
  std::optional<JointMimic> mimic;    ///< as written

  /// For movable joints: the coupling to the actuated joints, q_this = multiplier * q[actuated] +
  /// offset (mimic chains resolved; 1 and 0 for an actuated joint). -1 and 0 for fixed joints.
  int actuated = -1;
  double multiplier = 0.0;
  double offset = 0.0;

  bool movable() const { return type != JointType::Fixed; }
};

/// A parsed robot description. Plain data: copy it, keep it, build models from it.
struct Description {
  std::string name;         ///< the <robot>'s name
  std::vector<Link> links;  ///< every link, parent before child (depth first, children in q order)
  std::vector<Joint> joints;  ///< every joint, in document order (the q order)
  /// Actuated joints (movable, not mimic), indices into joints, in document order: the order of q.
  std::vector<int> actuated;

  int num_actuated() const { return static_cast<int>(actuated.size()); }
  /// Names of the actuated joints in q order.
  std::vector<std::string> actuated_names() const;
  /// Index into links; throws std::invalid_argument for an unknown name.
  int link_index(const std::string& link) const;
  /// Index into joints; throws std::invalid_argument for an unknown name.
  int joint_index(const std::string& joint) const;
  /// The root link (index 0).
  const Link& root() const { return links.front(); }
};

/// Parses URDF text. Throws std::invalid_argument naming the problem: empty text, XML or URDF
/// that urdfdom rejects, floating or planar joints, a movable joint with a zero axis, a mimic
/// that leads to no actuated joint or around a cycle, a link without a name, no actuated joint.
Description parse_urdf(const std::string& urdf_xml);

/// Reads and parses a URDF file: FileNotFound when it cannot be read, else as parse_urdf.
Description parse_urdf_file(const std::string& path);

/// The text of a URDF file; throws FileNotFound naming the path when it cannot be read.
std::string read_urdf_file(const std::string& path);

/// Names of the <joint> elements in document order, comments skipped, each name once (its first
/// occurrence). Also finds <joint> elements urdfdom ignores (inside <transmission>); parse_urdf
/// keeps only the names urdfdom knows as joints.
std::vector<std::string> joint_names_in_document_order(const std::string& urdf_xml);

}  // namespace gpis_grasp::robot
