#include "robot/description.hpp"

#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

namespace gpis_grasp::robot {
namespace {

Pose pose_of(const urdf::Pose& p) {
  Pose out;
  out.position = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  out.rotation = Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z);
  return out;
}

Geometry geometry_of(const urdf::Geometry& g) {
  Geometry out;
  switch (g.type) {
    case urdf::Geometry::BOX: {
      const auto& box = static_cast<const urdf::Box&>(g);
      out.type = GeometryType::Box;
      out.box_size = Eigen::Vector3d(box.dim.x, box.dim.y, box.dim.z);
      break;
    }
    case urdf::Geometry::CYLINDER: {
      const auto& cyl = static_cast<const urdf::Cylinder&>(g);
      out.type = GeometryType::Cylinder;
      out.radius = cyl.radius;
      out.length = cyl.length;
      break;
    }
    case urdf::Geometry::SPHERE:
      out.type = GeometryType::Sphere;
      out.radius = static_cast<const urdf::Sphere&>(g).radius;
      break;
    case urdf::Geometry::MESH: {
      const auto& mesh = static_cast<const urdf::Mesh&>(g);
      out.type = GeometryType::Mesh;
      out.mesh_filename = mesh.filename;
      out.mesh_scale = Eigen::Vector3d(mesh.scale.x, mesh.scale.y, mesh.scale.z);
      break;
    }
  }
  return out;
}

JointType joint_type_of(const urdf::Joint& j) {
  switch (j.type) {
    case urdf::Joint::FIXED:
      return JointType::Fixed;
    case urdf::Joint::REVOLUTE:
      return JointType::Revolute;
    case urdf::Joint::CONTINUOUS:
      return JointType::Continuous;
    case urdf::Joint::PRISMATIC:
      return JointType::Prismatic;
    default:
      throw std::invalid_argument("joint '" + j.name +
                                  "' is floating or planar: only fixed, revolute, continuous and "
                                  "prismatic joints are supported");
  }
}

urdf::ModelInterfaceSharedPtr parse_model(const std::string& urdf_xml) {
  if (urdf_xml.find_first_not_of(" \t\r\n") == std::string::npos) {
    throw std::invalid_argument("URDF text is empty");
  }
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(urdf_xml);
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("not a valid URDF: ") + e.what());
  }
  if (!model) {
    throw std::invalid_argument(
        "not a valid URDF: urdfdom could not parse it (its reason is printed on stderr)");
  }
  if (!model->getRoot()) throw std::invalid_argument("not a valid URDF: it has no root link");
  return model;
}

/// Resolves the coupling of every movable joint to the actuated joints (mimic chains followed).
void resolve_couplings(Description& d) {
  std::map<std::string, int> index;
  for (std::size_t i = 0; i < d.joints.size(); ++i) index[d.joints[i].name] = static_cast<int>(i);
  std::vector<int> actuated_of(d.joints.size(), -1);
  for (std::size_t k = 0; k < d.actuated.size(); ++k)
    actuated_of[d.actuated[k]] = static_cast<int>(k);
  for (Joint& joint : d.joints) {
    if (!joint.movable()) continue;
    // Walk the chain of mimics: q_joint = mult * q_next + off, until an actuated joint.
    double multiplier = 1.0, offset = 0.0;
    const Joint* at = &joint;
    std::vector<const JointMimic*> chain;
    for (std::size_t depth = 0; at->mimic; ++depth) {
      if (depth > d.joints.size()) {
        throw std::invalid_argument("mimic joints form a cycle through '" + joint.name + "'");
      }
      const auto next = index.find(at->mimic->joint);
      if (next == index.end() || !d.joints[next->second].movable()) {
        throw std::invalid_argument("mimic joint '" + at->name + "' follows '" + at->mimic->joint +
                                    "', which is not a movable joint of the URDF");
      }
      chain.push_back(&*at->mimic);
      at = &d.joints[next->second];
    }
    // Compose from the actuated end: q = m_k (... (m_1 q_a + o_1) ...) + o_k.
    for (auto m = chain.rbegin(); m != chain.rend(); ++m) {
      offset = (*m)->multiplier * offset + (*m)->offset;
      multiplier = (*m)->multiplier * multiplier;
    }
    joint.actuated = actuated_of[static_cast<std::size_t>(at - d.joints.data())];
    joint.multiplier = multiplier;
    joint.offset = offset;
  }
}

}  // namespace

std::vector<std::string> joint_names_in_document_order(const std::string& xml) {
  std::string text;
  text.reserve(xml.size());
  for (std::size_t i = 0; i < xml.size();) {
    if (xml.compare(i, 4, "<!--") == 0) {
      const std::size_t end = xml.find("-->", i + 4);
      if (end == std::string::npos) break;
      i = end + 3;
    } else {
      text.push_back(xml[i++]);
    }
  }
  std::vector<std::string> names;
  std::set<std::string> seen;
  for (std::size_t i = text.find("<joint"); i != std::string::npos;
       i = text.find("<joint", i + 6)) {
    const char next = i + 6 < text.size() ? text[i + 6] : '\0';
    if (!std::isspace(static_cast<unsigned char>(next))) continue;  // <joint_...>, <joint/>
    const std::size_t tag_end = text.find('>', i);
    const std::string tag =
        text.substr(i, tag_end == std::string::npos ? std::string::npos : tag_end - i);
    std::size_t at = tag.find("name");
    while (at != std::string::npos && at > 0 &&
           !std::isspace(static_cast<unsigned char>(tag[at - 1]))) {
      at = tag.find("name", at + 4);
    }
    if (at == std::string::npos) continue;
    const std::size_t quote = tag.find_first_of("\"'", at);
    if (quote == std::string::npos) continue;
    const std::size_t close = tag.find(tag[quote], quote + 1);
    if (close == std::string::npos) continue;
    std::string name = tag.substr(quote + 1, close - quote - 1);
    if (seen.insert(name).second) names.push_back(std::move(name));
  }
  return names;
}

Description parse_urdf(const std::string& urdf_xml) {
  const urdf::ModelInterfaceSharedPtr model = parse_model(urdf_xml);
  Description d;
  d.name = model->getName();

  // ---- joints in document order; any urdfdom knows but the scan missed follow by name ----
  std::vector<std::string> order = joint_names_in_document_order(urdf_xml);
  for (const auto& [name, joint] : model->joints_) {
    (void)joint;
    if (std::find(order.begin(), order.end(), name) == order.end()) order.push_back(name);
  }
  std::map<std::string, int> joint_index;
  for (const std::string& name : order) {
    const auto it = model->joints_.find(name);
    if (it == model->joints_.end()) continue;  // a <joint> inside <transmission>, or similar
    const urdf::Joint& j = *it->second;
    Joint out;
    out.name = j.name;
    out.type = joint_type_of(j);
    out.origin = pose_of(j.parent_to_joint_origin_transform);
    out.axis = Eigen::Vector3d(j.axis.x, j.axis.y, j.axis.z);
    if (out.movable() && !(out.axis.norm() > 1e-12)) {
      throw std::invalid_argument("joint '" + j.name + "' has a zero axis");
    }
    if (j.limits) {
      out.limits =
          JointLimits{j.limits->lower, j.limits->upper, j.limits->effort, j.limits->velocity};
    }
    if (j.mimic) out.mimic = JointMimic{j.mimic->joint_name, j.mimic->multiplier, j.mimic->offset};
    if (out.movable() && !out.mimic) d.actuated.push_back(static_cast<int>(d.joints.size()));
    joint_index[j.name] = static_cast<int>(d.joints.size());
    d.joints.push_back(std::move(out));
  }

  // ---- links depth first from the root, children in joint (document) order ----
  std::vector<urdf::LinkConstSharedPtr> stack{model->getRoot()};
  std::vector<int> stack_joint{-1};
  while (!stack.empty()) {
    const urdf::LinkConstSharedPtr link = stack.back();
    const int parent_joint = stack_joint.back();
    stack.pop_back();
    stack_joint.pop_back();
    if (link->name.empty()) {
      throw std::invalid_argument("robot '" + d.name + "' has a link without a name (link " +
                                  std::to_string(d.links.size()) +
                                  " depth first from the root): frames are found by name");
    }
    Link out;
    out.name = link->name;
    out.parent_joint = parent_joint;
    if (link->inertial) {
      const urdf::Inertial& in = *link->inertial;
      out.inertial =
          Inertial{pose_of(in.origin), in.mass, in.ixx, in.ixy, in.ixz, in.iyy, in.iyz, in.izz};
    }
    for (const auto& c : link->collision_array) {
      if (c && c->geometry)
        out.collisions.push_back({pose_of(c->origin), geometry_of(*c->geometry)});
    }
    for (const auto& j : link->child_joints) out.child_joints.push_back(joint_index.at(j->name));
    std::sort(out.child_joints.begin(), out.child_joints.end());
    const int index = static_cast<int>(d.links.size());
    if (parent_joint >= 0) d.joints[static_cast<std::size_t>(parent_joint)].child_link = index;
    // Children onto the stack in reverse, so that they come off in joint order.
    for (auto c = out.child_joints.rbegin(); c != out.child_joints.rend(); ++c) {
      const std::string& joint_name = d.joints[static_cast<std::size_t>(*c)].name;
      stack.push_back(model->getLink(model->joints_.at(joint_name)->child_link_name));
      stack_joint.push_back(*c);
      d.joints[static_cast<std::size_t>(*c)].parent_link = index;
    }
    d.links.push_back(std::move(out));
  }

  if (d.actuated.empty()) {
    throw std::invalid_argument("robot '" + d.name + "' has no actuated joints (" +
                                std::to_string(d.joints.size()) +
                                " joints, none movable and not a mimic): nothing to control");
  }
  resolve_couplings(d);
  return d;
}

std::string read_urdf_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileNotFound("URDF file not found or not readable: '" + path + "'");
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

Description parse_urdf_file(const std::string& path) { return parse_urdf(read_urdf_file(path)); }

std::vector<std::string> Description::actuated_names() const {
  std::vector<std::string> names;
  names.reserve(actuated.size());
  for (int j : actuated) names.push_back(joints[static_cast<std::size_t>(j)].name);
  return names;
}

int Description::link_index(const std::string& link) const {
  for (std::size_t i = 0; i < links.size(); ++i)
    if (links[i].name == link) return static_cast<int>(i);
  throw std::invalid_argument("link '" + link + "' is not a link of robot '" + name + "'");
}

int Description::joint_index(const std::string& joint) const {
  for (std::size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == joint) return static_cast<int>(i);
  throw std::invalid_argument("joint '" + joint + "' is not a joint of robot '" + name + "'");
}

}  // namespace gpis_grasp::robot
