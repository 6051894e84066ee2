#pragma once
/// @file Internals of the World shared by its units (world.cpp, multibody.cpp, motors.cpp,
/// contacts.cpp, rays.cpp): the Bullet objects, collision groups, conversions. Not installed, not
/// included outside cpp/sim.

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <btBulletDynamicsCommon.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "sim/multibody.hpp"
#include "sim/world.hpp"

#ifndef BT_USE_DOUBLE_PRECISION
#error "sim needs BT_USE_DOUBLE_PRECISION: link PkgConfig::BULLET (bullet-float64)"
#endif

namespace gpis_grasp::sim {

// Collision groups: the robot touches objects and static bodies, never itself (the controller
// keeps the fingers apart; Bullet self-collision between adjacent finger links would only jam).
constexpr int kGroupObject = 1;  // dynamic objects (Bullet's DefaultFilter, so rays hit them)
constexpr int kGroupStatic = 2;  // table, floor
constexpr int kGroupRobot = 64;  // moving robot links
constexpr int kGroupBase = 128;  // the robot's fixed base (pedestal)
// userIndex2 tags what a collision object is; userIndex carries its index.
constexpr int kTagRobot = 1;
constexpr int kTagBody = 2;

inline btVector3 bt(const Eigen::Vector3d& v) { return btVector3(v.x(), v.y(), v.z()); }
inline Eigen::Vector3d eig(const btVector3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

inline btTransform bt(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.rotation();
  btMatrix3x3 m(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2));
  return btTransform(m, bt(Eigen::Vector3d(T.translation())));
}

inline Eigen::Isometry3d eig(const btTransform& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const btMatrix3x3& m = t.getBasis();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) T.linear()(r, c) = m[r][c];
  T.translation() = eig(t.getOrigin());
  return T;
}

struct ObjectBody {
  std::unique_ptr<btCollisionShape> shape;
  std::vector<std::unique_ptr<btCollisionShape>> parts;
  std::unique_ptr<btDefaultMotionState> motion;
  std::unique_ptr<btRigidBody> body;
  ShapeKind kind;
  double mass;
};

/// A contact point with both sides identified.
struct Side {
  int body = -1;  ///< object id or -1
  int mb = -2;    ///< multibody link (-1 base) when a robot part, else -2
};

inline Side identify(const btCollisionObject* o) {
  Side s;
  if (o->getUserIndex2() == kTagRobot) {
    s.mb = o->getUserIndex();
  } else if (o->getUserIndex2() == kTagBody) {
    s.body = o->getUserIndex();
  }
  return s;
}

/// The world's state. The robot's layout (joints, links, bodies) is the MultibodyLayout base.
struct World::Impl : MultibodyLayout {
  // ---- Bullet ----
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;
  std::unique_ptr<btMultiBody> mb;
  std::vector<std::unique_ptr<btCollisionShape>> robot_shapes;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyJointMotor>> motors;            // one per multibody link
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;  // per link, may be null
  std::vector<char> limit_active;  // limit constraint currently in the world
  std::vector<ObjectBody> objects;

  // ---- commands ----
  Eigen::VectorXd target, setpoint, setpoint_velocity;

  // ---- tactile ----
  std::vector<TactilePadSpec> pads;
  std::vector<int> pad_body;  // multibody link of each pad (-1 base)
  std::vector<Eigen::Isometry3d> pad_body_T_link;
  RowMatrixXd pressure_sum;
  Eigen::VectorXd force_sum;
  int tactile_samples = 0;
  std::vector<Touch> last_touches;

  btMultiBodyLinkCollider* collider_of(int mb_link) const {
    return mb_link < 0 ? mb->getBaseCollider() : mb->getLink(mb_link).m_collider;
  }

  /// world_T_com of a multibody link (-1: base), valid after forwardKinematics.
  btTransform world_T_com(int mb_link) const {
    return mb_link < 0 ? mb->getBaseWorldTransform() : mb->getLink(mb_link).m_cachedWorldTransform;
  }

  void forward_kinematics() {
    btAlignedObjectArray<btQuaternion> w2l;
    btAlignedObjectArray<btVector3> origin;
    w2l.resize(mb->getNumLinks() + 1);
    origin.resize(mb->getNumLinks() + 1);
    mb->forwardKinematics(w2l, origin);
    mb->updateCollisionObjectWorldTransforms(w2l, origin);
  }

  /// world_T_body (the URDF frame of a body's primary link).
  Eigen::Isometry3d world_T_body(int mb_link) const {
    return eig(world_T_com(mb_link)) * bodies[mb_link + 1].body_T_com.inverse();
  }

  /// Motor targets of every multibody link from the actuated set points (mimics follow).
  void apply_setpoints();
  /// One physics step of the set-point profile (motors.cpp).
  void advance_setpoints(double dt, double acceleration);

  void sense_tactile(double dt, bool keep_touches);

  /// Joint limits are constraints, but a limit constraint costs solver rows every step whether it
  /// is active or not; so each one is in the world only while its joint is within reach of a
  /// limit (motors.cpp).
  void update_limits();

  double kp = 0.2, kd = 1.0;
};

/// Creates the Bullet world (dispatcher, broadphase, solver) with the options' gravity and solver
/// iterations, deterministic constraint order (world.cpp).
void create_bullet_world(World::Impl& m, const WorldOptions& options);
/// Builds the btMultiBody and its link colliders from the layout (multibody.cpp).
void build_multibody(World::Impl& m, const WorldOptions& options);
/// A motor per multibody link (max impulse effort * time_step) and the joint-limit constraints
/// (motors.cpp).
void add_motors(World::Impl& m, double time_step);
/// The object with id `body`; throws std::invalid_argument when out of range (world.cpp).
const ObjectBody& object(const World::Impl& m, int body);

}  // namespace gpis_grasp::sim
