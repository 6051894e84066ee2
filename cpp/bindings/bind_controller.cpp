// Bindings of cpp/controller: the robot model (URDF -> KDL -> flat kinematics).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "controller/robot_model.hpp"

namespace py = pybind11;
using namespace py::literals;
using gpis_grasp::controller::FileNotFound;
using gpis_grasp::controller::Points;
using gpis_grasp::controller::RobotModel;
using gpis_grasp::controller::RowMatrixXd;

namespace {

using QsRef = Eigen::Ref<const RowMatrixXd>;
using PointsRef = Eigen::Ref<const Points>;

}  // namespace

void bind_controller(py::module_& m) {
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const FileNotFound& e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    }
  });

  py::class_<RobotModel>(m, "RobotModel",
                         "Immutable kinematic model from a URDF (urdfdom -> KDL tree -> flat pass). "
                         "q always has num_joints actuated entries; mimic joints follow them.")
      .def_static("from_urdf_file", &RobotModel::from_urdf_file, "path"_a,
                  "Loads a URDF file (FileNotFoundError if missing, ValueError if malformed).")
      .def_static("from_urdf_string", &RobotModel::from_urdf_string, "urdf_xml"_a,
                  "Loads URDF text (ValueError if malformed).")
      .def_property_readonly("name", &RobotModel::name)
      .def_property_readonly("num_joints", &RobotModel::num_joints)
      .def_property_readonly("num_tree_joints", &RobotModel::num_tree_joints)
      .def_property_readonly("joint_names", &RobotModel::joint_names,
                             "Actuated joint names in q order.")
      .def_property_readonly("frame_names", &RobotModel::frame_names, "Every link, parent first.")
      .def_property_readonly("lower_limits", &RobotModel::lower_limits, "(n,)")
      .def_property_readonly("upper_limits", &RobotModel::upper_limits, "(n,)")
      .def_property_readonly("velocity_limits", &RobotModel::velocity_limits, "(n,)")
      .def_property_readonly("effort_limits", &RobotModel::effort_limits, "(n,)")
      .def_property_readonly("coupling", &RobotModel::coupling,
                             "C (n_tree, n): q_tree = C q + tree_offset (KDL tree joint order).")
      .def_property_readonly("tree_offset", &RobotModel::tree_offset, "(n_tree,)")
      .def("joint_index", &RobotModel::joint_index, "joint"_a)
      .def("frame_index", &RobotModel::frame_index, "frame"_a)
      .def("tree_joint_index", &RobotModel::tree_joint_index, "joint"_a)
      .def(
          "frame_poses",
          [](const RobotModel& model, const QsRef& q, const std::vector<std::string>& frames) {
            return model.frame_poses(q, model.frame_indices(frames));
          },
          "q"_a.noconvert(), "frames"_a, py::call_guard<py::gil_scoped_release>(),
          "world_T_frame for q (B, n) and F frames: (B * F, 16), row-major 4x4 per row.")
      .def(
          "point_positions",
          [](const RobotModel& model, const QsRef& q, const std::vector<std::string>& frames,
             const PointsRef& points) {
            Points world_p;
            model.point_positions(q, model.frame_indices(frames), points, &world_p, nullptr);
            return world_p;
          },
          "q"_a.noconvert(), "frames"_a, "points"_a.noconvert(),
          py::call_guard<py::gil_scoped_release>(),
          "World positions (B * F, 3) of points (F, 3), row f fixed in frames[f].")
      .def(
          "point_jacobians",
          [](const RobotModel& model, const QsRef& q, const std::vector<std::string>& frames,
             const PointsRef& points) {
            Points world_p;
            RowMatrixXd J_p_q;
            model.point_positions(q, model.frame_indices(frames), points, &world_p, &J_p_q);
            return py::make_tuple(world_p, J_p_q);
          },
          "q"_a.noconvert(), "frames"_a, "points"_a.noconvert(),
          "(world positions (B * F, 3), J_p_q (B * F * 3, n)) of points (F, 3) fixed in frames.")
      .def(
          "axis_directions",
          [](const RobotModel& model, const QsRef& q, const std::vector<std::string>& frames,
             const PointsRef& axes) {
            Points world_d;
            model.axis_directions(q, model.frame_indices(frames), axes, &world_d, nullptr);
            return world_d;
          },
          "q"_a.noconvert(), "frames"_a, "axes"_a.noconvert(),
          py::call_guard<py::gil_scoped_release>(),
          "World directions (B * F, 3) of axes (F, 3), row f fixed in frames[f].")
      .def(
          "axis_jacobians",
          [](const RobotModel& model, const QsRef& q, const std::vector<std::string>& frames,
             const PointsRef& axes) {
            Points world_d;
            RowMatrixXd J_d_q;
            model.axis_directions(q, model.frame_indices(frames), axes, &world_d, &J_d_q);
            return py::make_tuple(world_d, J_d_q);
          },
          "q"_a.noconvert(), "frames"_a, "axes"_a.noconvert(),
          "(world directions (B * F, 3), J_d_q (B * F * 3, n)) of axes (F, 3) fixed in frames.");
}
