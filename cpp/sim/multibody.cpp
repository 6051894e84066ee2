#include "sim/multibody.hpp"

#include <Eigen/Eigenvalues>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace gpis_grasp::sim {
namespace {

Eigen::Isometry3d eig(const robot::Pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = p.rotation.normalized().toRotationMatrix();
  T.translation() = p.position;
  return T;
}

void add_inertial(BodyInfo& b, const robot::Link& link, const Eigen::Isometry3d& body_T_link) {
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

std::unique_ptr<btCollisionShape> make_geometry(const robot::Geometry& g) {
  switch (g.type) {
    case robot::GeometryType::Box:
      return std::make_unique<btBoxShape>(
          btVector3(g.box_size.x() / 2, g.box_size.y() / 2, g.box_size.z() / 2));
    case robot::GeometryType::Cylinder:
      return std::make_unique<btCylinderShapeZ>(btVector3(g.radius, g.radius, g.length / 2));
    case robot::GeometryType::Sphere:
      return std::make_unique<btSphereShape>(g.radius);
    case robot::GeometryType::Mesh:
      break;
  }
  return nullptr;  // meshes in the URDF: the robot description here has none
}

}  // namespace

MultibodyLayout multibody_layout(const robot::Description& d) {
  MultibodyLayout m;
  // ---- actuated joints: the description's q order ----
  const int n = d.num_actuated();
  m.lower.resize(n);
  m.upper.resize(n);
  m.velocity.resize(n);
  m.effort.resize(n);
  for (int i = 0; i < n; ++i) {
    const robot::Joint& j = d.joints[static_cast<std::size_t>(d.actuated[i])];
    m.joint_names.push_back(j.name);
    const bool continuous = j.type == robot::JointType::Continuous;
    m.lower[i] = continuous || !j.limits ? -INFINITY : j.limits->lower;
    m.upper[i] = continuous || !j.limits ? INFINITY : j.limits->upper;
    m.velocity[i] = j.limits && j.limits->velocity > 0 ? j.limits->velocity : 1.0;
    m.effort[i] = j.limits && j.limits->effort > 0 ? j.limits->effort : 1.0;
  }

  // ---- walk the tree parent-first; a movable joint starts a new body ----
  BodyInfo base;
  base.primary = d.root().name;
  m.bodies.push_back(base);
  struct Item {
    int link;  // index into d.links
    int body;  // multibody index (-1 base)
    Eigen::Isometry3d body_T_link;
  };
  std::vector<Item> stack{{0, -1, Eigen::Isometry3d::Identity()}};
  while (!stack.empty()) {
    Item it = stack.back();
    stack.pop_back();
    const robot::Link& link = d.links[static_cast<std::size_t>(it.link)];
    const int li = static_cast<int>(m.links.size());
    m.links.push_back({link.name, it.body, it.body_T_link});
    m.link_index[link.name] = li;
    BodyInfo& b = m.bodies[it.body + 1];
    add_inertial(b, link, it.body_T_link);
    for (const robot::Collision& c : link.collisions) {
      b.collisions.emplace_back(it.body_T_link * eig(c.origin), c.geometry);
    }
    // Children in reverse document order onto the stack, so they pop in document order.
    for (auto jt = link.child_joints.rbegin(); jt != link.child_joints.rend(); ++jt) {
      const robot::Joint& j = d.joints[static_cast<std::size_t>(*jt)];
      const Eigen::Isometry3d body_T_joint = it.body_T_link * eig(j.origin);
      if (!j.movable()) {
        stack.push_back({j.child_link, it.body, body_T_joint});
        continue;
      }
      BodyInfo nb;
      nb.joint = j.name;
      nb.primary = d.links[static_cast<std::size_t>(j.child_link)].name;
      nb.parent = it.body;
      nb.parent_T_joint = body_T_joint;
      nb.axis = j.axis.normalized();
      nb.prismatic = j.type == robot::JointType::Prismatic;
      const bool continuous = j.type == robot::JointType::Continuous;
      if (j.limits) {
        nb.lower = continuous ? -INFINITY : j.limits->lower;
        nb.upper = continuous ? INFINITY : j.limits->upper;
        nb.effort = j.limits->effort > 0 ? j.limits->effort : 1.0;
        nb.velocity = j.limits->velocity > 0 ? j.limits->velocity : 1.0;
      }
      nb.actuated = j.actuated;
      nb.multiplier = j.multiplier;
      nb.offset = j.offset;
      m.bodies.push_back(nb);
      stack.push_back(
          {j.child_link, static_cast<int>(m.bodies.size()) - 2, Eigen::Isometry3d::Identity()});
    }
  }
  for (std::size_t i = 0; i < m.bodies.size(); ++i) finish_inertial(m.bodies[i], i == 0);
  for (const auto& l : m.links) m.link_names.push_back(l.name);
  m.primary_link_of_mb.resize(m.bodies.size());
  for (std::size_t i = 0; i < m.bodies.size(); ++i) {
    m.primary_link_of_mb[i] = m.link_index.at(m.bodies[i].primary);
  }
  return m;
}

void build_multibody(World::Impl& m, const WorldOptions& options) {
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
      auto shape = make_geometry(geom);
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
}

}  // namespace gpis_grasp::sim
