#pragma once
/// @file The reach-and-grasp task variables of the paper's section III-C, evaluated together.
///
/// A task variable is y(q) in R^d with its Jacobian J_y_q (d, n), a target y* (d,) and a precision
/// rho (d,) per row (so that per-finger precisions of Algorithm 1 fit one task). GraspTasks computes
/// y and J of every task in one pass: one forward kinematics, the Jacobians of a fixed set of
/// points, and two batched potential calls (value, gradient and Hessian at the palm, fingertips and
/// proximal pads; value and gradient at the tactile pads and object-collision points). Targets that
/// are constants (-1 alignments, 0 hinges, the posture) are set here; the f-dependent targets and all
/// precisions are set by the policy (ReachGraspController, Algorithm 1).
///
/// Frames: everything in world (the URDF root). The potential f is a world-frame potential on R^3.
/// n(x) = grad f / |grad f| is the normalised gradient (the outward surface normal near the
/// surface); its derivative is N(x) = (I - n n^T) Hess f / |grad f|.

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "controller/robot_model.hpp"
#include "gpis/potential.hpp"

namespace gpis_grasp::controller {

/// One task variable at the current q. Sized once; the hot path only writes into it.
struct TaskVariable {
  std::string name;
  Eigen::VectorXd y;         ///< current value, shape (d,)
  Eigen::VectorXd y_target;  ///< y*, shape (d,)
  Eigen::VectorXd rho;       ///< precision per row, shape (d,), >= 0
  RowMatrixXd J;             ///< J_y_q, shape (d, n), row-major (rows are contiguous)
  int dim() const { return static_cast<int>(y.size()); }
};

/// Indices of the tasks in GraspTasks::tasks(), in this order.
enum TaskId : int {
  kPalmPosition = 0,   ///< (3) palm-centre position
  kHandAxis,           ///< (1) <z_palm, n(palm)> -> -1
  kThumbHeight,        ///< (1) hinge min(0, <x_palm, e_z> + thumb_rise) -> 0: thumb not raised
  kTipSurface,         ///< (3) f(tip_k) -> 0
  kOpposition,         ///< (1) |z_tip1 + z_tip2 + w z_thumb|^2 -> 0 (w = thumb_opposition)
  kTipAlignment,       ///< (3) <n(tip_k), z_tip_k> -> -1, Jacobian with the Hessian term
  kProximalAlignment,  ///< (3) <n(pad_k), z_pad_k> -> -1 at the proximal pads
  kJointLimits,        ///< (n) hinge inside a margin of each joint's range -> 0
  kTableCollision,     ///< (T) hinge min(0, z - table_z - margin) per hand point -> 0
  kObjectCollision,    ///< (O) hinge min(0, f - f_margin) at palm and finger-base points -> 0
  kFingerCollision,    ///< (6) hinge min(0, |p_i - p_j| - distance) between fingers -> 0
  kPosture,            ///< (7) hand joints -> the hand home posture
  kTactile,            ///< (6) pad pressure -> target; J = stiffness * z_pad^T J_pad
  kNumTasks
};

/// Names of the tasks in TaskId order ("palm_position", "hand_axis", ...).
const std::array<const char*, kNumTasks>& task_names();

/// A point fixed in a frame (frame coordinates).
struct FramePoint {
  std::string frame;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
};

/// Which frames and points the tasks use; the defaults match urdf/lwa3_sdh.urdf.
struct GraspFrames {
  std::string palm = "palm_centre";  ///< z = approach axis
  /// Fingertip contact frames (z the tip normal), fingers 1, 2, thumb.
  std::array<std::string, 3> tips{{"finger_1_tip", "finger_2_tip", "thumb_tip"}};
  /// Proximal pad frames (z the pad normal).
  std::array<std::string, 3> proximal_pads{{"finger_12_pad", "finger_22_pad", "thumb_2_pad"}};
  /// Distal (fingertip) pad frames, for the tactile task.
  std::array<std::string, 3> tip_pads{{"finger_13_pad", "finger_23_pad", "thumb_3_pad"}};
  /// Ends of the distal links.
  std::array<std::string, 3> finger_ends{{"finger_1_end", "finger_2_end", "thumb_end"}};
  /// Points kept away from the object through f (palm face, finger bases).
  std::vector<FramePoint> object_points = default_object_points();
  /// Points kept above the table besides the tips and finger ends (palm face corners, middle joints).
  std::vector<FramePoint> table_points = default_table_points();
  /// Hand joints of the posture task.
  std::vector<std::string> posture_joints{"knuckle",   "finger_12", "finger_13", "finger_22",
                                          "finger_23", "thumb_2",   "thumb_3"};

  static std::vector<FramePoint> default_object_points();
  static std::vector<FramePoint> default_table_points();
};

/// The geometric parameters of the task variables (not their precisions), one entry each:
/// X(type, name, default, doc). The TaskParameters struct, its Python binding and the name tuple
/// gpis_grasp._core exports (TASK_PARAMETER_NAMES) are all generated from this list.
#define GPIS_GRASP_TASK_PARAMETERS(X)                                                              \
  X(double, joint_limit_margin, 0.1, "fraction of each joint's range kept as a margin")            \
  X(double, table_margin, 0.015,                                                                   \
    "m above the table top (original 0.03: fingers then cannot reach a ball's equator)")           \
  X(double, object_margin, 0.05, "f value below which object-collision points are pushed out")     \
  X(double, finger_distance, 0.03, "m, minimum distance between tips / ends of different fingers") \
  X(double, tactile_stiffness, 200.0,                                                              \
    "pressure per metre of pad motion along its normal (1 / 5 mm)")                                \
  X(double, hand_axis_up, 0.0,                                                                     \
    "the hand axis task measures <z_palm, m>, m = (n + hand_axis_up e_z) / |n + hand_axis_up "     \
    "e_z|, instead of <z_palm, n>: driven to -1, the palm tilts towards approaching from above. "  \
    "0 (the paper): the surface normal")                                                           \
  X(double, thumb_rise, 0.2,                                                                       \
    "the thumb-height task's hinge: <x_palm, e_z> (x from the thumb to the fingers) is kept "      \
    "above -thumb_rise, so the thumb rises above the fingers by at most asin(thumb_rise)")         \
  X(double, thumb_opposition, 1.0,                                                                 \
    "weight w of the thumb in the opposition task, y = |z_tip1 + z_tip2 + w z_thumb|^2. 1 (the "   \
    "paper): three equal normals cancel at 120 degrees, the tripod (knuckle near pi/3); 2: the "   \
    "two fingers side by side against the thumb cancel it, the parallel grasp (knuckle near 0)")   \
  X(Eigen::VectorXd, posture_target, Eigen::VectorXd(),                                            \
    "(posture_joints,) hand home posture; empty = zeros")

/// Geometric parameters of the task variables (GPIS_GRASP_TASK_PARAMETERS).
struct TaskParameters {
#define GPIS_GRASP_PARAMETER_FIELD(type, name, value, doc) type name = value;
  GPIS_GRASP_TASK_PARAMETERS(GPIS_GRASP_PARAMETER_FIELD)
#undef GPIS_GRASP_PARAMETER_FIELD
};

/// Names of the TaskParameters fields, in declaration order.
inline constexpr const char* kTaskParameterNames[] = {
#define GPIS_GRASP_FIELD_NAME(type, name, value, doc) #name,
    GPIS_GRASP_TASK_PARAMETERS(GPIS_GRASP_FIELD_NAME)
#undef GPIS_GRASP_FIELD_NAME
};

/// The evaluated kinematics and potential, readable after update().
struct GraspState {
  RobotWorkspace ws;
  Points world_p;                                       ///< (P, 3) all points
  Points world_z;                                       ///< (P, 3) z axes (zero for plain points)
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> J_p;  ///< per point, (3, n)
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> J_z;  ///< per oriented point, (3, n)
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_palm_x;   ///< (3, n) the palm frame's x axis
  Eigen::VectorXd f;                                    ///< (Q,) potential at points 0..Q-1
  Points grad_f;                                        ///< (Q, 3)
  Eigen::Matrix<double, Eigen::Dynamic, 9, Eigen::RowMajor> hess_f;  ///< (kHessianPoints, 9)
};

/// All task variables of the reach-and-grasp controller for one robot model.
///
/// Point layout in GraspState: 0 palm, 1-3 tips, 4-6 proximal pads (these 7 with Hessians),
/// 7-9 tip pads, then the object points (these have f and grad f), then finger ends and table points.
class GraspTasks {
 public:
  static constexpr int kHessianPoints = 7;
  static constexpr int kPalm = 0, kTip0 = 1, kProximal0 = 4, kTipPad0 = 7, kObject0 = 10;

  /// Throws std::invalid_argument when a frame or joint name is unknown or a parameter is invalid.
  GraspTasks(const RobotModel& model, GraspFrames frames = {}, TaskParameters params = {});

  /// Evaluates every task's y and J at q (n,) with the potential f (dim 3) and the table top height
  /// table_z (m). pressure: (6,) per-pad pressures in the order tip pads, proximal pads, or empty
  /// (then the tactile y is 0). Allocation-free. Throws std::invalid_argument for bad q or pressure.
  void update(const Eigen::Ref<const Eigen::VectorXd>& q, const gpis::Potential& potential,
              double table_z, const Eigen::Ref<const Eigen::VectorXd>& pressure);

  const std::vector<TaskVariable>& tasks() const { return tasks_; }
  std::vector<TaskVariable>& tasks() { return tasks_; }

  /// Copies the evaluated state and the tasks aside; restore() puts them back, so that a step
  /// refused after update() leaves them as they were. Both allocation-free.
  void save();
  void restore();
  const GraspState& state() const { return state_; }
  const RobotModel& model() const { return model_; }
  const GraspFrames& frames() const { return frames_; }
  const TaskParameters& parameters() const { return params_; }
  int num_points() const { return static_cast<int>(point_frame_.size()); }
  int num_potential_points() const { return num_f_points_; }
  /// |z_tip1 + z_tip2 + w z_thumb| (the paper's y_o, w = 1) after update().
  double opposition() const;
  /// Indices of the finger-collision point pairs (into GraspState points).
  const std::vector<std::array<int, 2>>& finger_pairs() const { return finger_pairs_; }
  /// Indices of the table points (into GraspState points).
  const std::vector<int>& table_point_indices() const { return table_idx_; }

 private:
  void add_task(TaskId id, int dim);
  /// Throws std::runtime_error naming the quantity and the point when the potential returned a
  /// non-finite value, gradient or Hessian.
  void check_potential_output() const;
  /// z_tip1 + z_tip2 + w z_thumb at the current state.
  Eigen::Vector3d opposition_sum() const;
  /// y = <m, z_i> with m = (n(x_i) + bias) / |n(x_i) + bias| and its Jacobian row, for oriented
  /// point i with a Hessian (bias = 0: the plain alignment <n, z_i>).
  void alignment_row(int point, double& y, Eigen::Ref<Eigen::RowVectorXd> J,
                     const Eigen::Vector3d& bias = Eigen::Vector3d::Zero()) const;

  RobotModel model_;
  GraspFrames frames_;
  TaskParameters params_;
  int n_;
  std::vector<int> point_frame_;
  Points point_local_;
  std::vector<Eigen::Vector3d> axis_local_;  ///< z of the oriented points in their frames (unit z)
  int num_oriented_ = 10;
  int num_f_points_ = 0;
  int num_object_ = 0;
  std::vector<int> table_idx_;
  std::vector<std::array<int, 2>> finger_pairs_;
  std::vector<int> posture_idx_;
  Eigen::VectorXd limit_lo_, limit_hi_;  ///< joint-limit hinge corners (+-inf: no hinge)
  Eigen::VectorXd pressure_;
  GraspState state_;
  std::vector<TaskVariable> tasks_;
  GraspState saved_state_;                 ///< save()'s copy, same sizes as state_
  std::vector<TaskVariable> saved_tasks_;  ///< save()'s copy, same sizes as tasks_
};

}  // namespace gpis_grasp::controller
