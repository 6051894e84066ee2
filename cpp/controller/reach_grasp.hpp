#pragma once
/// @file The reach-and-grasp controller of the paper's Algorithm 1.
///
/// Each step evaluates every task variable at q, sets the f-dependent targets and the precisions
/// blended by the potential (Algorithm 1 with the original's gains, reference/robot.md), solves the
/// step in closed form and returns the next joint targets. No state machine: approach, orientation,
/// opening and closing emerge from f at the palm and the tips.
///
///   palm position   y* = y - palm_step n(palm)       rho = palm_position max(f_palm - palm_depth, 0)
///   hand axis       y* = -1                          rho = hand_axis max(f_palm, 0)
///                   (y = <z_palm, n>; <z_palm, m>, m = n + hand_axis_up e_z normalised, with
///                   TaskParameters::hand_axis_up > 0)
///   thumb height    y = min(0, <x_palm, e_z> + thumb_rise), y* = 0   rho = thumb_height
///   opposition      y* = 0                           rho = opposition max(f_palm, 0) + opposition_floor
///   tip on surface  y*_k = -tip_press clip(1 - p_k / tactile_target, 0, 1)
///                                      clip(1 - max_j f_tip_j / tip_press_near, 0, 1)
///                                                    rho_k = tip_surface max(1 - f_tip_k, 0)
///                   (p_k: finger k's tip + proximal pad pressure; y*_k = 0 without pressure or
///                   with tip_press = 0, the default)
///   tip alignment   y*_k = -1                        rho_k = tip_alignment max(1 - f_tip_k, 0)
///   proximal pads   y*_k = -1                        rho_k = max(proximal_alignment sin(pi f_pad_k), 0)
///   joint limits, table, object, finger collision: y* = 0, constant rho
///   posture         y* = hand home posture           constant rho
///   tactile         y*_k = tactile_target            rho_k = tactile clip(1 - f_pad_k / tactile_near, 0, 1)
///                                                    (only when pressure is given)

#include <memory>

#include "controller/solver.hpp"
#include "controller/tasks.hpp"
#include "gpis/potential.hpp"

namespace gpis_grasp::controller {

/// The gains of the reach-grasp controller, one entry each: X(type, name, default, doc). The
/// ReachGraspGains struct, its Python binding and the name tuple gpis_grasp._core exports
/// (REACH_GRASP_GAIN_NAMES) are all generated from this list. Defaults: the original's
/// (robot.md), except where noted.
#define GPIS_GRASP_REACH_GRASP_GAINS(X)                                                            \
  X(double, dt, 0.01, "control period, s")                                                         \
  X(double, palm_position, 1e3, "precision of the palm-centre position")                           \
  X(double, palm_step, 0.05, "m along -n(palm) per step in the palm target")                       \
  X(double, palm_depth, 0.0,                                                                       \
    "f value the palm centre is driven to: the palm precision is palm_position max(f_palm - "      \
    "palm_depth, 0). 0 (the paper): the palm centre stops on the estimated surface; < 0: it goes " \
    "on into the estimate (towards the object's middle), held off by the palm-face collision "     \
    "points")                                                                                      \
  X(double, palm_gradient_ref, 0.0,                                                                \
    "|grad f| at or above which the palm target takes the full palm_step; below it the step "      \
    "shrinks in proportion, so the palm settles where f has its minimum instead of hopping "       \
    "across it. 0 (the paper): always the full step along the normalised gradient")                \
  X(double, hand_axis, 1e2,                                                                        \
    "precision of the hand axis; not in the original's table, Algorithm 1 makes it prop. to "      \
    "f(palm)")                                                                                     \
  X(double, thumb_height, 0.0,                                                                     \
    "precision of the thumb-height hinge, min(0, <x_palm, e_z> + thumb_rise) -> 0 (x_palm "        \
    "from the thumb to the fingers): a hand tilted towards the object does not roll its "          \
    "thumb above the fingers. 0 (the paper): the roll is free")                                    \
  X(double, tip_surface, 4e2, "precision of the fingertips on the surface")                        \
  X(double, tip_palm_near, 0.0,                                                                    \
    "the fingertips wait for the palm: their surface and alignment precisions are scaled by "      \
    "clip(1 - max(f_palm, 0) / tip_palm_near, 0, 1), so a finger does not reach the object (and "  \
    "push it) while the palm is still far. 0 (the paper): no gating")                              \
  X(double, opposition, 1e1, "precision of the opposition, times max(f_palm, 0)")                  \
  X(double, opposition_floor, 300.0,                                                               \
    "precision of the opposition that does not fade with f(palm) (the original's table has a "     \
    "constant 1e1; Algorithm 1 prop. to f(palm)): rho = opposition max(f_palm, 0) + "              \
    "opposition_floor. Tuned: 0 leaves the tips above a ball's equator")                           \
  X(double, tip_alignment, 1e3, "precision of the tip normals against the surface normal")         \
  X(double, proximal_alignment, 10.0,                                                              \
    "precision of the proximal pads' alignment; tuned, the original's 1e3 pulls into a power "     \
    "grasp")                                                                                       \
  X(double, joint_limits, 1e3, "precision of the joint-limit hinges")                              \
  X(double, table_collision, 1e5,                                                                  \
    "per metre^2 of hinge; the original's 0.1 let fingers under the table")                        \
  X(double, object_collision, 1e3, "per unit of f")                                                \
  X(double, finger_collision, 1e3, "per metre")                                                    \
  X(double, posture, 0.1, "precision of the hand home posture")                                    \
  X(double, tactile, 1e3, "precision of the tactile task")                                         \
  X(double, tactile_target, 0.02, "pad pressure the tactile task drives to")                       \
  X(double, tactile_near, 0.1, "f at a pad below which its tactile precision ramps up")            \
  X(double, tip_press, 0.0,                                                                        \
    "depth (in f) inside the estimated surface of the tip targets while a finger's pads read "     \
    "less than tactile_target (paper: \"at the surface close the fingers until the pressure "      \
    "sensors indicate the desired contact\"); fades linearly to 0 as the pressure reaches "        \
    "tactile_target. 0 (default): the tips stop on the estimated surface")                         \
  X(double, tip_press_near, 0.1,                                                                   \
    "the press starts as the farthest tip comes within this f of the surface (the fingers close "  \
    "together: one finger pressing alone pushes the object away)")                                 \
  X(double, max_step, 0.01, "rad per step, uniform scaling of the joint step")                     \
  X(bool, dynamic, false, "the dynamic form: penalise a = delta - delta_prev with H")              \
  X(double, acceleration_weight, 1e-2, "H = acceleration_weight * W")                              \
  X(Eigen::VectorXd, W, Eigen::VectorXd(),                                                         \
    "step penalty W (n,); empty = the original's diag(0.1 0.1 0.2 0.2 0.2 1 1 | 0.1 x 7) for 14 "  \
    "joints")

/// Precisions and step parameters of the controller (GPIS_GRASP_REACH_GRASP_GAINS).
struct ReachGraspGains {
#define GPIS_GRASP_GAIN_FIELD(type, name, value, doc) type name = value;
  GPIS_GRASP_REACH_GRASP_GAINS(GPIS_GRASP_GAIN_FIELD)
#undef GPIS_GRASP_GAIN_FIELD
};

/// Names of the ReachGraspGains fields, in declaration order.
inline constexpr const char* kReachGraspGainNames[] = {
#define GPIS_GRASP_FIELD_NAME(type, name, value, doc) #name,
    GPIS_GRASP_REACH_GRASP_GAINS(GPIS_GRASP_FIELD_NAME)
#undef GPIS_GRASP_FIELD_NAME
};

class ReachGraspController {
 public:
  /// model is copied; potential must be a potential on R^3; table_z the table-top height (m).
  /// Throws std::invalid_argument for bad gains or a null potential.
  ReachGraspController(const RobotModel& model, std::shared_ptr<const gpis::Potential> potential,
                       double table_z, ReachGraspGains gains = {}, GraspFrames frames = {},
                       TaskParameters params = {});

  /// One control step: q (n,), dq (n,) rad/s or empty, pressure (6,) or empty -> q_next (n,).
  /// Allocation-free. Throws std::invalid_argument for bad sizes or non-finite input.
  void step_into(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                 const Eigen::Ref<const Eigen::VectorXd>& pressure, Eigen::Ref<Eigen::VectorXd> q_next);
  /// Allocating convenience form.
  Eigen::VectorXd step(const Eigen::Ref<const Eigen::VectorXd>& q,
                       const Eigen::Ref<const Eigen::VectorXd>& dq = Eigen::VectorXd(),
                       const Eigen::Ref<const Eigen::VectorXd>& pressure = Eigen::VectorXd());

  /// Replaces the gains from the next step on (the last steps' state is kept); throws
  /// std::invalid_argument for a bad gain, as the constructor does, and then keeps the old ones.
  void set_gains(ReachGraspGains gains);
  /// Swaps the potential (e.g. a GPIS refit); throws for null or dim != 3.
  void set_potential(std::shared_ptr<const gpis::Potential> potential);
  const std::shared_ptr<const gpis::Potential>& potential() const { return potential_; }
  /// Sets targets and precisions from the already-evaluated tasks (Algorithm 1); step_into calls it.
  void blend(bool have_pressure);

  const std::vector<TaskVariable>& tasks() const { return tasks_.tasks(); }
  const GraspTasks& grasp_tasks() const { return tasks_; }
  const ReachGraspGains& gains() const { return gains_; }
  double table_z() const { return table_z_; }
  double dt() const { return gains_.dt; }
  /// f at the palm centre, at the three tips, and |sum of tip normals| after the last step.
  double palm_f() const { return tasks_.state().f[GraspTasks::kPalm]; }
  Eigen::Vector3d tip_f() const { return tasks_.state().f.segment<3>(GraspTasks::kTip0); }
  double opposition() const { return tasks_.opposition(); }
  /// The joint step of the last call after clamping, (n,), and the clamp scale applied.
  const Eigen::VectorXd& last_delta() const { return delta_; }
  double last_clamp_scale() const { return clamp_scale_; }
  /// The hand home posture used when TaskParameters gives none (the SDH's, for its 7 hand joints).
  static Eigen::VectorXd default_hand_posture();

 private:
  GraspTasks tasks_;
  std::shared_ptr<const gpis::Potential> potential_;
  double table_z_;
  ReachGraspGains gains_;
  StepSolver solver_;
  Eigen::VectorXd H_;
  Eigen::VectorXd delta_;
  Eigen::VectorXd delta_prev_;
  Eigen::VectorXd saved_delta_, saved_delta_prev_;  ///< step_into's copies, to undo a refused step
  Eigen::VectorXd empty_;
  double clamp_scale_ = 1.0;
};

}  // namespace gpis_grasp::controller
