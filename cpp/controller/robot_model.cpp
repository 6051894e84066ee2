#include "controller/robot_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <kdl/frames.hpp>
#include <kdl/joint.hpp>
#include <kdl/segment.hpp>
#include <limits>

namespace gpis_grasp::controller {
namespace {

KDL::Frame to_kdl(const robot::Pose& pose) {
  const Eigen::Quaterniond& r = pose.rotation;
  const Eigen::Vector3d& p = pose.position;
  return KDL::Frame(KDL::Rotation::Quaternion(r.x(), r.y(), r.z(), r.w()),
                    KDL::Vector(p.x(), p.y(), p.z()));
}

KDL::Vector to_kdl(const Eigen::Vector3d& v) { return KDL::Vector(v.x(), v.y(), v.z()); }

/// KDL joint for a URDF joint: origin and axis expressed in the parent link frame.
KDL::Joint to_kdl_joint(const robot::Joint& joint) {
  const KDL::Frame parent_T_origin = to_kdl(joint.origin);
  switch (joint.type) {
    case robot::JointType::Fixed:
      return KDL::Joint(joint.name, KDL::Joint::Fixed);
    case robot::JointType::Revolute:
    case robot::JointType::Continuous:
      return KDL::Joint(joint.name, parent_T_origin.p, parent_T_origin.M * to_kdl(joint.axis),
                        KDL::Joint::RotAxis);
    case robot::JointType::Prismatic:
      break;
  }
  return KDL::Joint(joint.name, parent_T_origin.p, parent_T_origin.M * to_kdl(joint.axis),
                    KDL::Joint::TransAxis);
}

/// Inertia of a URDF link about its origin-located centre of mass, expressed in the link frame.
KDL::RigidBodyInertia to_kdl_inertia(const robot::Link& link) {
  if (!link.inertial) return KDL::RigidBodyInertia::Zero();
  const robot::Inertial& in = *link.inertial;
  const KDL::Frame link_T_com = to_kdl(in.origin);
  const KDL::RotationalInertia com_I(in.ixx, in.iyy, in.izz, in.ixy, in.ixz, in.iyz);
  // Rotate the inertia from the inertial frame into the link frame, about the centre of mass.
  const KDL::RigidBodyInertia at_com(in.mass, KDL::Vector::Zero(), com_I);
  const KDL::RigidBodyInertia in_link = link_T_com.M * at_com;
  return KDL::RigidBodyInertia(in.mass, link_T_com.p, in_link.getRotationalInertia());
}

/// Adds the subtree below `link` depth first. Children in joint-name order (urdfdom's): it fixes
/// the order of frame_names() and KDL's joint numbers, which callers may have stored.
void add_children(const robot::Description& d, const robot::Link& link, KDL::Tree& tree) {
  std::vector<int> children = link.child_joints;
  std::sort(children.begin(), children.end(),
            [&](int a, int b) { return d.joints[a].name < d.joints[b].name; });
  for (int j : children) {
    const robot::Joint& joint = d.joints[static_cast<std::size_t>(j)];
    const robot::Link& child = d.links[static_cast<std::size_t>(joint.child_link)];
    const KDL::Segment segment(child.name, to_kdl_joint(joint), to_kdl(joint.origin),
                               to_kdl_inertia(child));
    if (!tree.addSegment(segment, link.name)) {
      throw std::invalid_argument("KDL refused segment '" + child.name + "' under '" + link.name +
                                  "'");
    }
    add_children(d, child, tree);
  }
}

std::string shape(Eigen::Index rows, Eigen::Index cols) {
  return "(" + std::to_string(rows) + ", " + std::to_string(cols) + ")";
}

}  // namespace

KDL::Tree kdl_tree(const robot::Description& description) {
  KDL::Tree tree(description.root().name);
  add_children(description, description.root(), tree);
  return tree;
}

RobotModel RobotModel::from_urdf_file(const std::string& path) {
  return from_description(robot::parse_urdf_file(path));
}

RobotModel RobotModel::from_urdf_string(const std::string& urdf_xml) {
  return from_description(robot::parse_urdf(urdf_xml));
}

RobotModel RobotModel::from_description(const robot::Description& d) {
  RobotModel m;
  m.name_ = d.name;
  m.tree_ = kdl_tree(d);

  // ---- actuated joints: the description's q order ----
  for (const robot::Joint& j : d.joints) {
    if (j.movable() && j.mimic) m.mimic_of_[j.name] = j.mimic->joint;
  }
  const int n = d.num_actuated();
  m.lower_.resize(n);
  m.upper_.resize(n);
  m.velocity_.resize(n);
  m.effort_.resize(n);
  const double inf = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    const robot::Joint& j = d.joints[static_cast<std::size_t>(d.actuated[i])];
    m.joint_names_.push_back(j.name);
    m.joint_index_[j.name] = i;
    const bool bounded = j.type != robot::JointType::Continuous && j.limits;
    m.lower_[i] = bounded ? j.limits->lower : -inf;
    m.upper_[i] = bounded ? j.limits->upper : inf;
    m.velocity_[i] = j.limits ? j.limits->velocity : inf;
    m.effort_[i] = j.limits ? j.limits->effort : inf;
  }
  std::map<std::string, const robot::Joint*> joint_of;
  for (const robot::Joint& j : d.joints) joint_of[j.name] = &j;

  // ---- flatten the KDL tree, parent before child ----
  const int n_tree = static_cast<int>(m.tree_.getNrOfJoints());
  m.coupling_ = Eigen::MatrixXd::Zero(n_tree, n);
  m.tree_offset_ = Eigen::VectorXd::Zero(n_tree);
  std::vector<KDL::SegmentMap::const_iterator> stack{m.tree_.getRootSegment()};
  std::vector<int> stack_parent{-1};
  while (!stack.empty()) {
    const KDL::SegmentMap::const_iterator element = stack.back();
    const int parent = stack_parent.back();
    stack.pop_back();
    stack_parent.pop_back();
    const KDL::Segment& seg = GetTreeElementSegment(element->second);
    Body body;
    body.parent = parent;
    const int index = static_cast<int>(m.bodies_.size());
    if (parent < 0) {
      body.origin_R.setIdentity();
      body.origin_p.setZero();
      body.axis.setZero();
    } else {
      const KDL::Frame parent_T_body = seg.pose(0.0);
      for (int r = 0; r < 3; ++r) {
        body.origin_p[r] = parent_T_body.p[r];
        for (int c = 0; c < 3; ++c) body.origin_R(r, c) = parent_T_body.M(r, c);
      }
      const KDL::Joint& joint = seg.getJoint();
      body.axis.setZero();
      if (joint.getType() != KDL::Joint::Fixed) {
        const KDL::Vector parent_axis = joint.JointAxis();
        const KDL::Vector body_axis = parent_T_body.M.Inverse() * parent_axis;
        body.axis = Eigen::Vector3d(body_axis.x(), body_axis.y(), body_axis.z()).normalized();
        // The flat pass rotates about an axis through the body origin, as the converter builds it.
        if ((joint.JointOrigin() - parent_T_body.p).Norm() > 1e-12) {
          throw std::logic_error("segment '" + seg.getName() +
                                 "': joint axis does not pass through the segment origin");
        }
        const bool revolute = joint.getType() <= KDL::Joint::RotZ;
        body.kind = revolute ? JointKind::Revolute : JointKind::Prismatic;
        body.tree_q = static_cast<int>(GetTreeElementQNr(element->second));
        const robot::Joint& coupled = *joint_of.at(joint.getName());
        body.actuated = coupled.actuated;
        body.multiplier = coupled.multiplier;
        body.offset = coupled.offset;
        m.tree_joint_index_[joint.getName()] = body.tree_q;
        m.coupling_(body.tree_q, body.actuated) = body.multiplier;
        m.tree_offset_[body.tree_q] = body.offset;
      }
    }
    m.bodies_.push_back(body);
    m.frame_index_[seg.getName()] = index;
    m.frame_names_.push_back(seg.getName());
    const auto& children = GetTreeElementChildren(element->second);
    for (auto c = children.rbegin(); c != children.rend(); ++c) {
      stack.push_back(*c);
      stack_parent.push_back(index);
    }
  }

  // ---- per frame: the movable joints on its path from the root ----
  m.paths_.resize(m.bodies_.size());
  for (std::size_t f = 0; f < m.bodies_.size(); ++f) {
    std::vector<PathJoint> path;
    for (int b = static_cast<int>(f); b >= 0; b = m.bodies_[b].parent) {
      const Body& body = m.bodies_[b];
      if (body.kind == JointKind::Fixed) continue;
      path.push_back({b, body.actuated, body.multiplier, body.kind == JointKind::Revolute});
    }
    m.paths_[f].assign(path.rbegin(), path.rend());
  }
  return m;
}

int RobotModel::joint_index(const std::string& joint) const {
  const auto it = joint_index_.find(joint);
  if (it != joint_index_.end()) return it->second;
  const auto mi = mimic_of_.find(joint);
  if (mi != mimic_of_.end()) {
    throw std::invalid_argument("joint '" + joint + "' is a mimic joint of '" + mi->second +
                                "', not an actuated joint");
  }
  throw std::invalid_argument("unknown joint '" + joint + "' (not an actuated joint of robot '" +
                              name_ + "')");
}

int RobotModel::tree_joint_index(const std::string& joint) const {
  const auto it = tree_joint_index_.find(joint);
  if (it == tree_joint_index_.end()) {
    throw std::invalid_argument("unknown joint '" + joint + "' (not a movable joint of the KDL tree)");
  }
  return it->second;
}

int RobotModel::frame_index(const std::string& frame) const {
  const auto it = frame_index_.find(frame);
  if (it == frame_index_.end()) {
    throw std::invalid_argument("unknown frame '" + frame + "' (not a link of robot '" + name_ + "')");
  }
  return it->second;
}

std::vector<int> RobotModel::frame_indices(const std::vector<std::string>& frames) const {
  std::vector<int> out;
  out.reserve(frames.size());
  for (const auto& f : frames) out.push_back(frame_index(f));
  return out;
}

void RobotModel::check_frame(int frame) const {
  if (frame < 0 || frame >= static_cast<int>(bodies_.size())) {
    throw std::invalid_argument("frame index " + std::to_string(frame) + " out of range [0, " +
                                std::to_string(bodies_.size()) + ")");
  }
}

void RobotModel::check_q(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  if (q.size() != num_joints()) {
    throw std::invalid_argument("q has " + std::to_string(q.size()) + " entries, the robot has " +
                                std::to_string(num_joints()) + " actuated joints");
  }
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    if (!std::isfinite(q[i])) {
      throw std::invalid_argument("q[" + std::to_string(i) + "] (joint '" + joint_names_[i] +
                                  "') is not finite");
    }
    if (std::abs(q[i]) > kMaxJointPosition) {
      char value[32];
      std::snprintf(value, sizeof value, "%.3g", q[i]);
      throw std::invalid_argument("q[" + std::to_string(i) + "] (joint '" + joint_names_[i] +
                                  "') is " + value + ", beyond +-1e6 (rad or m)");
    }
  }
}

Eigen::VectorXd RobotModel::tree_positions(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  check_q(q);
  return coupling_ * q + tree_offset_;
}

RobotWorkspace RobotModel::make_workspace() const {
  RobotWorkspace ws;
  ws.q_tree = Eigen::VectorXd::Zero(num_tree_joints());
  ws.world_R_body.assign(bodies_.size(), Eigen::Matrix3d::Identity());
  ws.world_p_body.assign(bodies_.size(), Eigen::Vector3d::Zero());
  ws.world_axis.assign(bodies_.size(), Eigen::Vector3d::Zero());
  ws.updated = false;
  return ws;
}

void RobotModel::update(const Eigen::Ref<const Eigen::VectorXd>& q, RobotWorkspace& ws) const {
  check_q(q);
  if (ws.world_R_body.size() != bodies_.size() || ws.q_tree.size() != num_tree_joints()) {
    throw std::invalid_argument("workspace was not made by this model's make_workspace()");
  }
  ws.world_R_body[0].setIdentity();
  ws.world_p_body[0].setZero();
  ws.world_axis[0].setZero();
  for (std::size_t b = 1; b < bodies_.size(); ++b) {
    const Body& body = bodies_[b];
    const Eigen::Matrix3d& world_R_parent = ws.world_R_body[body.parent];
    const Eigen::Matrix3d world_R_origin = world_R_parent * body.origin_R;
    Eigen::Vector3d world_p = ws.world_p_body[body.parent] + world_R_parent * body.origin_p;
    if (body.kind == JointKind::Fixed) {
      ws.world_R_body[b] = world_R_origin;
      ws.world_axis[b].setZero();
    } else {
      const double value = body.multiplier * q[body.actuated] + body.offset;
      ws.q_tree[body.tree_q] = value;
      const Eigen::Vector3d world_axis = world_R_origin * body.axis;
      ws.world_axis[b] = world_axis;
      if (body.kind == JointKind::Revolute) {
        ws.world_R_body[b] = world_R_origin * Eigen::AngleAxisd(value, body.axis).toRotationMatrix();
      } else {
        ws.world_R_body[b] = world_R_origin;
        world_p += value * world_axis;
      }
    }
    ws.world_p_body[b] = world_p;
  }
  ws.updated = true;
}

Eigen::Isometry3d RobotModel::world_T_frame(const RobotWorkspace& ws, int frame) const {
  Eigen::Isometry3d world_T = Eigen::Isometry3d::Identity();
  world_T.linear() = world_R_frame(ws, frame);
  world_T.translation() = world_p_frame(ws, frame);
  return world_T;
}

const Eigen::Matrix3d& RobotModel::world_R_frame(const RobotWorkspace& ws, int frame) const {
  check_frame(frame);
  return ws.world_R_body[frame];
}

const Eigen::Vector3d& RobotModel::world_p_frame(const RobotWorkspace& ws, int frame) const {
  check_frame(frame);
  return ws.world_p_body[frame];
}

void RobotModel::point_jacobian(const RobotWorkspace& ws, int frame, const Eigen::Vector3d& frame_p,
                                Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J) const {
  check_frame(frame);
  if (J.cols() != num_joints()) {
    throw std::invalid_argument("J has " + std::to_string(J.cols()) + " columns, expected " +
                                std::to_string(num_joints()));
  }
  const Eigen::Vector3d world_p = ws.world_R_body[frame] * frame_p + ws.world_p_body[frame];
  J.setZero();
  for (const PathJoint& pj : paths_[frame]) {
    const Eigen::Vector3d& axis = ws.world_axis[pj.body];
    if (pj.revolute) {
      J.col(pj.actuated) += pj.multiplier * axis.cross(world_p - ws.world_p_body[pj.body]);
    } else {
      J.col(pj.actuated) += pj.multiplier * axis;
    }
  }
}

void RobotModel::axis_jacobian(const RobotWorkspace& ws, int frame, const Eigen::Vector3d& frame_d,
                               Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> J) const {
  check_frame(frame);
  if (J.cols() != num_joints()) {
    throw std::invalid_argument("J has " + std::to_string(J.cols()) + " columns, expected " +
                                std::to_string(num_joints()));
  }
  const Eigen::Vector3d world_d = ws.world_R_body[frame] * frame_d;
  J.setZero();
  for (const PathJoint& pj : paths_[frame]) {
    if (pj.revolute) J.col(pj.actuated) += pj.multiplier * ws.world_axis[pj.body].cross(world_d);
  }
}

void RobotModel::check_batch(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                             Eigen::Index rows_fixed) const {
  if (qs.cols() != num_joints()) {
    throw std::invalid_argument("q has shape " + shape(qs.rows(), qs.cols()) + ", expected (B, " +
                                std::to_string(num_joints()) + ") for " +
                                std::to_string(num_joints()) + " actuated joints");
  }
  for (int f : frames) check_frame(f);
  if (rows_fixed >= 0 && rows_fixed != static_cast<Eigen::Index>(frames.size())) {
    throw std::invalid_argument("points has " + std::to_string(rows_fixed) + " rows, frames has " +
                                std::to_string(frames.size()) + " entries");
  }
}

RowMatrixXd RobotModel::frame_poses(const Eigen::Ref<const RowMatrixXd>& qs,
                                    const std::vector<int>& frames) const {
  check_batch(qs, frames, -1);
  const Eigen::Index F = static_cast<Eigen::Index>(frames.size());
  RowMatrixXd out(qs.rows() * F, 16);
  RobotWorkspace ws = make_workspace();
  for (Eigen::Index b = 0; b < qs.rows(); ++b) {
    update(qs.row(b).transpose(), ws);
    for (Eigen::Index f = 0; f < F; ++f) {
      Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> world_T(out.row(b * F + f).data());
      world_T.setIdentity();
      world_T.topLeftCorner<3, 3>() = ws.world_R_body[frames[f]];
      world_T.topRightCorner<3, 1>() = ws.world_p_body[frames[f]];
    }
  }
  return out;
}

void RobotModel::batched_vectors(const Eigen::Ref<const RowMatrixXd>& qs,
                                 const std::vector<int>& frames,
                                 const Eigen::Ref<const Points>& frame_v, bool is_point,
                                 Points* world_v, RowMatrixXd* J_v_q) const {
  check_batch(qs, frames, frame_v.rows());
  const Eigen::Index F = static_cast<Eigen::Index>(frames.size());
  const int n = num_joints();
  if (world_v) world_v->resize(qs.rows() * F, 3);
  if (J_v_q) J_v_q->resize(qs.rows() * F * 3, n);
  RobotWorkspace ws = make_workspace();
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, n);
  for (Eigen::Index b = 0; b < qs.rows(); ++b) {
    update(qs.row(b).transpose(), ws);
    for (Eigen::Index f = 0; f < F; ++f) {
      const int fr = frames[f];
      const Eigen::Vector3d v = frame_v.row(f).transpose();
      if (world_v) {
        Eigen::Vector3d w = ws.world_R_body[fr] * v;
        if (is_point) w += ws.world_p_body[fr];
        world_v->row(b * F + f) = w.transpose();
      }
      if (J_v_q) {
        if (is_point) {
          point_jacobian(ws, fr, v, J);
        } else {
          axis_jacobian(ws, fr, v, J);
        }
        J_v_q->middleRows((b * F + f) * 3, 3) = J;
      }
    }
  }
}

void RobotModel::point_positions(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                                 const Eigen::Ref<const Points>& frame_p, Points* world_p,
                                 RowMatrixXd* J_p_q) const {
  batched_vectors(qs, frames, frame_p, true, world_p, J_p_q);
}

void RobotModel::axis_directions(const Eigen::Ref<const RowMatrixXd>& qs, const std::vector<int>& frames,
                                 const Eigen::Ref<const Points>& frame_d, Points* world_d,
                                 RowMatrixXd* J_d_q) const {
  batched_vectors(qs, frames, frame_d, false, world_d, J_d_q);
}

}  // namespace gpis_grasp::controller
