// The reach-and-grasp policy (Algorithm 1): the precisions and targets it blends from f, the
// gains that switch its variants, the closed loop on analytic shapes, no allocation per step.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

#include "allocation_counter.hpp"
#include "controller/fixtures.hpp"
#include "controller/reach_grasp.hpp"
#include "gpis/shapes.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::controller {
namespace {

using gpis_grasp::testing::allocation_count;
using gpis_grasp::testing::ball_gpis;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

/// q after `steps` closed-loop kinematic steps of ctrl (q <- q_next) from the given q.
Eigen::VectorXd roll_out(ReachGraspController& ctrl, Eigen::VectorXd q, int steps) {
  for (int i = 0; i < steps; ++i) q = ctrl.step(q);
  return q;
}

class ControllerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = std::make_unique<RobotModel>(RobotModel::from_urdf_file(kUrdf));
    q_ = gpis_grasp::testing::lwa3_sdh_home();
  }

  /// The world position of a frame at q.
  Eigen::Vector3d frame_at(const Eigen::VectorXd& q, const std::string& frame) const {
    RobotWorkspace ws = model_->make_workspace();
    model_->update(q, ws);
    return model_->world_p_frame(ws, model_->frame_index(frame));
  }

  std::unique_ptr<RobotModel> model_;
  Eigen::VectorXd q_;
  int i_probe_ = 0;  // a size the compiler cannot see, so the probe allocation stays
};

TEST_F(ControllerTest, PrecisionsAreBlendedByTheAlgorithmOnesRules) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspGains gains;
  ReachGraspController ctrl(*model_, ball, 0.7, gains);
  ctrl.step(q_);
  const auto& t = ctrl.tasks();
  const double f_palm = ctrl.palm_f();
  ASSERT_GT(f_palm, 0.2);
  ASSERT_LT(f_palm, 1.0);
  EXPECT_NEAR(t[kPalmPosition].rho[0], 1e3 * f_palm, 1e-9);
  EXPECT_NEAR(t[kHandAxis].rho[0], 1e2 * f_palm, 1e-9);
  EXPECT_NEAR(t[kOpposition].rho[0], 1e1 * f_palm + 300.0, 1e-9);
  for (int k = 0; k < 3; ++k) {
    const double f_pad = ctrl.grasp_tasks().state().f[GraspTasks::kProximal0 + k];
    EXPECT_NEAR(t[kProximalAlignment].rho[k],
                std::max(10.0 * std::sin(3.14159265358979 * f_pad), 0.0), 1e-9);
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(t[kTipSurface].rho[k], 4e2 * (1.0 - ctrl.tip_f()[k]), 1e-9);
    EXPECT_NEAR(t[kTipAlignment].rho[k], 1e3 * (1.0 - ctrl.tip_f()[k]), 1e-9);
  }
  // The palm target is 5 cm along -grad f.
  const Eigen::Vector3d step = t[kPalmPosition].y_target - t[kPalmPosition].y;
  EXPECT_NEAR(step.norm(), 0.05, 1e-12);
  EXPECT_GT(step.dot(Eigen::Vector3d(0.5, 0.0, 0.745) - t[kPalmPosition].y), 0.0);
  EXPECT_TRUE(t[kTactile].rho.isZero());  // no pressure given
  ctrl.step(q_, Eigen::VectorXd(), Eigen::VectorXd::Zero(6));
  const auto& f = ctrl.grasp_tasks().state().f;
  for (int k = 0; k < 6; ++k) {
    const int i = k < 3 ? GraspTasks::kTipPad0 + k : GraspTasks::kProximal0 + k - 3;
    EXPECT_NEAR(t[kTactile].rho[k], 1e3 * std::clamp(1.0 - f[i] / 0.1, 0.0, 1.0), 1e-9);
  }
}

TEST_F(ControllerTest, TipPressMovesTipTargetsInsideUntilTheFingerFeelsPressure) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspGains gains;
  ReachGraspController plain(*model_, ball, 0.7, gains);
  plain.step(q_, Eigen::VectorXd(), Eigen::VectorXd::Zero(6));
  EXPECT_TRUE(plain.tasks()[kTipSurface].y_target.isZero());  // default: on the surface
  gains.tip_press = 0.1;
  gains.tip_press_near = 1e9;  // the press as if every tip were at the surface
  ReachGraspController ctrl(*model_, ball, 0.7, gains);
  ctrl.step(q_);
  EXPECT_TRUE(ctrl.tasks()[kTipSurface].y_target.isZero());  // no pressure given
  Eigen::VectorXd p = Eigen::VectorXd::Zero(6);
  p[1] = 0.005;  // finger 2's tip pad: a quarter of tactile_target
  p[5] = 0.05;   // the thumb's proximal pad: past it
  ctrl.step(q_, Eigen::VectorXd(), p);
  const Eigen::VectorXd& y = ctrl.tasks()[kTipSurface].y_target;
  EXPECT_NEAR(y[0], -0.1, 1e-9);
  EXPECT_NEAR(y[1], -0.1 * 0.75, 1e-9);
  EXPECT_NEAR(y[2], 0.0, 1e-12);
  // The press waits for the farthest tip: with it beyond tip_press_near there is none.
  gains.tip_press_near = 0.5 * ctrl.tip_f().maxCoeff();
  ReachGraspController waiting(*model_, ball, 0.7, gains);
  waiting.step(q_, Eigen::VectorXd(), p);
  EXPECT_TRUE(waiting.tasks()[kTipSurface].y_target.isZero());
  gains.tip_press = -0.1;
  EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, gains), std::invalid_argument);
}

TEST_F(ControllerTest, PalmDepthGradientRefAndTipGateFollowTheirRules) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspGains gains;
  gains.palm_depth = -0.2;
  gains.palm_gradient_ref = 1e3;  // far above |grad f| here: the step shrinks in proportion
  gains.tip_palm_near = 2.0;
  ReachGraspController ctrl(*model_, ball, 0.7, gains);
  ctrl.step(q_);
  const auto& t = ctrl.tasks();
  const double f_palm = ctrl.palm_f();
  ASSERT_GT(f_palm, 0.2);
  EXPECT_NEAR(t[kPalmPosition].rho[0], 1e3 * (f_palm + 0.2), 1e-9);
  const double gn = ctrl.grasp_tasks().state().grad_f.row(GraspTasks::kPalm).norm();
  ASSERT_LT(gn, 1e3);
  const Eigen::Vector3d step = t[kPalmPosition].y_target - t[kPalmPosition].y;
  EXPECT_NEAR(step.norm(), 0.05 * gn / 1e3, 1e-12);
  const double gate = 1.0 - f_palm / 2.0;
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(t[kTipSurface].rho[k], 4e2 * gate * (1.0 - ctrl.tip_f()[k]), 1e-9);
    EXPECT_NEAR(t[kTipAlignment].rho[k], 1e3 * gate * (1.0 - ctrl.tip_f()[k]), 1e-9);
  }
  // A palm beyond tip_palm_near: the tips wait.
  gains.tip_palm_near = 0.5 * f_palm;
  ReachGraspController waiting(*model_, ball, 0.7, gains);
  waiting.step(q_);
  EXPECT_TRUE(waiting.tasks()[kTipSurface].rho.isZero());
  EXPECT_TRUE(waiting.tasks()[kTipAlignment].rho.isZero());
  gains.palm_depth = 0.1;
  EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, gains), std::invalid_argument);
  gains.palm_depth = 0.0;
  gains.tip_palm_near = -1.0;
  EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, gains), std::invalid_argument);
}

TEST_F(ControllerTest, SetGainsTakesEffectAtTheNextStepAndRefusesBadGainsKeepingTheOld) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspGains gains;
  gains.tip_palm_near = 0.01;  // far below f(palm) at home: the tips wait
  ReachGraspController ctrl(*model_, ball, 0.7, gains);
  const Eigen::VectorXd q1 = ctrl.step(q_);
  ASSERT_GT(ctrl.palm_f(), 0.01);
  EXPECT_TRUE(ctrl.tasks()[kTipSurface].rho.isZero());

  gains.tip_palm_near = 0.0;  // released: the tips no longer wait for the palm
  ctrl.set_gains(gains);
  EXPECT_EQ(ctrl.gains().tip_palm_near, 0.0);
  EXPECT_EQ(ctrl.gains().W.size(), q_.size());  // the default W filled in, as at construction
  const Eigen::VectorXd q2 = ctrl.step(q1);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(ctrl.tasks()[kTipSurface].rho[k], 4e2 * (1.0 - ctrl.tip_f()[k]), 1e-9);
  }
  // The same step as a controller built with those gains takes from the same q.
  ReachGraspController fresh(*model_, ball, 0.7, gains);
  EXPECT_TRUE(fresh.step(q1).isApprox(q2, 1e-12));

  ReachGraspGains bad = gains;
  bad.tip_surface = -1.0;
  EXPECT_THROW(ctrl.set_gains(bad), std::invalid_argument);
  bad = gains;
  bad.W = Eigen::VectorXd::Ones(3);
  EXPECT_THROW(ctrl.set_gains(bad), std::invalid_argument);
  EXPECT_EQ(ctrl.gains().tip_surface, gains.tip_surface);
  EXPECT_EQ(ctrl.gains().W.size(), q_.size());
}

TEST_F(ControllerTest, HandAxisUpTiltsTheHandAxisTargetTowardsApproachingFromAbove) {
  // A ball beside the palm: its normal at the palm is nearly horizontal.
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.25, 0.9), 0.045);
  TaskParameters params;
  ReachGraspController plain(*model_, ball, 0.7);
  plain.step(q_);
  params.hand_axis_up = 3.0;
  ReachGraspController up(*model_, ball, 0.7, ReachGraspGains{}, GraspFrames{}, params);
  up.step(q_);
  const GraspState& s = up.grasp_tasks().state();
  const Eigen::Vector3d n = s.grad_f.row(GraspTasks::kPalm).normalized().transpose();
  const Eigen::Vector3d z = s.world_z.row(GraspTasks::kPalm).transpose();
  const Eigen::Vector3d m = (n + Eigen::Vector3d(0.0, 0.0, 3.0)).normalized();
  EXPECT_NEAR(up.tasks()[kHandAxis].y[0], m.dot(z), 1e-12);
  EXPECT_NEAR(plain.tasks()[kHandAxis].y[0], n.dot(z), 1e-12);
  EXPECT_EQ(up.tasks()[kHandAxis].rho[0], plain.tasks()[kHandAxis].rho[0]);
  // Many steps: the palm's z axis ends nearer to -e_z than without the tilt.
  ReachGraspController a(*model_, ball, 0.7);
  ReachGraspController b(*model_, ball, 0.7, ReachGraspGains{}, GraspFrames{}, params);
  const Eigen::VectorXd qa = roll_out(a, q_, 150), qb = roll_out(b, q_, 150);
  a.step(qa);
  b.step(qb);
  const double za = a.grasp_tasks().state().world_z(GraspTasks::kPalm, 2);
  const double zb = b.grasp_tasks().state().world_z(GraspTasks::kPalm, 2);
  EXPECT_LT(zb, za - 0.1) << "palm z . e_z without " << za << ", with hand_axis_up " << zb;
  for (const double bad : {-1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    params.hand_axis_up = bad;
    EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, ReachGraspGains{}, GraspFrames{}, params),
                 std::invalid_argument)
        << bad;
  }
}

TEST_F(ControllerTest, ThumbHeightKeepsTheThumbFromRisingAboveTheFingers) {
  // The elbow bent (within its limits) so that the palm's x axis (thumb to fingers) points 0.5
  // below level: the thumb is raised. Every other precision 0, so that only the thumb-height
  // task acts.
  Eigen::VectorXd q = q_;
  q[3] -= 0.6;
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.2), 0.045);
  RobotWorkspace ws = model_->make_workspace();
  auto x_z = [&](const Eigen::VectorXd& qq) {
    model_->update(qq, ws);
    return model_->world_R_frame(ws, model_->frame_index("palm_centre"))(2, 0);
  };
  ASSERT_LT(x_z(q), -0.4);
  ReachGraspGains gains;
  gains.palm_position = gains.hand_axis = gains.tip_surface = gains.opposition = 0.0;
  gains.opposition_floor = gains.tip_alignment = gains.proximal_alignment = 0.0;
  gains.object_collision = gains.posture = gains.tactile = 0.0;
  gains.joint_limits = gains.table_collision = gains.finger_collision = 0.0;
  ReachGraspController free_roll(*model_, ball, 0.3, gains);
  gains.thumb_height = 1e3;
  ReachGraspController kept(*model_, ball, 0.3, gains);
  kept.step(q);
  // y is the hinge min(0, x_palm . e_z + thumb_rise), its precision the gain, its Jacobian the
  // central differences of y
  const TaskVariable t = kept.tasks()[kThumbHeight];
  EXPECT_NEAR(t.y[0], x_z(q) + 0.2, 1e-12);
  EXPECT_EQ(t.rho[0], 1e3);
  EXPECT_EQ(t.y_target[0], 0.0);
  const double h = 1e-6;
  for (int j = 0; j < q.size(); ++j) {
    Eigen::VectorXd qp = q, qm = q;
    qp[j] += h;
    qm[j] -= h;
    EXPECT_NEAR(t.J(0, j), (x_z(qp) - x_z(qm)) / (2 * h), 1e-6) << "joint " << j;
  }
  free_roll.step(q);
  EXPECT_EQ(free_roll.tasks()[kThumbHeight].rho[0], 0.0);  // the paper's default: off
  // Many steps: the thumb comes down to the hinge's edge and no further with the task; without
  // it nothing moves.
  EXPECT_NEAR(x_z(roll_out(kept, q, 300)), -0.2, 0.01);
  EXPECT_EQ(roll_out(free_roll, q, 300), q);
  // A thumb below the fingers is left alone: the hinge is inactive, its row zero.
  Eigen::VectorXd q_low = q_;
  q_low[5] += 0.6;
  ASSERT_GT(x_z(q_low), 0.4);
  kept.step(q_low);
  EXPECT_EQ(kept.tasks()[kThumbHeight].y[0], 0.0);
  EXPECT_TRUE(kept.tasks()[kThumbHeight].J.isZero());
  for (const double bad : {-1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    gains.thumb_height = bad;
    EXPECT_THROW(ReachGraspController(*model_, ball, 0.3, gains), std::invalid_argument) << bad;
  }
  for (const double bad : {-1.5, 1.5, std::nan("")}) {
    TaskParameters params;
    params.thumb_rise = bad;
    EXPECT_THROW(GraspTasks(*model_, GraspFrames{}, params), std::invalid_argument) << bad;
  }
}

TEST_F(ControllerTest, ThumbOppositionTwoOpensTheKnuckleTowardsTheParallelGrasp) {
  // A box below the palm; the same gains and posture, only the thumb's weight in the opposition
  // differs: with 2 the fingers turn side by side against the thumb (knuckle towards 0).
  auto box = std::make_shared<gpis::BoxPotential>(Eigen::Vector3d(0.5, 0.0, 0.755),
                                                  Eigen::Vector3d(0.06, 0.06, 0.11),
                                                  Eigen::Matrix3d::Identity());
  TaskParameters params;
  params.thumb_opposition = 2.0;
  ReachGraspController tripod(*model_, box, 0.7);
  ReachGraspController parallel(*model_, box, 0.7, ReachGraspGains{}, GraspFrames{}, params);
  const Eigen::VectorXd qa = roll_out(tripod, q_, 200), qb = roll_out(parallel, q_, 200);
  const int knuckle = model_->joint_index("knuckle");
  EXPECT_LT(qb[knuckle], qa[knuckle] - 0.2)
      << "knuckle with w = 1: " << qa[knuckle] << ", with w = 2: " << qb[knuckle];
}

TEST_F(ControllerTest, StepIsClampedAndWithinJointLimits) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.1, 0.745), 0.045);
  for (bool dynamic : {false, true}) {
    ReachGraspGains gains;
    gains.dynamic = dynamic;
    ReachGraspController ctrl(*model_, ball, 0.7, gains);
    Eigen::VectorXd q = q_;
    for (int i = 0; i < 50; ++i) {
      const Eigen::VectorXd next = ctrl.step(q);
      EXPECT_LE((next - q).cwiseAbs().maxCoeff(), 0.01 + 1e-15);
      EXPECT_TRUE((next.array() >= model_->lower_limits().array()).all());
      EXPECT_TRUE((next.array() <= model_->upper_limits().array()).all());
      q = next;
    }
  }
}

TEST_F(ControllerTest, ClosedLoopBringsTheTipsTowardsTheSurface) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspController ctrl(*model_, ball, 0.7);
  Eigen::VectorXd q = q_;
  q = ctrl.step(q);
  const double start = ctrl.tip_f().cwiseAbs().maxCoeff();
  for (int i = 0; i < 300; ++i) q = ctrl.step(q);
  EXPECT_LT(ctrl.tip_f().cwiseAbs().maxCoeff(), 0.5 * start);
}

TEST_F(ControllerTest, BadArgumentsThrow) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  EXPECT_THROW(ReachGraspController(*model_, nullptr, 0.7), std::invalid_argument);
  ReachGraspGains bad;
  bad.palm_position = -1.0;
  EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, bad), std::invalid_argument);
  bad = ReachGraspGains();
  bad.W = Eigen::VectorXd::Ones(3);
  EXPECT_THROW(ReachGraspController(*model_, ball, 0.7, bad), std::invalid_argument);
  ReachGraspController ctrl(*model_, ball, 0.7);
  EXPECT_THROW(ctrl.step(q_, Eigen::VectorXd::Zero(3)), std::invalid_argument);
  EXPECT_THROW(ctrl.set_potential(std::make_shared<gpis::ConstantPotential>(2, 1.0)),
               std::invalid_argument);
}

TEST_F(ControllerTest, StepAllocatesNothing) {
  const Eigen::VectorXd q = q_;
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.05, 0.0, -0.1);
  std::shared_ptr<const gpis::Potential> ball = std::make_shared<gpis::SpherePotential>(c, 0.045);
  std::shared_ptr<const gpis::Potential> g = ball_gpis(c, 0.045, 100);
  for (bool dynamic : {false, true}) {
    for (const auto& potential : {ball, g}) {
      ReachGraspGains gains;
      gains.dynamic = dynamic;
      ReachGraspController ctrl(*model_, potential, 0.7, gains);
      Eigen::VectorXd q_next(14), cur = q;
      const Eigen::VectorXd dq = Eigen::VectorXd::Zero(14), pressure = Eigen::VectorXd::Zero(6);
      ctrl.step_into(cur, dq, pressure, q_next);  // warm-up (the GPIS's per-thread buffers)
      const long before = allocation_count();
      for (int i = 0; i < 20; ++i) {
        ctrl.step_into(cur, dq, pressure, q_next);
        cur = q_next;
      }
      const long after = allocation_count();
      EXPECT_EQ(after - before, 0) << (dynamic ? "dynamic" : "kinematic");
      // The counter does see Eigen's heap (which calls malloc, not operator new).
      const Eigen::VectorXd probe = Eigen::VectorXd::Ones(64 + i_probe_);
      EXPECT_GT(allocation_count(), after);
      EXPECT_GT(probe.sum(), 0.0);
      EXPECT_TRUE(cur.allFinite());
    }
  }
}

/// A ball whose value, gradient or Hessian turns non-finite at one point count of the batch.
class BrokenBall final : public gpis::Potential {
 public:
  enum class Broken { Value, Gradient, Hessian };
  BrokenBall(Broken what, double bad) : what_(what), bad_(bad) {}
  int dim() const override { return 3; }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override {
    ball_.evaluate_into(x, n, value, gradient, hessian);
    if (what_ == Broken::Value) value[n - 1] = bad_;
    if (what_ == Broken::Gradient && gradient) gradient[1] = bad_;
    if (what_ == Broken::Hessian && hessian) hessian[4] = bad_;
  }

 private:
  gpis::SpherePotential ball_{Eigen::Vector3d(0.5, 0.0, 0.745), 0.045};
  Broken what_;
  double bad_;
};

std::string runtime_message(ReachGraspController& ctrl, const Eigen::VectorXd& q) {
  try {
    ctrl.step(q);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "no std::runtime_error";
}

TEST_F(ControllerTest, NonFinitePotentialOutputIsReportedWithTheQuantityAndThePoint) {
  using Broken = BrokenBall::Broken;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (auto [what, name] :
       {std::pair{Broken::Value, "value"}, std::pair{Broken::Gradient, "gradient"},
        std::pair{Broken::Hessian, "Hessian"}}) {
    for (double bad : {nan, inf, -inf}) {
      ReachGraspController ctrl(*model_, std::make_shared<BrokenBall>(what, bad), 0.7);
      const std::string m = runtime_message(ctrl, q_);
      EXPECT_NE(m.find(std::string("potential returned a non-finite ") + name), std::string::npos)
          << m;
      EXPECT_NE(m.find(" at ("), std::string::npos) << m;
      EXPECT_NE(m.find("a point of frame '"), std::string::npos) << m;
    }
  }
  // The first point of the batch is the palm's, at the palm frame's origin.
  ReachGraspController ctrl(*model_, std::make_shared<BrokenBall>(Broken::Gradient, nan), 0.7);
  const Eigen::Vector3d palm = frame_at(q_, "palm_centre");
  char at[128];
  std::snprintf(at, sizeof at,
                "gradient (nan) at (%.6g, %.6g, %.6g), a point of frame 'palm_centre'", palm.x(),
                palm.y(), palm.z());
  EXPECT_EQ(runtime_message(ctrl, q_), std::string("potential returned a non-finite ") + at);
}

/// Everything a step leaves behind: each task's y, target, precision and Jacobian, the potential
/// at the points, the last step and its clamp scale.
std::vector<double> controller_state(const ReachGraspController& ctrl) {
  std::vector<double> out;
  auto put = [&](const auto& m) { out.insert(out.end(), m.data(), m.data() + m.size()); };
  for (const auto& t : ctrl.tasks()) {
    put(t.y);
    put(t.y_target);
    put(t.rho);
    put(t.J);
  }
  put(ctrl.grasp_tasks().state().f);
  put(ctrl.grasp_tasks().state().grad_f);
  put(ctrl.grasp_tasks().state().world_p);
  put(ctrl.last_delta());
  out.push_back(ctrl.last_clamp_scale());
  return out;
}

TEST_F(ControllerTest, ARefusedStepLeavesTheControllerAsItWas) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspController ctrl(*model_, ball, 0.7);
  Eigen::VectorXd q = ctrl.step(q_);
  q = ctrl.step(q);
  const std::vector<double> before = controller_state(ctrl);
  // A potential that fails at the next q, after the kinematics were evaluated there.
  ctrl.set_potential(std::make_shared<BrokenBall>(BrokenBall::Broken::Hessian,
                                                  std::numeric_limits<double>::quiet_NaN()));
  Eigen::VectorXd q_next = Eigen::VectorXd::Constant(q.size(), 7.0);
  const Eigen::VectorXd q_moved = q + Eigen::VectorXd::Constant(q.size(), 0.01);
  EXPECT_THROW(ctrl.step_into(q_moved, Eigen::VectorXd(), Eigen::VectorXd(), q_next),
               std::runtime_error);
  EXPECT_EQ(controller_state(ctrl), before);
  EXPECT_TRUE((q_next.array() == 7.0).all());
  // Bad pressure is refused too, with nothing changed; the controller then steps as if the
  // refused calls never happened.
  ctrl.set_potential(ball);
  EXPECT_THROW(ctrl.step(q_moved, Eigen::VectorXd(), Eigen::VectorXd::Constant(6, std::nan(""))),
               std::invalid_argument);
  EXPECT_EQ(controller_state(ctrl), before);
  ReachGraspController twin(*model_, ball, 0.7);
  twin.step(twin.step(q_));
  EXPECT_EQ(ctrl.step(q_moved), twin.step(q_moved));
}

TEST_F(ControllerTest, AbsurdJointPositionsAreRefusedNamingTheJoint) {
  auto ball = std::make_shared<gpis::SpherePotential>(Eigen::Vector3d(0.5, 0.0, 0.745), 0.045);
  ReachGraspController ctrl(*model_, ball, 0.7);
  for (double absurd : {1e308, -1e7, 1.0000001e6}) {
    Eigen::VectorXd q = q_;
    q[0] = absurd;
    try {
      ctrl.step(q);
      ADD_FAILURE() << "q[0] = " << absurd << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("q[0] (joint 'arm_1') is "), std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find("beyond +-1e6"), std::string::npos) << e.what();
    }
  }
  // Far outside the joint limits but within the range: finite targets, clamped to the limits.
  Eigen::VectorXd q = q_;
  q[0] = 1e5;
  const Eigen::VectorXd next = ctrl.step(q);
  EXPECT_TRUE(next.allFinite());
  EXPECT_LE(next[0], model_->upper_limits()[0]);
}

TEST(ReachGraspGains, NamesListEveryFieldOnceInDeclarationOrder) {
  const std::set<std::string> unique(std::begin(kReachGraspGainNames),
                                     std::end(kReachGraspGainNames));
  EXPECT_EQ(unique.size(), std::size(kReachGraspGainNames));
  EXPECT_EQ(std::size(kReachGraspGainNames), 27u);
  EXPECT_EQ(std::string(kReachGraspGainNames[0]), "dt");
  EXPECT_EQ(std::string(std::end(kReachGraspGainNames)[-1]), "W");
  EXPECT_EQ(std::size(kTaskParameterNames), 9u);
  EXPECT_EQ(std::string(kTaskParameterNames[0]), "joint_limit_margin");
  EXPECT_EQ(std::string(std::end(kTaskParameterNames)[-1]), "posture_target");
}

TEST(ReachGraspGains, DefaultsAreThePapersKinematicController) {
  const ReachGraspGains g;
  EXPECT_EQ(g.dt, 0.01);
  EXPECT_EQ(g.palm_position, 1e3);
  EXPECT_EQ(g.palm_step, 0.05);
  EXPECT_EQ(g.tip_surface, 4e2);
  EXPECT_EQ(g.tip_alignment, 1e3);
  EXPECT_EQ(g.opposition, 1e1);
  EXPECT_EQ(g.palm_depth, 0.0);
  EXPECT_EQ(g.tip_press, 0.0);
  EXPECT_FALSE(g.dynamic);
  EXPECT_EQ(g.W.size(), 0);
  const TaskParameters p;
  EXPECT_EQ(p.hand_axis_up, 0.0);
  EXPECT_EQ(p.thumb_opposition, 1.0);
  EXPECT_EQ(p.posture_target.size(), 0);
}

}  // namespace
}  // namespace gpis_grasp::controller
