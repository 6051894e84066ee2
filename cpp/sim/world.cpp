#include "sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace gpis_grasp::sim {
namespace {

void check_options(const WorldOptions& options) {
  if (!(options.time_step > 0.0 && options.time_step <= 1e-3))
    throw std::invalid_argument("options.time_step must be in (0, 1e-3] s, got " +
                                std::to_string(options.time_step));
  if (options.solver_iterations < 1)
    throw std::invalid_argument("options.solver_iterations must be >= 1");
  if (!std::isfinite(options.gravity))
    throw std::invalid_argument("options.gravity must be finite, got " +
                                std::to_string(options.gravity));
  if (!(options.setpoint_acceleration > 0.0) || !std::isfinite(options.setpoint_acceleration))
    throw std::invalid_argument("options.setpoint_acceleration must be finite and > 0");
  if (!(options.motor_velocity_gain >= 0.0) || !std::isfinite(options.motor_velocity_gain))
    throw std::invalid_argument("options.motor_velocity_gain must be finite and >= 0");
  if (!(options.motor_position_gain > 0.0 && options.motor_position_gain <= 1.0))
    throw std::invalid_argument("options.motor_position_gain must be in (0, 1]");
  if (!(options.link_friction >= 0.0) || !std::isfinite(options.link_friction))
    throw std::invalid_argument("options.link_friction must be finite and >= 0");
  if (!(options.link_spinning_friction >= 0.0) || !std::isfinite(options.link_spinning_friction))
    throw std::invalid_argument("options.link_spinning_friction must be finite and >= 0 (m)");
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

void create_bullet_world(World::Impl& m, const WorldOptions& options) {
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
}

World::World(const std::string& urdf_xml, const WorldOptions& options)
    : World(robot::parse_urdf(urdf_xml), options) {}

World::World(const robot::Description& description, const WorldOptions& options)
    : impl_(std::make_unique<Impl>()), options_(options) {
  check_options(options);
  Impl& m = *impl_;
  m.kp = options.motor_position_gain;
  m.kd = options.motor_velocity_gain;
  static_cast<MultibodyLayout&>(m) = multibody_layout(description);
  create_bullet_world(m, options);
  build_multibody(m, options);
  add_motors(m, options.time_step);
  m.target = Eigen::VectorXd::Zero(num_joints()).cwiseMax(m.lower).cwiseMin(m.upper);
  set_joint_positions(m.target);
}

std::unique_ptr<World> World::from_urdf_file(const std::string& path, const WorldOptions& options) {
  return std::make_unique<World>(robot::read_urdf_file(path), options);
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
  if (!(radius > 0) || !(height > 0) || !std::isfinite(radius) || !std::isfinite(height))
    throw std::invalid_argument("radius and height must be finite and > 0");
  return add_object(*impl_, std::make_unique<btCylinderShapeZ>(btVector3(radius, radius, 0.5 * height)),
                    {}, ShapeKind::Cylinder, world_T_body, mass, friction);
}

int World::add_sphere(double radius, const Eigen::Isometry3d& world_T_body, double mass,
                      double friction) {
  check_body_args(mass, friction);
  check_pose(world_T_body, "world_T_body");
  if (!(radius > 0) || !std::isfinite(radius))
    throw std::invalid_argument("radius must be finite and > 0");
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

const ObjectBody& object(const World::Impl& m, int body) {
  if (body < 0 || body >= static_cast<int>(m.objects.size()))
    throw std::invalid_argument("body " + std::to_string(body) + " out of range [0, " +
                                std::to_string(m.objects.size()) + ")");
  return m.objects[static_cast<std::size_t>(body)];
}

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
  if (!(rolling >= 0) || !(spinning >= 0) || !std::isfinite(rolling) || !std::isfinite(spinning))
    throw std::invalid_argument("rolling and spinning must be finite and >= 0");
  btRigidBody* rb = object(*impl_, body).body.get();
  rb->setRollingFriction(rolling);
  rb->setSpinningFriction(spinning);
}


// ---- stepping ----
void World::step(int n) {
  if (n < 1) throw std::invalid_argument("n must be >= 1, got " + std::to_string(n));
  Impl& m = *impl_;
  const double dt = options_.time_step;
  if (!m.pads.empty()) {
    m.pressure_sum.setZero();
    m.force_sum.setZero();
  }
  m.tactile_samples = 0;
  const double acc = options_.setpoint_acceleration;
  for (int k = 0; k < n; ++k) {
    m.advance_setpoints(dt, acc);
    m.apply_setpoints();
    m.update_limits();
    m.world->stepSimulation(dt, 0, dt);
    time_ += dt;
    ++steps_;
    if (!m.pads.empty()) m.sense_tactile(dt, k == n - 1);
  }
}

}  // namespace gpis_grasp::sim
