// Bindings of cpp/sim: the Bullet world (robot multibody, bodies, tactile pads, ray casts).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "sim/world.hpp"

namespace py = pybind11;
using namespace py::literals;
using gpis_grasp::sim::ContactPoint;
using gpis_grasp::Points;
using gpis_grasp::sim::RayHits;
using gpis_grasp::sim::ShapeKind;
using gpis_grasp::sim::TactilePadSpec;
using gpis_grasp::sim::TactileReading;
using gpis_grasp::sim::World;
using gpis_grasp::sim::WorldOptions;

namespace {

using PointsRef = gpis_grasp::Points3Ref;

/// A 4x4 homogeneous matrix -> isometry; ValueError (naming the argument) if it is not one.
Eigen::Isometry3d isometry(const Eigen::Matrix4d& T, const char* name) {
  if (!T.allFinite()) throw std::invalid_argument(std::string(name) + " has non-finite entries");
  if ((T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9)
    throw std::invalid_argument(std::string(name) + " must have last row (0, 0, 0, 1)");
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.matrix() = T;
  return out;
}

py::dict contacts_dict(const std::vector<ContactPoint>& cs) {
  const auto n = static_cast<Eigen::Index>(cs.size());
  Eigen::VectorXi body_a(n), link_a(n), body_b(n), link_b(n);
  Points pa(n, 3), pb(n, 3), nb(n, 3);
  Eigen::VectorXd force(n), dist(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const ContactPoint& c = cs[static_cast<std::size_t>(i)];
    body_a[i] = c.body_a;
    link_a[i] = c.link_a;
    body_b[i] = c.body_b;
    link_b[i] = c.link_b;
    pa.row(i) = c.world_p_a.transpose();
    pb.row(i) = c.world_p_b.transpose();
    nb.row(i) = c.world_n_b.transpose();
    force[i] = c.normal_force;
    dist[i] = c.distance;
  }
  py::dict d;
  d["body_a"] = body_a;
  d["link_a"] = link_a;
  d["body_b"] = body_b;
  d["link_b"] = link_b;
  d["world_p_a"] = pa;
  d["world_p_b"] = pb;
  d["world_n_b"] = nb;
  d["normal_force"] = force;
  d["distance"] = dist;
  return d;
}

py::dict tactile_dict(const TactileReading& r) {
  const auto n = static_cast<Eigen::Index>(r.touches.size());
  Eigen::VectorXi pad(n), body(n);
  Points p(n, 3), nrm(n, 3);
  Eigen::VectorXd f(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto& t = r.touches[static_cast<std::size_t>(i)];
    pad[i] = t.pad;
    body[i] = t.body;
    p.row(i) = t.world_p.transpose();
    nrm.row(i) = t.world_n.transpose();
    f[i] = t.normal_force;
  }
  py::dict touches;
  touches["pad"] = pad;
  touches["body"] = body;
  touches["world_p"] = p;
  touches["world_n"] = nrm;
  touches["normal_force"] = f;
  py::dict d;
  d["pressure"] = r.pressure;
  d["force"] = r.force;
  d["touches"] = touches;
  return d;
}

py::dict rays_dict(const RayHits& h) {
  py::dict d;
  d["hit"] = h.hit;
  d["world_p"] = h.world_p;
  d["world_n"] = h.world_n;
  d["body"] = h.body;
  d["link"] = h.link;
  d["fraction"] = h.fraction;
  return d;
}

}  // namespace

void bind_sim(py::module_& m) {
  py::enum_<ShapeKind>(m, "ShapeKind")
      .value("Box", ShapeKind::Box)
      .value("Cylinder", ShapeKind::Cylinder)
      .value("Sphere", ShapeKind::Sphere)
      .value("ConvexHull", ShapeKind::ConvexHull)
      .value("Compound", ShapeKind::Compound)
      .value("Plane", ShapeKind::Plane);

  const WorldOptions kDefaults;
  py::class_<WorldOptions>(m, "WorldOptions", "Construction options of a simulation World.")
      .def(py::init([](double time_step, double gravity, int solver_iterations,
                       double motor_position_gain, double motor_velocity_gain, double link_friction,
                       double setpoint_acceleration, double link_spinning_friction) {
             WorldOptions o;
             o.setpoint_acceleration = setpoint_acceleration;
             o.time_step = time_step;
             o.gravity = gravity;
             o.solver_iterations = solver_iterations;
             o.motor_position_gain = motor_position_gain;
             o.motor_velocity_gain = motor_velocity_gain;
             o.link_friction = link_friction;
             o.link_spinning_friction = link_spinning_friction;
             return o;
           }),
           "time_step"_a = kDefaults.time_step, "gravity"_a = kDefaults.gravity,
           "solver_iterations"_a = kDefaults.solver_iterations,
           "motor_position_gain"_a = kDefaults.motor_position_gain,
           "motor_velocity_gain"_a = kDefaults.motor_velocity_gain,
           "link_friction"_a = kDefaults.link_friction,
           "setpoint_acceleration"_a = kDefaults.setpoint_acceleration,
           "link_spinning_friction"_a = kDefaults.link_spinning_friction,
           "Defaults: the C++ WorldOptions' (the grasps' physics).")
      .def_readwrite("time_step", &WorldOptions::time_step, "fixed physics step (s), in (0, 1e-3]")
      .def_readwrite("gravity", &WorldOptions::gravity, "along -z (m/s^2)")
      .def_readwrite("solver_iterations", &WorldOptions::solver_iterations)
      .def_readwrite("motor_position_gain", &WorldOptions::motor_position_gain)
      .def_readwrite("motor_velocity_gain", &WorldOptions::motor_velocity_gain)
      .def_readwrite("link_friction", &WorldOptions::link_friction)
      .def_readwrite("link_spinning_friction", &WorldOptions::link_spinning_friction,
                     "torsional friction of the robot's links (m; soft pads), 0: point contacts")
      .def_readwrite("setpoint_acceleration", &WorldOptions::setpoint_acceleration,
                     "rad/s^2 bound of the motors' set-point profile");

  py::class_<TactilePadSpec>(m, "TactilePadSpec", "One tactile pad: texels fixed in a URDF link frame.")
      .def(py::init([](std::string name, std::string link, const PointsRef& positions,
                       const PointsRef& normals, const Eigen::VectorXd& active, double texel_area,
                       double full_scale, double spread, double reach) {
             TactilePadSpec s;
             s.name = std::move(name);
             s.link = std::move(link);
             s.positions = positions;
             s.normals = normals;
             s.active = active;
             s.texel_area = texel_area;
             s.full_scale = full_scale;
             s.spread = spread;
             s.reach = reach;
             return s;
           }),
           "name"_a, "link"_a, "positions"_a, "normals"_a, "active"_a, "texel_area"_a = 3.4e-3 * 3.4e-3,
           "full_scale"_a = 1.925e6, "spread"_a = 2.0e-3, "reach"_a = 6.0e-3,
           "positions, normals (T, 3) in the link frame; active (T,) 0/1; texel_area m^2; full_scale "
           "Pa reading 1.0; spread (m) of the contact binning Gaussian; reach (m) of a texel.")
      .def_readonly("name", &TactilePadSpec::name)
      .def_readonly("link", &TactilePadSpec::link)
      .def_readonly("positions", &TactilePadSpec::positions)
      .def_readonly("normals", &TactilePadSpec::normals)
      .def_readonly("active", &TactilePadSpec::active)
      .def_readonly("texel_area", &TactilePadSpec::texel_area)
      .def_readonly("full_scale", &TactilePadSpec::full_scale);

  py::class_<World>(m, "World",
                    "Bullet world (double precision): the robot as a btMultiBody from its URDF, "
                    "bodies, joint motors, tactile pads, batched ray casts. Frames: URDF world.")
      .def(py::init<const std::string&, const WorldOptions&>(), "urdf_xml"_a,
           py::arg_v("options", WorldOptions(), "WorldOptions()"))
      .def_static("from_urdf_file", &World::from_urdf_file, "path"_a,
                  py::arg_v("options", WorldOptions(), "WorldOptions()"))
      .def_property_readonly("time_step", &World::time_step)
      .def_property_readonly("time", &World::time, "simulated time (s)")
      .def_property_readonly("steps", &World::steps)
      .def_property_readonly("num_joints", &World::num_joints)
      .def_property_readonly("joint_names", &World::joint_names, "actuated joints in q order")
      .def_property_readonly("lower_limits", &World::lower_limits)
      .def_property_readonly("upper_limits", &World::upper_limits)
      .def_property_readonly("velocity_limits", &World::velocity_limits)
      .def_property_readonly("effort_limits", &World::effort_limits)
      .def_property_readonly("link_names", &World::link_names, "every URDF link, parent first")
      .def_property_readonly("num_multibody_links", &World::num_multibody_links)
      .def("link_index", &World::link_index, "link"_a)
      .def("set_joint_positions", &World::set_joint_positions, "q"_a,
           "Teleport the robot to q (n,) at rest; motor targets = q.")
      .def("set_joint_targets", &World::set_joint_targets, "q_target"_a,
           "Motor position targets (n,), clipped to limits; reached at most at the velocity limits.")
      .def("joint_setpoints", &World::joint_setpoints)
      .def("joint_positions", &World::joint_positions)
      .def("joint_velocities", &World::joint_velocities)
      .def("multibody_joint_positions", &World::multibody_joint_positions)
      .def("joint_motor_torques", &World::joint_motor_torques)
      .def(
          "link_pose", [](const World& w, int link) { return Eigen::Matrix4d(w.link_pose(link).matrix()); },
          "link"_a, "world_T_link (4, 4)")
      .def("link_poses", &World::link_poses, "links"_a, "(L, 16) row-major world_T_link")
      .def(
          "add_box",
          [](World& w, const Eigen::Vector3d& size, const Eigen::Matrix4d& T, double mass, double friction) {
            return w.add_box(size, isometry(T, "world_T_body"), mass, friction);
          },
          "size"_a, "world_T_body"_a, "mass"_a, "friction"_a)
      .def(
          "add_cylinder",
          [](World& w, double r, double h, const Eigen::Matrix4d& T, double mass, double friction) {
            return w.add_cylinder(r, h, isometry(T, "world_T_body"), mass, friction);
          },
          "radius"_a, "height"_a, "world_T_body"_a, "mass"_a, "friction"_a)
      .def(
          "add_sphere",
          [](World& w, double r, const Eigen::Matrix4d& T, double mass, double friction) {
            return w.add_sphere(r, isometry(T, "world_T_body"), mass, friction);
          },
          "radius"_a, "world_T_body"_a, "mass"_a, "friction"_a)
      .def(
          "add_convex_hull",
          [](World& w, const PointsRef& v, const Eigen::Matrix4d& T, double mass, double friction) {
            return w.add_convex_hull(v, isometry(T, "world_T_body"), mass, friction);
          },
          "vertices"_a, "world_T_body"_a, "mass"_a, "friction"_a)
      .def(
          "add_convex_compound",
          [](World& w, const PointsRef& v, const Eigen::VectorXi& part, const Eigen::Matrix4d& T,
             double mass, double friction) {
            return w.add_convex_compound(v, part, isometry(T, "world_T_body"), mass, friction);
          },
          "vertices"_a, "part"_a, "world_T_body"_a, "mass"_a, "friction"_a)
      .def("add_ground_plane", &World::add_ground_plane, "height"_a, "friction"_a)
      .def_property_readonly("num_bodies", &World::num_bodies)
      .def("body_mass", &World::body_mass, "body"_a)
      .def("body_kind", &World::body_kind, "body"_a)
      .def(
          "body_pose", [](const World& w, int b) { return Eigen::Matrix4d(w.body_pose(b).matrix()); },
          "body"_a, "world_T_body (4, 4)")
      .def(
          "set_body_pose",
          [](World& w, int b, const Eigen::Matrix4d& T) { w.set_body_pose(b, isometry(T, "world_T_body")); },
          "body"_a, "world_T_body"_a)
      .def("body_linear_velocity", &World::body_linear_velocity, "body"_a)
      .def("body_angular_velocity", &World::body_angular_velocity, "body"_a)
      .def("set_body_rolling_friction", &World::set_body_rolling_friction, "body"_a, "rolling"_a,
           "spinning"_a)
      .def("step", &World::step, "n"_a = 1, py::call_guard<py::gil_scoped_release>(),
           "Advance n fixed physics steps.")
      .def(
          "contacts", [](const World& w) { return contacts_dict(w.contacts()); },
          "Contact points of the last step: dict of arrays body_a, link_a, body_b, link_b (N,), "
          "world_p_a, world_p_b, world_n_b (N, 3), normal_force, distance (N,).")
      .def("body_contact_force", &World::body_contact_force, "body"_a)
      .def("set_tactile_pads", &World::set_tactile_pads, "pads"_a)
      .def_property_readonly("num_tactile_pads", &World::num_tactile_pads)
      .def(
          "tactile", [](const World& w) { return tactile_dict(w.tactile()); },
          "Mean tactile state over the last step() call: pressure (P, T) in [0, 1], force (P,) N, "
          "touches (dict: pad, body (K,), world_p, world_n (K, 3), normal_force (K,)).")
      .def(
          "ray_cast",
          [](const World& w, const PointsRef& from, const PointsRef& to) {
            RayHits h;
            {
              py::gil_scoped_release release;
              h = w.ray_cast(from, to);
            }
            return rays_dict(h);
          },
          "from_points"_a, "to_points"_a,
          "Closest hits of N rays (N, 3) -> (N, 3): dict hit, fraction (N,), world_p, world_n "
          "(N, 3), body, link (N,) (-1 where not an object / not a robot link).");
}
