#pragma once
/// @file Kinematic model of a robot from its URDF: the robot description parses, KDL represents, a
/// flat pass evaluates.
///
/// The URDF is parsed once into a robot::Description (urdfdom underneath), which this project's own
/// converter turns into a `KDL::Tree`.
/// The model then flattens the tree into parent-before-child bodies so that forward kinematics and
/// Jacobians of a few frames cost one pass over the tree and no allocation. Mimic joints (which KDL
/// ignores) are folded in by a coupling q_tree = C q + c0, so the public API speaks only of the
/// actuated joints (14 for the LWA3 + SDH: 7 arm, 7 hand).
///
/// Conventions: every pose, point and direction is in the URDF root frame ("world"), unless named
/// `frame_*` (fixed in a frame). Jacobians are `J_y_q` with one column per actuated joint.
///
/// The flat pass uses no KDL type at run time. Beware when calling KDL solvers from code built with
/// -march=native: Debian's KDL is built without it, so Eigen expressions on `KDL::JntArray::data`
/// or `KDL::Jacobian::data` there assume a wider alignment than KDL allocated (and crash); use
/// KDL's element accessors instead.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <kdl/tree.hpp>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/arrays.hpp"
#include "robot/description.hpp"

namespace gpis_grasp::controller {

/// A URDF file that does not exist or cannot be read (Python: FileNotFoundError).
using robot::FileNotFound;

/// Converts a robot description to a KDL tree: one segment per link (root segment named after the
/// root link), joint origin -> `KDL::Frame`, joint axis rotated into the parent frame, inertia at
/// the link origin. Mimic tags are not represented (KDL has none).
KDL::Tree kdl_tree(const robot::Description& description);

/// Pose and joint data of every body after one forward pass; owned by the caller, reused per step.
/// Create with `RobotModel::make_workspace()`; sized once, never resized by the hot-path calls.
struct RobotWorkspace {
  Eigen::VectorXd q_tree;                ///< KDL tree joint positions, shape (n_tree,)
  std::vector<Eigen::Matrix3d> world_R_body;  ///< rotation of each flat body (link frame)
  std::vector<Eigen::Vector3d> world_p_body;  ///< origin of each flat body
  std::vector<Eigen::Vector3d> world_axis;    ///< joint axis of each flat body in world (zero if fixed)
  bool updated = false;                       ///< set by RobotModel::update
};

/// An immutable kinematic model. Thread-safe for concurrent const use with one workspace per thread.
class RobotModel {
 public:
  /// Loads a URDF file. Throws FileNotFound when `path` cannot be read, std::invalid_argument when
  /// the XML is not a valid URDF (the message says which).
  static RobotModel from_urdf_file(const std::string& path);
  /// Loads from URDF text; throws std::invalid_argument when it is not a valid URDF.
  static RobotModel from_urdf_string(const std::string& urdf_xml);
  /// Builds the model of a parsed description (q in the description's order).
  static RobotModel from_description(const robot::Description& description);

  // ---- description ----
  const std::string& name() const { return name_; }
  /// Number n of actuated joints (the length of q).
  int num_joints() const { return static_cast<int>(joint_names_.size()); }
  /// Actuated joint names in the order of the q vector (document order of the URDF's <joint>s).
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  /// Index of an actuated joint in q; throws std::invalid_argument for unknown or mimic joints.
  int joint_index(const std::string& joint) const;
  /// Lower and upper position limits (rad or m), shape (n,); +-inf for continuous joints.
  const Eigen::VectorXd& lower_limits() const { return lower_; }
  const Eigen::VectorXd& upper_limits() const { return upper_; }
  /// Velocity (rad/s or m/s) and effort (N m or N) limits from the URDF, shape (n,).
  const Eigen::VectorXd& velocity_limits() const { return velocity_; }
  const Eigen::VectorXd& effort_limits() const { return effort_; }

  /// Names of all frames (every URDF link, the root included), in flat (parent-first) order.
  const std::vector<std::string>& frame_names() const { return frame_names_; }
  /// Index of a frame for the hot-path calls; throws std::invalid_argument for an unknown name.
  int frame_index(const std::string& frame) const;

  // ---- the KDL side ----
  /// The KDL tree the model was built from (segments named after links).
  const KDL::Tree& tree() const { return tree_; }
  /// Number of movable joints in the KDL tree (mimic joints included).
  int num_tree_joints() const { return static_cast<int>(tree_.getNrOfJoints()); }
  /// KDL tree joint index (`TreeElement::q_nr`) of a movable URDF joint; throws for unknown names.
  int tree_joint_index(const std::string& joint) const;
  /// Coupling matrix C, shape (n_tree, n): q_tree = C q + tree_offset(); J_q = J_q_tree C.
  const Eigen::MatrixXd& coupling() const { return coupling_; }
  /// Offset c0 of the coupling (mimic offsets), shape (n_tree,).
  const Eigen::VectorXd& tree_offset() const { return tree_offset_; }
  /// q_tree = C q + c0 after the same checks as update(); shape (n_tree,).
  Eigen::VectorXd tree_positions(const Eigen::Ref<const Eigen::VectorXd>& q) const;

  // ---- hot path: no allocation ----
  /// A workspace sized for this model.
  RobotWorkspace make_workspace() const;
  /// Largest joint position magnitude q accepts (rad or m): far beyond any joint's range, and
  /// small enough that the controller's squared errors and sin/cos stay meaningful.
  static constexpr double kMaxJointPosition = 1e6;

  /// Forward pass for q, shape (n,): fills ws. Throws std::invalid_argument when q has the wrong
  /// length, a non-finite entry or one beyond kMaxJointPosition (checked every call; the check
  /// allocates only when throwing).
  void update(const Eigen::Ref<const Eigen::VectorXd>& q, RobotWorkspace& ws) const;
  /// world_T_frame after update().
  Eigen::Isometry3d world_T_frame(const RobotWorkspace& ws, int frame) const;
  /// Rotation and origin of a frame in world after update().
  const Eigen::Matrix3d& world_R_frame(const RobotWorkspace& ws, int frame) const;
  const Eigen::Vector3d& world_p_frame(const RobotWorkspace& ws, int frame) const;
  /// Jacobian J_p_q (3, n) of the world position of the point `frame_p` (fixed in `frame`, in frame
  /// coordinates), written into J (must be 3 x n). Precondition: update() was called on ws.
  void point_jacobian(const RobotWorkspace& ws, int frame, const Eigen::Vector3d& frame_p,
                      Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J) const;
  /// Jacobian J_d_q (3, n) of the world direction d = world_R_frame * frame_d (fixed in `frame`),
  /// i.e. column j is J_omega_j x d. Written into J (must be 3 x n).
  void axis_jacobian(const RobotWorkspace& ws, int frame, const Eigen::Vector3d& frame_d,
                     Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J) const;

  // ---- batched (allocate their outputs; for Python and tests) ----
  /// Frame indices of names; throws std::invalid_argument naming the first unknown frame.
  std::vector<int> frame_indices(const std::vector<std::string>& frames) const;
  /// Poses of F frames for B joint vectors: qs (B, n) -> (B * F, 16), each row a row-major 4x4
  /// world_T_frame.
  RowMatrixXd frame_poses(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames) const;
  /// World positions of F points, one fixed in each frame (frame_p (F, 3) in frame coordinates),
  /// for B joint vectors: (B * F, 3). With `want_jacobian`, J_p_q (B * F * 3, n) as well.
  void point_positions(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                       const Eigen::Ref<const Points>& frame_p, Points* world_p,
                       RowMatrixXd* J_p_q) const;
  /// World directions of F vectors, one fixed in each frame (frame_d (F, 3)), for B joint vectors:
  /// (B * F, 3); with J_d_q (B * F * 3, n) when asked for.
  void axis_directions(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                       const Eigen::Ref<const Points>& frame_d, Points* world_d,
                       RowMatrixXd* J_d_q) const;

 private:
  enum class JointKind { Fixed, Revolute, Prismatic };
  /// One body of the flattened tree: parent_T_body(q) = parent_T_origin * motion(axis, q).
  struct Body {
    int parent = -1;             ///< flat index of the parent body, -1 for the root
    Eigen::Matrix3d origin_R;    ///< parent_T_origin rotation
    Eigen::Vector3d origin_p;    ///< parent_T_origin translation
    Eigen::Vector3d axis;        ///< joint axis in the body frame (unit)
    JointKind kind = JointKind::Fixed;
    int tree_q = -1;             ///< KDL q_nr, -1 if fixed
    int actuated = -1;           ///< index into q driving this joint, -1 if fixed
    double multiplier = 0.0;     ///< q_tree = multiplier * q[actuated] + offset
    double offset = 0.0;
  };
  /// A movable joint on a frame's path to the root.
  struct PathJoint {
    int body;
    int actuated;
    double multiplier;
    bool revolute;
  };

  RobotModel() = default;
  void check_frame(int frame) const;
  void check_q(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  /// The batched pass behind point_positions (is_point) and axis_directions.
  void batched_vectors(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                       const Eigen::Ref<const Points>& frame_v, bool is_point, Points* world_v,
                       RowMatrixXd* J_v_q) const;
  void check_batch(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                   Eigen::Index rows_fixed) const;

  std::string name_;
  KDL::Tree tree_;
  std::vector<std::string> joint_names_;
  std::map<std::string, int> joint_index_;
  std::map<std::string, std::string> mimic_of_;  ///< mimic joint -> the joint it follows
  std::map<std::string, int> tree_joint_index_;
  Eigen::VectorXd lower_, upper_, velocity_, effort_;
  Eigen::MatrixXd coupling_;
  Eigen::VectorXd tree_offset_;
  std::vector<std::string> frame_names_;
  std::map<std::string, int> frame_index_;
  std::vector<Body> bodies_;
  std::vector<std::vector<PathJoint>> paths_;  ///< per frame: movable joints root -> frame
};

}  // namespace gpis_grasp::controller
