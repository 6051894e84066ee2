// One full control step of the reach-and-grasp controller (forward kinematics and Jacobians of
// every task point, the potential with Hessians at the palm, tips and proximal pads, all twelve
// task variables, Algorithm 1's blending, the 14-DoF Cholesky solve and the clamps), for a GPIS of
// 200 observations with normals, beside baselines measured in the same run: the same step with an
// analytic sphere, the potential calls alone, and a naive allocating step that rebuilds the task
// set and solver every call.
//
// Usage: bench_control [path/to/robot.urdf]
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "controller/fixtures.hpp"
#include "controller/reach_grasp.hpp"
#include "gpis/gpis.hpp"
#include "gpis/kernel.hpp"
#include "gpis/shapes.hpp"
#include "timing.hpp"

using namespace gpis_grasp;
using gpis_grasp::bench::us_per_call;
using gpis_grasp::testing::ball_gpis;

int main(int argc, char** argv) {
  const std::string urdf = argc > 1 ? argv[1] : std::string(GPIS_GRASP_URDF_DIR) + "/lwa3_sdh.urdf";
  const controller::RobotModel model = controller::RobotModel::from_urdf_file(urdf);
  const double pi = 3.14159265358979323846;
  Eigen::VectorXd q(14);
  q << 0.0, -0.4, 0.0, -1.3, 0.0, -1.4, 0.0, pi / 3, -pi / 6, pi / 6, -pi / 6, pi / 6, -pi / 6,
      pi / 6;
  const Eigen::Vector3d c(0.5, 0.0, 0.745);
  std::shared_ptr<const gpis::Potential> gp = ball_gpis(c, 0.045, 200);
  std::shared_ptr<const gpis::Potential> sphere = std::make_shared<gpis::SpherePotential>(c, 0.045);

  // Distinct joint vectors along a closed-loop rollout, so that nothing is measured at one point.
  std::vector<Eigen::VectorXd> qs;
  {
    controller::ReachGraspController ctrl(model, sphere, 0.7);
    Eigen::VectorXd cur = q;
    for (int i = 0; i < 256; ++i) {
      qs.push_back(cur);
      cur = ctrl.step(cur);
    }
  }
  const Eigen::VectorXd none;
  Eigen::VectorXd q_next(14);
  double sink = 0.0;

  controller::ReachGraspController ctrl_gp(model, gp, 0.7);
  controller::ReachGraspController ctrl_sphere(model, sphere, 0.7);
  controller::ReachGraspGains dyn;
  dyn.dynamic = true;
  controller::ReachGraspController ctrl_gp_dyn(model, gp, 0.7, dyn);
  const int iters = 2000;
  const double t_gp = us_per_call(
      [&](int i) {
        ctrl_gp.step_into(qs[i % qs.size()], none, none, q_next);
        sink += q_next[0];
      },
      iters);
  const double t_gp_dyn = us_per_call(
      [&](int i) {
        ctrl_gp_dyn.step_into(qs[i % qs.size()], none, none, q_next);
        sink += q_next[0];
      },
      iters);
  const double t_sphere = us_per_call(
      [&](int i) {
        ctrl_sphere.step_into(qs[i % qs.size()], none, none, q_next);
        sink += q_next[0];
      },
      iters);
  // The potential calls of one step alone (7 points with Hessians, 11 with gradients).
  RowMatrixXd pts = RowMatrixXd::Constant(18, 3, 0.0);
  for (int i = 0; i < 18; ++i) pts.row(i) = (c + Eigen::Vector3d(0.01 * i, 0.05, 0.1)).transpose();
  Eigen::VectorXd val(18);
  RowMatrixXd grad(18, 3), hess(18, 9);
  const double t_gp_eval = us_per_call(
      [&](int) {
        gp->evaluate_into(pts.data(), 7, val.data(), grad.data(), hess.data());
        gp->evaluate_into(pts.row(7).data(), 11, val.data() + 7, grad.row(7).data(), nullptr);
        sink += val[0];
      },
      iters);
  // Naive: a fresh controller (task set, buffers, solver) per step, allocating everything.
  const double t_naive = us_per_call(
      [&](int i) {
        controller::ReachGraspController fresh(model, gp, 0.7);
        const Eigen::VectorXd next = fresh.step(qs[i % qs.size()]);
        sink += next[0];
      },
      200);

  std::printf("control step, 14 DoF, all 12 task variables (median of 7 runs)\n");
  std::printf(
      "  GPIS (200 obs + normals), kinematic : %8.2f us   (goal <= 50 us; 100 Hz leaves 10000 "
      "us)\n",
      t_gp);
  std::printf("  GPIS (200 obs + normals), dynamic   : %8.2f us   ratio to kinematic %.2f\n",
              t_gp_dyn, t_gp_dyn / t_gp);
  std::printf("  analytic sphere, kinematic          : %8.2f us   GPIS / sphere = %.2f\n", t_sphere,
              t_gp / t_sphere);
  std::printf("  GPIS potential calls of one step    : %8.2f us   share of the GPIS step %.0f %%\n",
              t_gp_eval, 100.0 * t_gp_eval / t_gp);
  std::printf("  naive allocating step (GPIS)        : %8.2f us   naive / preallocated = %.2f\n",
              t_naive, t_naive / t_gp);
  std::printf("(sink %g)\n", sink);
  return 0;
}
