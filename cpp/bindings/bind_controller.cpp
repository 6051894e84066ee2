// Bindings of cpp/controller: the robot model (URDF -> KDL -> flat kinematics), the task
// variables' parameters, the gains and the reach-and-grasp controller.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstddef>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "controller/reach_grasp.hpp"
#include "controller/robot_model.hpp"
#include "controller/solver.hpp"
#include "controller/tasks.hpp"
#include "gpis/potential.hpp"

namespace py = pybind11;
using namespace py::literals;
using gpis_grasp::Points;
using gpis_grasp::RowMatrixXd;
using gpis_grasp::controller::RobotModel;
using gpis_grasp::controller::ReachGraspController;
using gpis_grasp::controller::ReachGraspGains;
using gpis_grasp::controller::StepSolver;
using gpis_grasp::controller::TaskParameters;
using gpis_grasp::controller::TaskVariable;

namespace {

using QsRef = Eigen::Ref<const RowMatrixXd>;
using PointsRef = gpis_grasp::Points3Ref;

/// A Python tuple of the names in a C array of strings.
template <std::size_t N>
py::tuple names_tuple(const char* const (&names)[N]) {
  py::tuple out(N);
  for (std::size_t i = 0; i < N; ++i) out[i] = py::str(names[i]);
  return out;
}

}  // namespace

void bind_controller(py::module_& m) {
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

  // ---- the reach-and-grasp controller (cpp/controller/reach_grasp.hpp) ----
  py::class_<TaskVariable>(m, "TaskVariable", "One task variable at the current q (copies).")
      .def(py::init([](std::string name, const Eigen::VectorXd& y, const Eigen::VectorXd& y_target,
                       const Eigen::VectorXd& rho, const RowMatrixXd& J) {
             const auto d = y.size();
             if (y_target.size() != d || rho.size() != d || J.rows() != d) {
               throw std::invalid_argument(
                   "task '" + name + "': y, y_target, rho and the rows of J must agree, got " +
                   std::to_string(d) + ", " + std::to_string(y_target.size()) + ", " +
                   std::to_string(rho.size()) + ", " + std::to_string(J.rows()));
             }
             if (!y.allFinite() || !y_target.allFinite() || !rho.allFinite() || !J.allFinite()) {
               throw std::invalid_argument("task '" + name + "': y, y_target, rho and J must be finite");
             }
             if ((rho.array() < 0.0).any()) {
               throw std::invalid_argument("task '" + name + "': rho must be >= 0");
             }
             return TaskVariable{std::move(name), y, y_target, rho, J};
           }),
           "name"_a, "y"_a, "y_target"_a, "rho"_a, "J"_a,
           "A task variable y (d,) with target y_target (d,), precisions rho (d,) >= 0 and "
           "Jacobian J (d, n).")
      .def_readonly("name", &TaskVariable::name)
      .def_property_readonly("y", [](const TaskVariable& t) { return Eigen::VectorXd(t.y); })
      .def_property_readonly("y_target", [](const TaskVariable& t) { return Eigen::VectorXd(t.y_target); })
      .def_property_readonly("rho", [](const TaskVariable& t) { return Eigen::VectorXd(t.rho); })
      .def_property_readonly("J", [](const TaskVariable& t) { return RowMatrixXd(t.J); }, "(d, n)");

  py::class_<StepSolver>(m, "StepSolver",
                         "The per-step operational-space solve of the reach-and-grasp controller "
                         "for any task variables: the minimiser delta of sum rho (y* - y - J "
                         "delta)^2 + delta^T W delta + (delta - delta_prev)^T H (delta - "
                         "delta_prev).")
      .def(py::init<int>(), "n"_a)
      .def(
          "solve",
          [](StepSolver& s, const std::vector<TaskVariable>& tasks, const Eigen::VectorXd& W,
             const std::optional<Eigen::VectorXd>& H, const std::optional<Eigen::VectorXd>& delta_prev) {
            if (!W.allFinite() || (W.array() <= 0.0).any()) {
              throw std::invalid_argument("W must be finite and > 0");
            }
            const Eigen::VectorXd none;
            if (H && (!H->allFinite() || (H->array() < 0.0).any())) {
              throw std::invalid_argument("H must be finite and >= 0");
            }
            if (delta_prev && !delta_prev->allFinite()) {
              throw std::invalid_argument("delta_prev must be finite");
            }
            Eigen::VectorXd delta(W.size());
            s.solve(tasks, W, H ? *H : none, delta_prev ? *delta_prev : none, delta);
            return delta;
          },
          "tasks"_a, "W"_a, "H"_a = py::none(), "delta_prev"_a = py::none(),
          "tasks (list of TaskVariable), W (n,) > 0, H (n,) >= 0 or None, delta_prev (n,) or None "
          "-> delta (n,).");

  py::class_<ReachGraspGains> gains(m, "ReachGraspGains",
                                    "Precisions and step parameters of the reach-grasp controller.");
  gains.def(py::init<>());
#define GPIS_GRASP_BIND_FIELD(type, name, value, doc) \
  gains.def_readwrite(#name, &ReachGraspGains::name, doc);
  GPIS_GRASP_REACH_GRASP_GAINS(GPIS_GRASP_BIND_FIELD)
#undef GPIS_GRASP_BIND_FIELD
  m.attr("REACH_GRASP_GAIN_NAMES") = names_tuple(gpis_grasp::controller::kReachGraspGainNames);

  py::class_<TaskParameters> parameters(m, "TaskParameters",
                                        "Geometric parameters of the task variables.");
  parameters.def(py::init<>());
#define GPIS_GRASP_BIND_FIELD(type, name, value, doc) \
  parameters.def_readwrite(#name, &TaskParameters::name, doc);
  GPIS_GRASP_TASK_PARAMETERS(GPIS_GRASP_BIND_FIELD)
#undef GPIS_GRASP_BIND_FIELD
  m.attr("TASK_PARAMETER_NAMES") = names_tuple(gpis_grasp::controller::kTaskParameterNames);

  py::class_<ReachGraspController>(m, "ReachGraspController",
                                   "Algorithm 1 (C++). Use gpis_grasp.ReachGraspController.")
      .def(py::init([](const RobotModel& model, std::shared_ptr<gpis_grasp::gpis::Potential> potential,
                       double table_z, const ReachGraspGains& gains, const TaskParameters& params) {
             return std::make_unique<ReachGraspController>(
                 model, std::shared_ptr<const gpis_grasp::gpis::Potential>(std::move(potential)),
                 table_z, gains, gpis_grasp::controller::GraspFrames{}, params);
           }),
           "model"_a, "potential"_a, "table_z"_a, "gains"_a, "parameters"_a)
      .def(
          "step",
          [](ReachGraspController& c, const Eigen::VectorXd& q, const std::optional<Eigen::VectorXd>& dq,
             const std::optional<Eigen::VectorXd>& pressure) {
            const Eigen::VectorXd none;
            return c.step(q, dq ? *dq : none, pressure ? *pressure : none);
          },
          "q"_a, "dq"_a = py::none(), "pressure"_a = py::none(),
          py::call_guard<py::gil_scoped_release>(),
          "q (n,), dq (n,) or None, pressure (6,) or None -> joint targets q_next (n,).")
      .def(
          "set_potential",
          [](ReachGraspController& c, std::shared_ptr<gpis_grasp::gpis::Potential> p) {
            c.set_potential(std::shared_ptr<const gpis_grasp::gpis::Potential>(std::move(p)));
          },
          "potential"_a)
      .def("set_gains", &ReachGraspController::set_gains, "gains"_a,
           "Replaces the gains from the next step on; ValueError for a bad gain (the old ones "
           "kept).")
      .def_property_readonly("tasks", &ReachGraspController::tasks)
      .def_property_readonly("palm_f", &ReachGraspController::palm_f)
      .def_property_readonly("tip_f", &ReachGraspController::tip_f)
      .def_property_readonly("opposition", &ReachGraspController::opposition)
      .def_property_readonly("dt", &ReachGraspController::dt)
      .def_property_readonly("table_z", &ReachGraspController::table_z)
      // A copy: set_gains replaces the controller's gains, and views into them would dangle.
      .def_property_readonly("gains",
                             [](const ReachGraspController& c) { return ReachGraspGains(c.gains()); })
      .def_property_readonly("last_delta", &ReachGraspController::last_delta)
      .def_property_readonly("last_clamp_scale", &ReachGraspController::last_clamp_scale)
      .def_property_readonly(
          "points",
          [](const ReachGraspController& c) { return Points(c.grasp_tasks().state().world_p); },
          "(P, 3) world positions of the task points: palm, tips, proximal pads, tip pads, object "
          "points, finger ends, table points.")
      .def_property_readonly("point_f", [](const ReachGraspController& c) {
        return Eigen::VectorXd(c.grasp_tasks().state().f);
      }, "f at the first num_potential_points task points.")
      .def_static("default_hand_posture", &ReachGraspController::default_hand_posture);
}
