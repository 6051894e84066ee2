// Kinematics per control step: forward kinematics plus Jacobians of the palm centre, the three
// fingertip pads and the three proximal pads, for the project's flat pass and for KDL's own chain
// solvers (ChainFkSolverPos_recursive + ChainJntToJacSolver) measured in the same run.
//
// Usage: bench_kinematics [path/to/robot.urdf]
#include <cstdio>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "controller/robot_model.hpp"
#include "timing.hpp"

using gpis_grasp::bench::us_per_call;
using gpis_grasp::controller::RobotModel;
using gpis_grasp::controller::RobotWorkspace;

namespace {

/// One KDL chain from the root to a frame, its solvers and buffers, built once. Held by pointer:
/// KDL's solvers keep a reference to the chain, so a KdlChain must never move.
struct KdlChain {
  KDL::Chain chain;
  std::vector<int> tree_q;  ///< KDL tree joint index of each chain joint
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk;
  std::unique_ptr<KDL::ChainJntToJacSolver> jac;
  KDL::JntArray q;
  KDL::Jacobian J;
  KDL::Frame world_T_tip;
};

std::unique_ptr<KdlChain> make_chain(const RobotModel& model, const std::string& frame) {
  auto owner = std::make_unique<KdlChain>();
  KdlChain& c = *owner;
  if (!model.tree().getChain("world", frame, c.chain))
    throw std::runtime_error("no chain to " + frame);
  for (const KDL::Segment& seg : c.chain.segments) {
    if (seg.getJoint().getType() != KDL::Joint::Fixed) {
      c.tree_q.push_back(model.tree_joint_index(seg.getJoint().getName()));
    }
  }
  c.fk = std::make_unique<KDL::ChainFkSolverPos_recursive>(c.chain);
  c.jac = std::make_unique<KDL::ChainJntToJacSolver>(c.chain);
  c.q.resize(c.chain.getNrOfJoints());
  c.J.resize(c.chain.getNrOfJoints());
  return owner;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1 ? argv[1] : std::string(GPIS_GRASP_URDF_DIR) + "/lwa3_sdh.urdf";
  const RobotModel model = RobotModel::from_urdf_file(path);
  const int n = model.num_joints();

  // Joint vectors cycled through, so that no solver can reuse the previous call's trigonometry.
  std::mt19937 rng(1058390);
  std::vector<Eigen::VectorXd> qs(1024, Eigen::VectorXd(n));
  for (auto& q : qs) {
    for (int i = 0; i < n; ++i) {
      q[i] = std::uniform_real_distribution<double>(model.lower_limits()[i],
                                                    model.upper_limits()[i])(rng);
    }
  }
  auto q_at = [&](int i) -> const Eigen::VectorXd& {
    return qs[static_cast<std::size_t>(i) & 1023u];
  };

  const std::vector<std::string> tips = {"finger_13_pad", "finger_23_pad", "thumb_3_pad"};
  const std::vector<std::string> proximal = {"finger_12_pad", "finger_22_pad", "thumb_2_pad"};
  std::vector<std::string> all = {"palm_centre"};
  all.insert(all.end(), tips.begin(), tips.end());
  all.insert(all.end(), proximal.begin(), proximal.end());

  // ---- ours ----
  RobotWorkspace ws = model.make_workspace();
  const std::vector<int> frames = model.frame_indices(all);
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, n);
  double sink = 0.0;
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero(), z = Eigen::Vector3d::UnitZ();
  // FK of the 7 frames + their 7 point Jacobians (what KDL's chain solvers give, minus rotations).
  auto ours_points = [&](int i) {
    model.update(q_at(i), ws);
    for (int f : frames) {
      sink += model.world_T_frame(ws, f).translation().x();
      model.point_jacobian(ws, f, origin, J);
      sink += J(0, 0);
    }
  };
  // The controller's full call: the above plus the z-axis (normal) Jacobians of the 6 pads.
  auto ours_full = [&](int i) {
    ours_points(i);
    for (std::size_t k = 1; k < frames.size(); ++k) {
      model.axis_jacobian(ws, frames[k], z, J);
      sink += J(1, 1);
    }
  };

  // ---- KDL chain solvers ----
  std::vector<std::unique_ptr<KdlChain>> kdl_tips, kdl_all;
  for (const auto& f : tips) kdl_tips.push_back(make_chain(model, f));
  for (const auto& f : all) kdl_all.push_back(make_chain(model, f));
  Eigen::VectorXd q_tree(model.num_tree_joints());
  int kdl_errors = 0;
  auto kdl_call = [&](std::vector<std::unique_ptr<KdlChain>>& chains, int i) {
    q_tree.noalias() = model.coupling() * q_at(i);
    for (auto& owner : chains) {
      KdlChain& c = *owner;
      for (std::size_t k = 0; k < c.tree_q.size(); ++k) c.q(k) = q_tree[c.tree_q[k]];
      kdl_errors += c.fk->JntToCart(c.q, c.world_T_tip) < 0;
      kdl_errors += c.jac->JntToJac(c.q, c.J) < 0;
      sink += c.world_T_tip.p.x() + c.J(0, 0);
    }
  };

  const int iterations = 100000;
  for (int i = 0; i < 2000; ++i) ours_full(i), kdl_call(kdl_all, i);  // warm up
  const double t_full = us_per_call(ours_full, iterations);
  const double t_points = us_per_call(ours_points, iterations);
  const double t_kdl_tips = us_per_call([&](int i) { kdl_call(kdl_tips, i); }, iterations);
  const double t_kdl_all = us_per_call([&](int i) { kdl_call(kdl_all, i); }, iterations);

  if (kdl_errors != 0) {
    std::fprintf(stderr, "KDL solvers reported %d errors\n", kdl_errors);
    return 1;
  }
  std::printf("robot %s: %d actuated joints, %d tree joints, %zu frames\n", model.name().c_str(), n,
              model.num_tree_joints(), model.frame_names().size());
  std::printf("median of 7 runs x %d calls, q cycled over 1024 random joint vectors\n\n",
              iterations);
  std::printf("%-66s %8s\n", "per call", "us");
  std::printf("%-66s %8.3f\n", "ours: FK + point J of palm centre, 3 tip pads, 3 proximal pads",
              t_points);
  std::printf("%-66s %8.3f\n", "ours, full: the above + z-axis J of the 6 pads", t_full);
  std::printf("%-66s %8.3f\n", "KDL chains: FK + J of the 3 world->fingertip-pad chains",
              t_kdl_tips);
  std::printf("%-66s %8.3f\n", "KDL chains: FK + J of all 7 world->frame chains", t_kdl_all);
  std::printf("\nratio KDL (3 tip chains) / ours full:   %6.2f\n", t_kdl_tips / t_full);
  std::printf("ratio KDL (7 chains) / ours (same work): %6.2f\n", t_kdl_all / t_points);
  std::printf("goal: ours full <= 10 us: %s\n", t_full <= 10.0 ? "met" : "NOT met");
  std::printf("(checksum %g)\n", sink);
  return 0;
}
