#include "sim/world.hpp"

#include <btBulletDynamicsCommon.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <urdf_parser/urdf_parser.h>

#ifndef BT_USE_DOUBLE_PRECISION
#error "the sim library must be built with BT_USE_DOUBLE_PRECISION (link PkgConfig::BULLET from bullet-float64)"
#endif

namespace gpis_grasp::sim {
namespace {

// Collision groups: the robot touches objects and static bodies, never itself (the controller
// keeps the fingers apart; Bullet self-collision between adjacent finger links would only jam).
constexpr int kGroupObject = 1;   // dynamic objects (Bullet's DefaultFilter, so rays hit them)
constexpr int kGroupStatic = 2;   // table, floor
constexpr int kGroupRobot = 64;   // moving robot links
constexpr int kGroupBase = 128;   // the robot's fixed base (pedestal)
// userIndex2 tags what a collision object is; userIndex carries its index.
constexpr int kTagRobot = 1;
constexpr int kTagBody = 2;

btVector3 bt(const Eigen::Vector3d& v) { return btVector3(v.x(), v.y(), v.z()); }
Eigen::Vector3d eig(const btVector3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

btTransform bt(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.rotation();
  btMatrix3x3 m(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2));
  return btTransform(m, bt(Eigen::Vector3d(T.translation())));
}

Eigen::Isometry3d eig(const btTransform& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const btMatrix3x3& m = t.getBasis();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) T.linear()(r, c) = m[r][c];
  T.translation() = eig(t.getOrigin());
  return T;
}

Eigen::Isometry3d eig(const urdf::Pose& p) {
  double x, y, z, w;
  p.rotation.getQuaternion(x, y, z, w);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return T;
}

/// Names of the <joint> elements in document order (comments skipped); urdfdom keeps a sorted map.
std::vector<std::string> joints_in_document_order(const std::string& xml) {
  std::string text;
  text.reserve(xml.size());
  for (std::size_t i = 0; i < xml.size();) {
    if (xml.compare(i, 4, "<!--") == 0) {
      const std::size_t end = xml.find("-->", i + 4);
      i = end == std::string::npos ? xml.size() : end + 3;
    } else {
      text.push_back(xml[i++]);
    }
  }
  std::vector<std::string> names;
  for (std::size_t i = text.find("<joint"); i != std::string::npos; i = text.find("<joint", i + 6)) {
    const char next = i + 6 < text.size() ? text[i + 6] : '>';
    if (!(next == ' ' || next == '\t' || next == '\n' || next == '\r')) continue;  // <joint_...>
    const std::size_t tag_end = text.find('>', i);
    const std::string tag = text.substr(i, tag_end - i);
    std::size_t at = tag.find("name");
    while (at != std::string::npos) {
      std::size_t k = at + 4;
      while (k < tag.size() && std::isspace(static_cast<unsigned char>(tag[k]))) ++k;
      if (k < tag.size() && tag[k] == '=') {
        ++k;
        while (k < tag.size() && std::isspace(static_cast<unsigned char>(tag[k]))) ++k;
        const char quote = tag[k];
        const std::size_t close = tag.find(quote, k + 1);
        names.push_back(tag.substr(k + 1, close - k - 1));
        break;
      }
      at = tag.find("name", at + 4);
    }
  }
  return names;
}

/// A URDF link as seen from the body (multibody link) it is rigidly part of.
struct LinkInfo {
  std::string name;
  int body = -1;                 ///< multibody link index, -1 for the base
  Eigen::Isometry3d body_T_link;  ///< fixed offset from the body's primary link frame
};

/// One btMultiBody link: a movable URDF joint and everything rigidly attached to its child.
struct BodyInfo {
  std::string joint;        ///< movable URDF joint (empty for the base)
  std::string primary;      ///< URDF child link of the joint (the root link for the base)
  int parent = -1;          ///< parent multibody link (-1: the base)
  double mass = 0.0;
  Eigen::Vector3d com = Eigen::Vector3d::Zero();       ///< centre of mass in the body frame
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();   ///< about the com, body axes
  Eigen::Isometry3d body_T_com = Eigen::Isometry3d::Identity();  ///< principal inertial frame
  Eigen::Vector3d principal = Eigen::Vector3d::Zero();
  Eigen::Isometry3d parent_T_joint = Eigen::Isometry3d::Identity();  ///< in the parent body frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();     ///< joint axis in the joint (= body) frame
  bool prismatic = false;
  int actuated = -1;        ///< index into q of the joint driving this one
  double multiplier = 1.0;  ///< q_body = multiplier * q[actuated] + offset
  double offset = 0.0;
  double lower = -INFINITY, upper = INFINITY;
  double effort = 0.0, velocity = 0.0;
  std::vector<std::pair<Eigen::Isometry3d, urdf::GeometrySharedPtr>> collisions;  ///< body frame
};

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

Side identify(const btCollisionObject* o) {
  Side s;
  if (o->getUserIndex2() == kTagRobot) {
    s.mb = o->getUserIndex();
  } else if (o->getUserIndex2() == kTagBody) {
    s.body = o->getUserIndex();
  }
  return s;
}

}  // namespace

struct World::Impl {
  // ---- description ----
  std::vector<std::string> joint_names;
  Eigen::VectorXd lower, upper, velocity, effort;
  std::vector<LinkInfo> links;  // parent-first
  std::vector<std::string> link_names;
  std::map<std::string, int> link_index;
  std::vector<BodyInfo> bodies;  // index 0 = base, i + 1 = multibody link i
  std::vector<int> primary_link_of_mb;  // multibody link (+1) -> URDF link index

  // ---- Bullet ----
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;
  std::unique_ptr<btMultiBody> mb;
  std::vector<std::unique_ptr<btCollisionShape>> robot_shapes;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyJointMotor>> motors;  // one per multibody link
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;  // per link, may be null
  std::vector<char> limit_active;  // limit constraint currently in the world
  std::vector<ObjectBody> objects;

  // ---- commands ----
  Eigen::VectorXd target, setpoint, setpoint_velocity;

  // ---- tactile ----
  std::vector<TactilePadSpec> pads;
  std::vector<int> pad_body;               // multibody link of each pad (-1 base)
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

  void apply_setpoints() {
    for (int i = 0; i < mb->getNumLinks(); ++i) {
      const BodyInfo& b = bodies[i + 1];
      if (b.actuated < 0) continue;
      const double s = b.multiplier * setpoint[b.actuated] + b.offset;
      const double v = b.multiplier * setpoint_velocity[b.actuated];
      motors[i]->setPositionTarget(s, kp);
      motors[i]->setVelocityTarget(v, kd);
    }
  }

  void sense_tactile(double dt, bool keep_touches);

  /// Joint limits are constraints, but a limit constraint costs solver rows every step whether it
  /// is active or not; so each one is in the world only while its joint is within reach of a
  /// limit (kLimitBand, far more than one step can move at the velocity limits and beyond).
  void update_limits() {
    constexpr double kLimitBand = 0.05;  // rad (or m); a joint moves <= 0.002 per 1 ms step
    for (int i = 0; i < mb->getNumLinks(); ++i) {
      if (!limits[static_cast<std::size_t>(i)]) continue;
      const BodyInfo& b = bodies[static_cast<std::size_t>(i) + 1];
      const double q = mb->getJointPos(i);
      const bool near = q < b.lower + kLimitBand || q > b.upper - kLimitBand;
      char& active = limit_active[static_cast<std::size_t>(i)];
      if (near && !active) world->addMultiBodyConstraint(limits[static_cast<std::size_t>(i)].get());
      if (!near && active) world->removeMultiBodyConstraint(limits[static_cast<std::size_t>(i)].get());
      active = near;
    }
  }

  double kp = 0.2, kd = 1.0;
};

namespace {

void add_inertial(BodyInfo& b, const urdf::Link& link, const Eigen::Isometry3d& body_T_link) {
  if (!link.inertial || link.inertial->mass <= 0.0) return;
  const auto& in = *link.inertial;
  const Eigen::Isometry3d body_T_in = body_T_link * eig(in.origin);
  Eigen::Matrix3d I;
  I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
  const Eigen::Matrix3d R = body_T_in.linear();
  const Eigen::Matrix3d I_body = R * I * R.transpose();
  const Eigen::Vector3d c = body_T_in.translation();
  // Combine about the new centre of mass (parallel-axis theorem).
  const double m_new = b.mass + in.mass;
  const Eigen::Vector3d com_new = (b.mass * b.com + in.mass * c) / m_new;
  auto shift = [](double m, const Eigen::Vector3d& d) {
    return (m * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose())).eval();
  };
  b.inertia = b.inertia + shift(b.mass, b.com - com_new) + I_body + shift(in.mass, c - com_new);
  b.com = com_new;
  b.mass = m_new;
}

void finish_inertial(BodyInfo& b, bool is_base) {
  if (b.mass <= 0.0) {
    if (is_base) return;
    // A movable link without mass would make the articulated-body inertia singular.
    b.mass = 1e-3;
    b.inertia = 1e-7 * Eigen::Matrix3d::Identity();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(b.inertia);
  Eigen::Matrix3d V = es.eigenvectors();
  if (V.determinant() < 0) V.col(2) = -V.col(2);
  b.principal = es.eigenvalues().cwiseMax(1e-9);
  b.body_T_com = Eigen::Isometry3d::Identity();
  b.body_T_com.linear() = V;
  b.body_T_com.translation() = b.com;
}

std::unique_ptr<btCollisionShape> make_geometry(const urdf::Geometry& g) {
  switch (g.type) {
    case urdf::Geometry::BOX: {
      const auto& box = static_cast<const urdf::Box&>(g);
      return std::make_unique<btBoxShape>(btVector3(box.dim.x / 2, box.dim.y / 2, box.dim.z / 2));
    }
    case urdf::Geometry::CYLINDER: {
      const auto& cyl = static_cast<const urdf::Cylinder&>(g);
      return std::make_unique<btCylinderShapeZ>(btVector3(cyl.radius, cyl.radius, cyl.length / 2));
    }
    case urdf::Geometry::SPHERE:
      return std::make_unique<btSphereShape>(static_cast<const urdf::Sphere&>(g).radius);
    default:
      return nullptr;  // meshes in the URDF: the robot description here has none
  }
}

void check_pose(const Eigen::Isometry3d& T, const char* name) {
  if (!T.matrix().allFinite())
    throw std::invalid_argument(std::string(name) + " has non-finite entries");
  const Eigen::Matrix3d R = T.linear();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6)
    throw std::invalid_argument(std::string(name) + " has a rotation part that is not orthonormal");
}

void check_body_args(double mass, double friction) {
  if (!(mass >= 0.0) || !std::isfinite(mass))
    throw std::invalid_argument("mass must be finite and >= 0 (0 = static), got " + std::to_string(mass));
  if (!(friction >= 0.0) || !std::isfinite(friction))
    throw std::invalid_argument("friction must be finite and >= 0, got " + std::to_string(friction));
}

}  // namespace

World::World(const std::string& urdf_xml, const WorldOptions& options)
    : impl_(std::make_unique<Impl>()), options_(options) {
  if (!(options.time_step > 0.0 && options.time_step <= 1e-3))
    throw std::invalid_argument("options.time_step must be in (0, 1e-3] s, got " +
                                std::to_string(options.time_step));
  if (options.solver_iterations < 1)
    throw std::invalid_argument("options.solver_iterations must be >= 1");
  if (!(options.setpoint_acceleration > 0.0))
    throw std::invalid_argument("options.setpoint_acceleration must be > 0");
  if (!(options.motor_position_gain > 0.0 && options.motor_position_gain <= 1.0))
    throw std::invalid_argument("options.motor_position_gain must be in (0, 1]");
  if (!(options.link_friction >= 0.0) || !std::isfinite(options.link_friction))
    throw std::invalid_argument("options.link_friction must be finite and >= 0");
  if (!(options.link_spinning_friction >= 0.0) || !std::isfinite(options.link_spinning_friction))
    throw std::invalid_argument("options.link_spinning_friction must be finite and >= 0 (m)");
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(urdf_xml);
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("urdf_xml is not a valid URDF: ") + e.what());
  }
  if (!model || !model->getRoot()) throw std::invalid_argument("urdf_xml is not a valid URDF");
  Impl& m = *impl_;
  m.kp = options.motor_position_gain;
  m.kd = options.motor_velocity_gain;

  // ---- actuated joints: movable, not mimic, in document order ----
  std::vector<std::string> order = joints_in_document_order(urdf_xml);
  for (const auto& [name, joint] : model->joints_) {
    if (std::find(order.begin(), order.end(), name) == order.end()) order.push_back(name);
  }
  std::map<std::string, int> doc_rank;
  for (std::size_t i = 0; i < order.size(); ++i) doc_rank[order[i]] = static_cast<int>(i);
  std::map<std::string, int> actuated_index;
  std::vector<double> lo, hi, vel, eff;
  for (const std::string& name : order) {
    const auto it = model->joints_.find(name);
    if (it == model->joints_.end()) continue;
    const urdf::Joint& j = *it->second;
    if (j.type == urdf::Joint::FIXED || j.mimic) continue;
    if (j.type == urdf::Joint::FLOATING || j.type == urdf::Joint::PLANAR)
      throw std::invalid_argument("joint '" + name + "' is floating or planar: not supported");
    actuated_index[name] = static_cast<int>(m.joint_names.size());
    m.joint_names.push_back(name);
    const bool continuous = j.type == urdf::Joint::CONTINUOUS;
    lo.push_back(continuous || !j.limits ? -INFINITY : j.limits->lower);
    hi.push_back(continuous || !j.limits ? INFINITY : j.limits->upper);
    vel.push_back(j.limits && j.limits->velocity > 0 ? j.limits->velocity : 1.0);
    eff.push_back(j.limits && j.limits->effort > 0 ? j.limits->effort : 1.0);
  }
  const int n = static_cast<int>(m.joint_names.size());
  m.lower = Eigen::Map<Eigen::VectorXd>(lo.data(), n);
  m.upper = Eigen::Map<Eigen::VectorXd>(hi.data(), n);
  m.velocity = Eigen::Map<Eigen::VectorXd>(vel.data(), n);
  m.effort = Eigen::Map<Eigen::VectorXd>(eff.data(), n);

  // ---- walk the tree parent-first; a movable joint starts a new body ----
  BodyInfo base;
  base.primary = model->getRoot()->name;
  m.bodies.push_back(base);
  struct Item {
    urdf::LinkConstSharedPtr link;
    int body;  // multibody index (-1 base)
    Eigen::Isometry3d body_T_link;
  };
  std::vector<Item> stack{{model->getRoot(), -1, Eigen::Isometry3d::Identity()}};
  while (!stack.empty()) {
    Item it = stack.back();
    stack.pop_back();
    const int li = static_cast<int>(m.links.size());
    m.links.push_back({it.link->name, it.body, it.body_T_link});
    m.link_index[it.link->name] = li;
    BodyInfo& b = m.bodies[it.body + 1];
    add_inertial(b, *it.link, it.body_T_link);
    for (const auto& c : it.link->collision_array) {
      if (c && c->geometry) b.collisions.emplace_back(it.body_T_link * eig(c->origin), c->geometry);
    }
    // Children in reverse document order onto the stack, so they pop in document order.
    std::vector<urdf::JointSharedPtr> kids(it.link->child_joints.begin(), it.link->child_joints.end());
    std::sort(kids.begin(), kids.end(), [&](const auto& a, const auto& c) {
      return doc_rank[a->name] > doc_rank[c->name];
    });
    for (const auto& j : kids) {
      const urdf::LinkConstSharedPtr child = model->getLink(j->child_link_name);
      const Eigen::Isometry3d body_T_joint = it.body_T_link * eig(j->parent_to_joint_origin_transform);
      if (j->type == urdf::Joint::FIXED) {
        stack.push_back({child, it.body, body_T_joint});
        continue;
      }
      BodyInfo nb;
      nb.joint = j->name;
      nb.primary = child->name;
      nb.parent = it.body;
      nb.parent_T_joint = body_T_joint;
      Eigen::Vector3d axis(j->axis.x, j->axis.y, j->axis.z);
      if (axis.norm() < 1e-12) throw std::invalid_argument("joint '" + j->name + "' has a zero axis");
      nb.axis = axis.normalized();
      nb.prismatic = j->type == urdf::Joint::PRISMATIC;
      const bool continuous = j->type == urdf::Joint::CONTINUOUS;
      if (j->limits) {
        nb.lower = continuous ? -INFINITY : j->limits->lower;
        nb.upper = continuous ? INFINITY : j->limits->upper;
        nb.effort = j->limits->effort > 0 ? j->limits->effort : 1.0;
        nb.velocity = j->limits->velocity > 0 ? j->limits->velocity : 1.0;
      }
      if (j->mimic) {
        const auto a = actuated_index.find(j->mimic->joint_name);
        if (a == actuated_index.end())
          throw std::invalid_argument("mimic joint '" + j->name + "' follows '" +
                                      j->mimic->joint_name + "', which is not an actuated joint");
        nb.actuated = a->second;
        nb.multiplier = j->mimic->multiplier;
        nb.offset = j->mimic->offset;
      } else {
        nb.actuated = actuated_index.at(j->name);
      }
      m.bodies.push_back(nb);
      stack.push_back({child, static_cast<int>(m.bodies.size()) - 2, Eigen::Isometry3d::Identity()});
    }
  }
  for (std::size_t i = 0; i < m.bodies.size(); ++i) finish_inertial(m.bodies[i], i == 0);
  for (const auto& l : m.links) m.link_names.push_back(l.name);
  m.primary_link_of_mb.resize(m.bodies.size());
  for (std::size_t i = 0; i < m.bodies.size(); ++i) m.primary_link_of_mb[i] = m.link_index.at(m.bodies[i].primary);

  // ---- Bullet world ----
  m.config = std::make_unique<btDefaultCollisionConfiguration>();
  m.dispatcher = std::make_unique<btCollisionDispatcher>(m.config.get());
  m.broadphase = std::make_unique<btDbvtBroadphase>();
  m.solver = std::make_unique<btMultiBodyConstraintSolver>();
  m.world = std::make_unique<btMultiBodyDynamicsWorld>(m.dispatcher.get(), m.broadphase.get(),
                                                        m.solver.get(), m.config.get());
  m.world->setGravity(btVector3(0, 0, -options.gravity));
  m.world->getSolverInfo().m_numIterations = options.solver_iterations;
  // Deterministic: no randomised constraint order.
  m.world->getSolverInfo().m_solverMode &= ~SOLVER_RANDMIZE_ORDER;

  // ---- the multibody (frames: Bullet link frames are the principal inertial frames) ----
  const int nl = static_cast<int>(m.bodies.size()) - 1;
  const BodyInfo& b0 = m.bodies[0];
  m.mb = std::make_unique<btMultiBody>(nl, b0.mass, bt(b0.principal), /*fixedBase=*/true,
                                       /*canSleep=*/false);
  m.mb->setBaseWorldTransform(bt(b0.body_T_com));
  for (int i = 0; i < nl; ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    const BodyInfo& p = m.bodies[b.parent + 1];
    const Eigen::Isometry3d offA = p.body_T_com.inverse() * b.parent_T_joint;
    const Eigen::Isometry3d offB = b.body_T_com.inverse();
    const Eigen::Quaterniond rot(Eigen::Matrix3d(offB.linear() * offA.linear().transpose()));
    const btQuaternion q(rot.x(), rot.y(), rot.z(), rot.w());
    const Eigen::Vector3d axis = offB.linear() * b.axis;
    const Eigen::Vector3d pivot_to_com = -offB.translation();
    if (b.prismatic) {
      m.mb->setupPrismatic(i, b.mass, bt(b.principal), b.parent, q, bt(axis),
                           bt(Eigen::Vector3d(offA.translation())), bt(pivot_to_com), true);
    } else {
      m.mb->setupRevolute(i, b.mass, bt(b.principal), b.parent, q, bt(axis),
                          bt(Eigen::Vector3d(offA.translation())), bt(pivot_to_com), true);
    }
  }
  m.mb->finalizeMultiDof();
  m.mb->setHasSelfCollision(false);
  m.mb->setLinearDamping(0.0);
  m.mb->setAngularDamping(0.0);
  m.mb->setUseGyroTerm(true);
  m.world->addMultiBody(m.mb.get(), kGroupRobot, kGroupObject | kGroupStatic);

  for (int i = -1; i < nl; ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.collisions.empty()) continue;
    auto compound = std::make_unique<btCompoundShape>();
    const Eigen::Isometry3d com_T_body = b.body_T_com.inverse();
    for (const auto& [body_T_geom, geom] : b.collisions) {
      auto shape = make_geometry(*geom);
      if (!shape) continue;
      compound->addChildShape(bt(Eigen::Isometry3d(com_T_body * body_T_geom)), shape.get());
      m.robot_shapes.push_back(std::move(shape));
    }
    auto col = std::make_unique<btMultiBodyLinkCollider>(m.mb.get(), i);
    col->setCollisionShape(compound.get());
    col->setFriction(options.link_friction);
    col->setSpinningFriction(options.link_spinning_friction);
    col->setUserIndex(i);
    col->setUserIndex2(kTagRobot);
    m.robot_shapes.push_back(std::move(compound));
    if (i < 0) {
      col->setCollisionFlags(col->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
      m.world->addCollisionObject(col.get(), kGroupBase, kGroupObject);
      m.mb->setBaseCollider(col.get());
    } else {
      m.world->addCollisionObject(col.get(), kGroupRobot, kGroupObject | kGroupStatic);
      m.mb->getLink(i).m_collider = col.get();
    }
    m.colliders.push_back(std::move(col));
  }

  // ---- motors and limits ----
  const double dt = options.time_step;
  for (int i = 0; i < nl; ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    const double max_impulse = b.effort * dt;
    auto motor = std::make_unique<btMultiBodyJointMotor>(m.mb.get(), i, 0.0, max_impulse);
    motor->setPositionTarget(0.0, m.kp);
    motor->setVelocityTarget(0.0, m.kd);
    m.world->addMultiBodyConstraint(motor.get());
    m.motors.push_back(std::move(motor));
    if (std::isfinite(b.lower) && std::isfinite(b.upper)) {
      m.limits.push_back(std::make_unique<btMultiBodyJointLimitConstraint>(m.mb.get(), i, b.lower, b.upper));
    } else {
      m.limits.push_back(nullptr);
    }
    m.limit_active.push_back(0);
  }
  m.target = Eigen::VectorXd::Zero(n).cwiseMax(m.lower).cwiseMin(m.upper);
  set_joint_positions(m.target);
}

std::unique_ptr<World> World::from_urdf_file(const std::string& path, const WorldOptions& options) {
  std::ifstream in(path);
  if (!in) throw FileNotFound("URDF file not found or unreadable: " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return std::make_unique<World>(ss.str(), options);
}

World::~World() {
  Impl& m = *impl_;
  if (!m.world) return;
  for (auto& o : m.objects) m.world->removeRigidBody(o.body.get());
  for (auto& c : m.motors) m.world->removeMultiBodyConstraint(c.get());
  for (std::size_t i = 0; i < m.limits.size(); ++i)
    if (m.limit_active[i]) m.world->removeMultiBodyConstraint(m.limits[i].get());
  for (auto& c : m.colliders) m.world->removeCollisionObject(c.get());
  m.world->removeMultiBody(m.mb.get());
}

const std::vector<std::string>& World::joint_names() const { return impl_->joint_names; }
const Eigen::VectorXd& World::lower_limits() const { return impl_->lower; }
const Eigen::VectorXd& World::upper_limits() const { return impl_->upper; }
const Eigen::VectorXd& World::velocity_limits() const { return impl_->velocity; }
const Eigen::VectorXd& World::effort_limits() const { return impl_->effort; }
int World::num_multibody_links() const { return impl_->mb->getNumLinks(); }

const std::vector<std::string>& World::link_names() const { return impl_->link_names; }

int World::link_index(const std::string& link) const {
  const auto it = impl_->link_index.find(link);
  if (it == impl_->link_index.end()) throw std::invalid_argument("link '" + link + "' is not a URDF link");
  return it->second;
}

namespace {
void check_q(const Eigen::Ref<const Eigen::VectorXd>& q, int n, const char* name) {
  if (q.size() != n)
    throw std::invalid_argument(std::string(name) + " has " + std::to_string(q.size()) +
                                " entries, expected " + std::to_string(n));
  if (!q.allFinite()) throw std::invalid_argument(std::string(name) + " has non-finite entries");
}
}  // namespace

void World::set_joint_positions(const Eigen::Ref<const Eigen::VectorXd>& q) {
  Impl& m = *impl_;
  check_q(q, num_joints(), "q");
  const Eigen::VectorXd qc = q.cwiseMax(m.lower).cwiseMin(m.upper);
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    const double qi = b.actuated < 0 ? 0.0 : b.multiplier * qc[b.actuated] + b.offset;
    m.mb->setJointPos(i, qi);
    m.mb->setJointVel(i, 0.0);
  }
  m.target = qc;
  m.setpoint = qc;
  m.setpoint_velocity = Eigen::VectorXd::Zero(qc.size());
  m.apply_setpoints();
  m.forward_kinematics();
}

void World::set_joint_targets(const Eigen::Ref<const Eigen::VectorXd>& q_target) {
  check_q(q_target, num_joints(), "q_target");
  impl_->target = q_target.cwiseMax(impl_->lower).cwiseMin(impl_->upper);
}

Eigen::VectorXd World::joint_setpoints() const { return impl_->setpoint; }

Eigen::VectorXd World::joint_positions() const {
  const Impl& m = *impl_;
  Eigen::VectorXd q(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated]) q[b.actuated] = m.mb->getJointPos(i);
  }
  return q;
}

Eigen::VectorXd World::joint_velocities() const {
  const Impl& m = *impl_;
  Eigen::VectorXd v(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated]) v[b.actuated] = m.mb->getJointVel(i);
  }
  return v;
}

Eigen::VectorXd World::multibody_joint_positions() const {
  const Impl& m = *impl_;
  Eigen::VectorXd q(m.mb->getNumLinks());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) q[i] = m.mb->getJointPos(i);
  return q;
}

Eigen::VectorXd World::joint_motor_torques() const {
  const Impl& m = *impl_;
  Eigen::VectorXd t = Eigen::VectorXd::Zero(num_joints());
  for (int i = 0; i < m.mb->getNumLinks(); ++i) {
    const BodyInfo& b = m.bodies[i + 1];
    if (b.actuated >= 0 && b.joint == m.joint_names[b.actuated])
      t[b.actuated] = m.motors[i]->getAppliedImpulse(0) / options_.time_step;
  }
  return t;
}

Eigen::Isometry3d World::link_pose(int link) const {
  const Impl& m = *impl_;
  if (link < 0 || link >= static_cast<int>(m.links.size()))
    throw std::invalid_argument("link index " + std::to_string(link) + " out of range [0, " +
                                std::to_string(m.links.size()) + ")");
  const LinkInfo& l = m.links[link];
  return m.world_T_body(l.body) * l.body_T_link;
}

RowMatrixXd World::link_poses(const std::vector<int>& links) const {
  RowMatrixXd out(static_cast<Eigen::Index>(links.size()), 16);
  for (std::size_t k = 0; k < links.size(); ++k) {
    const Eigen::Matrix4d T = link_pose(links[k]).matrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) out(static_cast<Eigen::Index>(k), 4 * r + c) = T(r, c);
  }
  return out;
}

// ---- bodies ----
namespace {
int add_object(World::Impl& m, std::unique_ptr<btCollisionShape> shape,
               std::vector<std::unique_ptr<btCollisionShape>> parts, ShapeKind kind,
               const Eigen::Isometry3d& world_T_body, double mass, double friction) {
  btVector3 inertia(0, 0, 0);
  if (mass > 0) shape->calculateLocalInertia(mass, inertia);
  ObjectBody o;
  o.motion = std::make_unique<btDefaultMotionState>(bt(world_T_body));
  btRigidBody::btRigidBodyConstructionInfo info(mass, o.motion.get(), shape.get(), inertia);
  info.m_friction = friction;
  info.m_restitution = 0.0;
  o.body = std::make_unique<btRigidBody>(info);
  o.body->setActivationState(DISABLE_DEACTIVATION);  // sleeping bodies would miss the hand
  const int id = static_cast<int>(m.objects.size());
  o.body->setUserIndex(id);
  o.body->setUserIndex2(kTagBody);
  o.shape = std::move(shape);
  o.parts = std::move(parts);
  o.kind = kind;
  o.mass = mass;
  if (mass > 0) {
    m.world->addRigidBody(o.body.get(), kGroupObject, kGroupObject | kGroupStatic | kGroupRobot | kGroupBase);
  } else {
    m.world->addRigidBody(o.body.get(), kGroupStatic, kGroupObject | kGroupRobot);
  }
  m.objects.push_back(std::move(o));
  return id;
}
}  // namespace

int World::add_box(const Eigen::Vector3d& size, const Eigen::Isometry3d& world_T_body, double mass,
                   double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (!(size.array() > 0).all() || !size.allFinite())
    throw std::invalid_argument("size must have three positive entries");
  return add_object(*impl_, std::make_unique<btBoxShape>(bt(Eigen::Vector3d(0.5 * size))), {},
                    ShapeKind::Box, world_T_body, mass, friction);
}

int World::add_cylinder(double radius, double height, const Eigen::Isometry3d& world_T_body,
                        double mass, double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (!(radius > 0) || !(height > 0)) throw std::invalid_argument("radius and height must be > 0");
  return add_object(*impl_, std::make_unique<btCylinderShapeZ>(btVector3(radius, radius, 0.5 * height)),
                    {}, ShapeKind::Cylinder, world_T_body, mass, friction);
}

int World::add_sphere(double radius, const Eigen::Isometry3d& world_T_body, double mass,
                      double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (!(radius > 0)) throw std::invalid_argument("radius must be > 0");
  return add_object(*impl_, std::make_unique<btSphereShape>(radius), {}, ShapeKind::Sphere,
                    world_T_body, mass, friction);
}

namespace {
std::unique_ptr<btConvexHullShape> hull_of(const Eigen::Ref<const Points>& v, const std::vector<int>& rows) {
  auto hull = std::make_unique<btConvexHullShape>();
  for (int r : rows) hull->addPoint(btVector3(v(r, 0), v(r, 1), v(r, 2)), false);
  hull->recalcLocalAabb();
  hull->optimizeConvexHull();
  // A small margin: the default 4 cm would inflate hand-sized objects (and ray hits) visibly.
  hull->setMargin(5e-4);
  return hull;
}
}  // namespace

int World::add_convex_hull(const Eigen::Ref<const Points>& vertices, const Eigen::Isometry3d& world_T_body,
                           double mass, double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (vertices.rows() < 4) throw std::invalid_argument("vertices needs at least 4 rows, got " +
                                                       std::to_string(vertices.rows()));
  if (!vertices.allFinite()) throw std::invalid_argument("vertices has non-finite entries");
  std::vector<int> rows(static_cast<std::size_t>(vertices.rows()));
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = static_cast<int>(i);
  return add_object(*impl_, hull_of(vertices, rows), {}, ShapeKind::ConvexHull, world_T_body, mass, friction);
}

int World::add_convex_compound(const Eigen::Ref<const Points>& vertices,
                               const Eigen::Ref<const Eigen::VectorXi>& part,
                               const Eigen::Isometry3d& world_T_body, double mass, double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (part.size() != vertices.rows())
    throw std::invalid_argument("part has " + std::to_string(part.size()) + " entries, vertices has " +
                                std::to_string(vertices.rows()) + " rows");
  if (!vertices.allFinite()) throw std::invalid_argument("vertices has non-finite entries");
  if (part.size() == 0 || part.minCoeff() < 0) throw std::invalid_argument("part must be non-empty and >= 0");
  std::vector<std::vector<int>> groups(static_cast<std::size_t>(part.maxCoeff()) + 1);
  for (Eigen::Index i = 0; i < part.size(); ++i) groups[static_cast<std::size_t>(part[i])].push_back(static_cast<int>(i));
  auto compound = std::make_unique<btCompoundShape>();
  std::vector<std::unique_ptr<btCollisionShape>> parts;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (groups[g].size() < 4)
      throw std::invalid_argument("hull " + std::to_string(g) + " of part has fewer than 4 vertices");
    auto hull = hull_of(vertices, groups[g]);
    btTransform id;
    id.setIdentity();
    compound->addChildShape(id, hull.get());
    parts.push_back(std::move(hull));
  }
  return add_object(*impl_, std::move(compound), std::move(parts), ShapeKind::Compound, world_T_body,
                    mass, friction);
}

int World::add_ground_plane(double height, double friction) {
  check_body_args(0.0, friction);
  return add_object(*impl_, std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), height), {},
                    ShapeKind::Plane, Eigen::Isometry3d::Identity(), 0.0, friction);
}

namespace {
const ObjectBody& object(const World::Impl& m, int body) {
  if (body < 0 || body >= static_cast<int>(m.objects.size()))
    throw std::invalid_argument("body " + std::to_string(body) + " out of range [0, " +
                                std::to_string(m.objects.size()) + ")");
  return m.objects[static_cast<std::size_t>(body)];
}
}  // namespace

int World::num_bodies() const { return static_cast<int>(impl_->objects.size()); }
double World::body_mass(int body) const { return object(*impl_, body).mass; }
ShapeKind World::body_kind(int body) const { return object(*impl_, body).kind; }

Eigen::Isometry3d World::body_pose(int body) const {
  return eig(object(*impl_, body).body->getWorldTransform());
}

void World::set_body_pose(int body, const Eigen::Isometry3d& world_T_body) {
  check_pose(world_T_body, "world_T_body");
  btRigidBody* rb = object(*impl_, body).body.get();
  rb->setWorldTransform(bt(world_T_body));
  rb->getMotionState()->setWorldTransform(bt(world_T_body));
  rb->setLinearVelocity(btVector3(0, 0, 0));
  rb->setAngularVelocity(btVector3(0, 0, 0));
  rb->clearForces();
}

Eigen::Vector3d World::body_linear_velocity(int body) const {
  return eig(object(*impl_, body).body->getLinearVelocity());
}
Eigen::Vector3d World::body_angular_velocity(int body) const {
  return eig(object(*impl_, body).body->getAngularVelocity());
}

void World::set_body_rolling_friction(int body, double rolling, double spinning) {
  if (!(rolling >= 0) || !(spinning >= 0)) throw std::invalid_argument("rolling and spinning must be >= 0");
  btRigidBody* rb = object(*impl_, body).body.get();
  rb->setRollingFriction(rolling);
  rb->setSpinningFriction(spinning);
}

// ---- stepping ----
void World::step(int n) {
  if (n < 1) throw std::invalid_argument("n must be >= 1, got " + std::to_string(n));
  Impl& m = *impl_;
  const double dt = options_.time_step;
  const int njoints = num_joints();
  if (!m.pads.empty()) {
    m.pressure_sum.setZero();
    m.force_sum.setZero();
  }
  m.tactile_samples = 0;
  const double acc = options_.setpoint_acceleration;
  for (int k = 0; k < n; ++k) {
    // Trapezoidal set-point profile: the motors are never asked to move faster than the URDF
    // allows, nor to accelerate faster than `acc` (a step target would jerk the whole arm).
    for (int j = 0; j < njoints; ++j) {
      const double err = m.target[j] - m.setpoint[j];
      double& v = m.setpoint_velocity[j];
      // Fastest velocity from which the profile can still stop at the target.
      const double v_stop = std::sqrt(2.0 * acc * std::abs(err));
      const double v_want = std::copysign(std::min(m.velocity[j], v_stop), err);
      v += std::clamp(v_want - v, -acc * dt, acc * dt);
      double step = v * dt;
      if ((err >= 0 && step > err) || (err <= 0 && step < err)) {  // arrive without overshoot
        step = err;
        v = err / dt;
      }
      m.setpoint[j] += step;
    }
    m.apply_setpoints();
    m.update_limits();
    m.world->stepSimulation(dt, 0, dt);
    time_ += dt;
    ++steps_;
    if (!m.pads.empty()) m.sense_tactile(dt, k == n - 1);
  }
}

// ---- contacts ----
std::vector<ContactPoint> World::contacts() const {
  const Impl& m = *impl_;
  std::vector<ContactPoint> out;
  const int nm = m.dispatcher->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* man = m.dispatcher->getManifoldByIndexInternal(i);
    const Side a = identify(man->getBody0()), b = identify(man->getBody1());
    for (int k = 0; k < man->getNumContacts(); ++k) {
      const btManifoldPoint& pt = man->getContactPoint(k);
      if (pt.getDistance() > 0.0 && pt.getAppliedImpulse() <= 0.0) continue;
      ContactPoint c;
      c.body_a = a.body;
      c.body_b = b.body;
      c.link_a = a.mb >= -1 ? m.primary_link_of_mb[a.mb + 1] : -1;
      c.link_b = b.mb >= -1 ? m.primary_link_of_mb[b.mb + 1] : -1;
      c.world_p_a = eig(pt.getPositionWorldOnA());
      c.world_p_b = eig(pt.getPositionWorldOnB());
      c.world_n_b = eig(pt.m_normalWorldOnB);
      c.normal_force = std::max(0.0, pt.getAppliedImpulse() / options_.time_step);
      c.distance = pt.getDistance();
      out.push_back(c);
    }
  }
  return out;
}

Eigen::Vector3d World::body_contact_force(int body) const {
  object(*impl_, body);
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  for (const ContactPoint& c : contacts()) {
    // The force on A is along the normal on B (pointing from B to A); on B the opposite.
    if (c.body_a == body) f += c.normal_force * c.world_n_b;
    if (c.body_b == body) f -= c.normal_force * c.world_n_b;
  }
  return f;
}

void World::set_tactile_pads(const std::vector<TactilePadSpec>& pads) {
  Impl& m = *impl_;
  std::vector<int> body;
  std::vector<Eigen::Isometry3d> offsets;
  Eigen::Index texels = -1;
  for (std::size_t p = 0; p < pads.size(); ++p) {
    const TactilePadSpec& s = pads[p];
    const std::string which = "pads[" + std::to_string(p) + "] ('" + s.name + "')";
    const auto it = m.link_index.find(s.link);
    if (it == m.link_index.end()) throw std::invalid_argument(which + ".link '" + s.link + "' is not a URDF link");
    if (s.positions.rows() == 0 || s.normals.rows() != s.positions.rows() ||
        s.active.size() != s.positions.rows())
      throw std::invalid_argument(which + ": positions has " + std::to_string(s.positions.rows()) +
                                  " rows, normals " + std::to_string(s.normals.rows()) + ", active " +
                                  std::to_string(s.active.size()) + " (must agree, > 0)");
    if (texels >= 0 && s.positions.rows() != texels)
      throw std::invalid_argument(which + " has " + std::to_string(s.positions.rows()) +
                                  " texels, the first pad " + std::to_string(texels));
    if (!(s.texel_area > 0) || !(s.full_scale > 0) || !(s.spread > 0) || !(s.reach > 0))
      throw std::invalid_argument(which + ": texel_area, full_scale, spread and reach must be > 0");
    if (!s.positions.allFinite() || !s.normals.allFinite())
      throw std::invalid_argument(which + ": positions or normals have non-finite entries");
    texels = s.positions.rows();
    const LinkInfo& l = m.links[static_cast<std::size_t>(it->second)];
    body.push_back(l.body);
    offsets.push_back(l.body_T_link);
  }
  m.pads = pads;
  for (auto& s : m.pads) s.normals.rowwise().normalize();
  m.pad_body = body;
  m.pad_body_T_link = offsets;
  m.pressure_sum = RowMatrixXd::Zero(static_cast<Eigen::Index>(pads.size()), std::max<Eigen::Index>(texels, 0));
  m.force_sum = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(pads.size()));
  m.tactile_samples = 0;
  m.last_touches.clear();
}

int World::num_tactile_pads() const { return static_cast<int>(impl_->pads.size()); }

const TactilePadSpec& World::tactile_pad(int pad) const {
  if (pad < 0 || pad >= num_tactile_pads())
    throw std::invalid_argument("pad " + std::to_string(pad) + " out of range");
  return impl_->pads[static_cast<std::size_t>(pad)];
}

void World::Impl::sense_tactile(double dt, bool keep_touches) {
  if (keep_touches) last_touches.clear();
  const int nm = dispatcher->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* man = dispatcher->getManifoldByIndexInternal(i);
    const Side a = identify(man->getBody0()), b = identify(man->getBody1());
    const bool robot_a = a.mb >= -1, robot_b = b.mb >= -1;
    if (robot_a == robot_b) continue;
    const int link = robot_a ? a.mb : b.mb;
    const int other = robot_a ? b.body : a.body;
    for (std::size_t p = 0; p < pads.size(); ++p) {
      if (pad_body[p] != link) continue;
      const TactilePadSpec& s = pads[p];
      const Eigen::Isometry3d link_T_world = (world_T_body(link) * pad_body_T_link[p]).inverse();
      for (int k = 0; k < man->getNumContacts(); ++k) {
        const btManifoldPoint& pt = man->getContactPoint(k);
        const double f = pt.getAppliedImpulse() / dt;
        if (!(f > 0.0)) continue;
        // Object's outward normal: the normal on B points from B to A.
        const Eigen::Vector3d n_obj = robot_a ? eig(pt.m_normalWorldOnB) : Eigen::Vector3d(-eig(pt.m_normalWorldOnB));
        const Eigen::Vector3d world_p_robot = eig(robot_a ? pt.getPositionWorldOnA() : pt.getPositionWorldOnB());
        const Eigen::Vector3d world_p_obj = eig(robot_a ? pt.getPositionWorldOnB() : pt.getPositionWorldOnA());
        const Eigen::Vector3d p_link = link_T_world * world_p_robot;
        const Eigen::Vector3d n_link = link_T_world.linear() * n_obj;
        // Bin the contact onto the texels with a Gaussian of the contact patch's size, weights
        // summing to one, each texel reading the force's component along its normal.
        const Eigen::VectorXd d2 = (s.positions.rowwise() - p_link.transpose()).rowwise().squaredNorm();
        double nearest = INFINITY;
        for (Eigen::Index t = 0; t < d2.size(); ++t)
          if (s.active[t] > 0.5) nearest = std::min(nearest, d2[t]);
        if (!(nearest <= s.reach * s.reach)) continue;
        Eigen::VectorXd w = (-0.5 * (d2.array() - nearest) / (s.spread * s.spread)).exp().matrix();
        w = w.cwiseProduct(s.active);
        w /= w.sum();
        const double scale = 1.0 / (s.texel_area * s.full_scale);
        double registered = 0.0;
        for (Eigen::Index t = 0; t < w.size(); ++t) {
          if (w[t] < 1e-6) continue;
          const double ft = f * w[t] * std::max(0.0, -n_link.dot(s.normals.row(t)));
          pressure_sum(static_cast<Eigen::Index>(p), t) += ft * scale;
          registered += ft;
        }
        force_sum[static_cast<Eigen::Index>(p)] += registered;
        if (keep_touches && registered > 0.0)
          last_touches.push_back({static_cast<int>(p), other, world_p_obj, n_obj.normalized(), f});
      }
    }
  }
  ++tactile_samples;
}

TactileReading World::tactile() const {
  const Impl& m = *impl_;
  TactileReading r;
  const double k = m.tactile_samples > 0 ? 1.0 / m.tactile_samples : 0.0;
  r.pressure = (m.pressure_sum * k).cwiseMin(1.0);
  r.force = m.force_sum * k;
  r.touches = m.last_touches;
  return r;
}

RayHits World::ray_cast(const Eigen::Ref<const Points>& from, const Eigen::Ref<const Points>& to) const {
  if (from.rows() != to.rows())
    throw std::invalid_argument("from has " + std::to_string(from.rows()) + " rows, to has " +
                                std::to_string(to.rows()));
  if (!from.allFinite() || !to.allFinite()) throw std::invalid_argument("from or to has non-finite entries");
  const Impl& m = *impl_;
  const Eigen::Index n = from.rows();
  RayHits h;
  h.hit = Eigen::VectorXd::Zero(n);
  h.world_p = to;
  h.world_n = Points::Zero(n, 3);
  h.body = Eigen::VectorXi::Constant(n, -1);
  h.link = Eigen::VectorXi::Constant(n, -1);
  h.fraction = Eigen::VectorXd::Ones(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const btVector3 a(from(i, 0), from(i, 1), from(i, 2)), b(to(i, 0), to(i, 1), to(i, 2));
    btCollisionWorld::ClosestRayResultCallback cb(a, b);
    cb.m_collisionFilterMask = kGroupObject | kGroupStatic | kGroupRobot | kGroupBase;
    m.world->rayTest(a, b, cb);
    if (!cb.hasHit()) continue;
    h.hit[i] = 1.0;
    h.world_p.row(i) = eig(cb.m_hitPointWorld).transpose();
    h.world_n.row(i) = eig(cb.m_hitNormalWorld).normalized().transpose();
    h.fraction[i] = cb.m_closestHitFraction;
    const Side s = identify(cb.m_collisionObject);
    h.body[i] = s.body;
    if (s.mb >= -1) h.link[i] = m.primary_link_of_mb[static_cast<std::size_t>(s.mb + 1)];
  }
  return h;
}

}  // namespace gpis_grasp::sim
