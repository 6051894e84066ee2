#pragma once
/// @file The simulated world: the robot as a Bullet btMultiBody built from its robot description
/// (cpp/robot), a table and objects as rigid bodies, joint motors, tactile pads and batched ray
/// casts.
///
/// Units: world.cpp (the world and its bodies, stepping), multibody.cpp (the robot from the
/// description), motors.cpp (joint motors and commands), contacts.cpp (contacts, tactile pads),
/// rays.cpp (ray casts); world_impl.hpp holds what they share.
///
/// Bullet runs in double precision (every translation unit including Bullet headers sees
/// BT_USE_DOUBLE_PRECISION, carried by the bullet-float64 pkg-config target). This header includes
/// no Bullet header, so users of the world need not.
///
/// Frames: everything is in the URDF root frame "world" (the floor under the pedestal, z up)
/// unless named otherwise. Link poses are those of the URDF link frames (not Bullet's
/// centre-of-mass frames). Lengths in m, masses in kg, forces in N, time in s.
///
/// Determinism: the simulation has no random element; the same construction sequence and the same
/// commands give bit-identical states in one build. Sensor noise lives in the Python layer, seeded.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/arrays.hpp"
#include "robot/description.hpp"
#include "sim/contacts.hpp"
#include "sim/rays.hpp"

namespace gpis_grasp::sim {

/// A URDF file that does not exist or cannot be read (Python: FileNotFoundError).
using robot::FileNotFound;

/// Construction options of a World.
struct WorldOptions {
  double time_step = 1e-3;        ///< fixed physics step (s); must be in (0, 1e-3]
  double gravity = 9.81;          ///< magnitude of gravity along -z (m/s^2)
  /// Sequential-impulse iterations per step. 25: what the grasps run with; a resting box's contact
  /// forces then balance its weight to 0.1 %.
  int solver_iterations = 25;
  double motor_position_gain = 0.2;  ///< btMultiBodyJointMotor kp (fraction of the error per step)
  double motor_velocity_gain = 1.0;  ///< btMultiBodyJointMotor kd
  double link_friction = 1.0;     ///< friction coefficient of the robot's links (pads are rubber)
  /// Spinning (torsional) friction of the robot's links, m: a soft pad touches over a patch, not a
  /// point, so it resists the object turning about the contact normal (the soft-finger contact
  /// model; rigid point contacts let a pinched object swing about the pinch axis). Bullet combines
  /// it with the other body's friction coefficient. 0: point contacts.
  double link_spinning_friction = 0.005;
  /// Acceleration limit (rad/s^2) of the motors' set-point profile: the set point moves towards
  /// the target with a trapezoidal velocity profile bounded by this and the URDF velocity limit.
  /// 40: the grasps' (a joint reaches its velocity limit, 1.5 rad/s for the hand, in 0.04 s).
  double setpoint_acceleration = 40.0;
};

/// Kind of a rigid body added to the world.
enum class ShapeKind { Box, Cylinder, Sphere, ConvexHull, Compound, Plane };

/// The Bullet world. Not copyable; not thread-safe (one thread at a time).
class World {
 public:
  /// Builds the world from URDF text: the robot's fixed base is the URDF root; no table, no floor.
  /// Throws std::invalid_argument for an invalid URDF or options.
  World(const std::string& urdf_xml, const WorldOptions& options = WorldOptions());
  /// Builds the world from a parsed robot description (q in the description's order).
  World(const robot::Description& description, const WorldOptions& options = WorldOptions());
  /// Loads a URDF file: FileNotFound when it cannot be read.
  static std::unique_ptr<World> from_urdf_file(const std::string& path,
                                               const WorldOptions& options = WorldOptions());
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  const WorldOptions& options() const { return options_; }
  double time_step() const { return options_.time_step; }
  /// Simulated time since construction (s).
  double time() const { return time_; }
  /// Number of physics steps taken.
  long steps() const { return steps_; }

  // ---- robot description ----
  /// Actuated joints (mimic joints excluded), in the URDF's document order: the order of q.
  const std::vector<std::string>& joint_names() const;
  int num_joints() const { return static_cast<int>(joint_names().size()); }
  /// Position limits (n,), velocity limits (rad/s) and efforts (N m) of the actuated joints.
  const Eigen::VectorXd& lower_limits() const;
  const Eigen::VectorXd& upper_limits() const;
  const Eigen::VectorXd& velocity_limits() const;
  const Eigen::VectorXd& effort_limits() const;
  /// Every URDF link, in parent-first order; robot link indices in contacts refer to this list.
  const std::vector<std::string>& link_names() const;
  /// Index of a URDF link; throws std::invalid_argument for an unknown name.
  int link_index(const std::string& link) const;
  /// Number of btMultiBody links (movable URDF joints, mimic ones included).
  int num_multibody_links() const;

  // ---- robot state and commands ----
  /// Teleports the robot to q (n,) at rest (mimic joints follow) and sets the motor targets to q.
  void set_joint_positions(const Eigen::Ref<const Eigen::VectorXd>& q);
  /// Position targets (n,) for the motors, clipped to the joint limits. Between calls the motors'
  /// set point moves towards the target at no more than the joint's velocity limit, with an
  /// acceleration of at most options().setpoint_acceleration.
  void set_joint_targets(const Eigen::Ref<const Eigen::VectorXd>& q_target);
  /// Current set point of the motors (n,) (the rate-limited target).
  Eigen::VectorXd joint_setpoints() const;
  /// Joint positions and velocities (n,) of the actuated joints.
  Eigen::VectorXd joint_positions() const;
  Eigen::VectorXd joint_velocities() const;
  /// Positions of all btMultiBody joints (mimic ones included), in URDF document order of the
  /// movable joints, shape (num_multibody_links,).
  Eigen::VectorXd multibody_joint_positions() const;
  /// Motor torques of the last step (n,) (applied impulse / time step; for a mimic-coupled
  /// actuated joint, its own motor only).
  Eigen::VectorXd joint_motor_torques() const;

  /// world_T_link of a URDF link (its URDF frame).
  Eigen::Isometry3d link_pose(int link) const;
  /// Poses of links: (L, 16), each row a row-major 4x4 world_T_link.
  RowMatrixXd link_poses(const std::vector<int>& links) const;

  // ---- bodies: boxes, cylinders, spheres, convex hulls; mass 0 = static ----
  /// A box of full size `size` (3,) with centre pose world_T_body. Returns its object id.
  int add_box(const Eigen::Vector3d& size, const Eigen::Isometry3d& world_T_body, double mass,
              double friction);
  /// A cylinder along the body's z, radius and full height.
  int add_cylinder(double radius, double height, const Eigen::Isometry3d& world_T_body, double mass,
                   double friction);
  int add_sphere(double radius, const Eigen::Isometry3d& world_T_body, double mass, double friction);
  /// A convex hull of `vertices` (N, 3) in the body frame; the body frame should be at the
  /// centre of mass (inertia is taken from the hull's bounding box about the body origin).
  int add_convex_hull(const Eigen::Ref<const Points>& vertices, const Eigen::Isometry3d& world_T_body,
                      double mass, double friction);
  /// A compound of convex hulls (a convex decomposition): `vertices` (N, 3) stacked, `part` (N,)
  /// giving each vertex's hull index 0..K-1, all in the body frame.
  int add_convex_compound(const Eigen::Ref<const Points>& vertices,
                          const Eigen::Ref<const Eigen::VectorXi>& part,
                          const Eigen::Isometry3d& world_T_body, double mass, double friction);
  /// A static plane z = height (the floor).
  int add_ground_plane(double height, double friction);
  int num_bodies() const;
  double body_mass(int body) const;
  ShapeKind body_kind(int body) const;
  /// world_T_body of an object (centre of mass frame).
  Eigen::Isometry3d body_pose(int body) const;
  void set_body_pose(int body, const Eigen::Isometry3d& world_T_body);
  /// Linear (3,) and angular (3,) velocity of a body in world.
  Eigen::Vector3d body_linear_velocity(int body) const;
  Eigen::Vector3d body_angular_velocity(int body) const;
  /// Sets rolling and spinning friction of a body (resists a ball's rolling).
  void set_body_rolling_friction(int body, double rolling, double spinning);

  // ---- stepping ----
  /// Advances by `n` fixed physics steps (n >= 1).
  void step(int n = 1);

  // ---- contacts and touch ----
  /// Every contact point with a non-negative separation threshold crossed, after the last step.
  std::vector<ContactPoint> contacts() const;
  /// Sum of the contact forces acting on a body over the last step (3,), N.
  Eigen::Vector3d body_contact_force(int body) const;
  /// Configures the tactile pads; replaces earlier ones. Throws std::invalid_argument for unknown
  /// links or inconsistent shapes.
  void set_tactile_pads(const std::vector<TactilePadSpec>& pads);
  int num_tactile_pads() const;
  const TactilePadSpec& tactile_pad(int pad) const;
  /// The tactile state averaged over the physics steps of the last step() call.
  TactileReading tactile() const;

  // ---- sensing ----
  /// Casts N rays from[i] -> to[i] (N, 3) against everything (robot links too). Closest hit.
  RayHits ray_cast(const Eigen::Ref<const Points>& from, const Eigen::Ref<const Points>& to) const;

 /// Implementation detail (Bullet objects); public only so that the .cpp's helpers can name it.
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  WorldOptions options_;
  double time_ = 0.0;
  long steps_ = 0;
};

}  // namespace gpis_grasp::sim
