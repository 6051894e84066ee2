// Task variables of the reach-and-grasp controller: every Jacobian against central differences of
// its y(q), with an analytic shape and with a GPIS; the tactile model Jacobian; no allocation in
// the task update.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "allocation_counter.hpp"
#include "controller/fixtures.hpp"
#include "controller/tasks.hpp"
#include "gpis/shapes.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::controller {

namespace {

using gpis_grasp::testing::allocation_count;
using gpis_grasp::testing::ball_gpis;
using gpis_grasp::testing::matrices_near;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

Eigen::VectorXd home_q() { return gpis_grasp::testing::lwa3_sdh_home(); }

class TasksTest : public ::testing::Test {
 protected:
  void SetUp() override { model_ = std::make_unique<RobotModel>(RobotModel::from_urdf_file(kUrdf)); }

  /// Palm centre and first tip at home, to place objects where the tasks are active.
  Eigen::Vector3d frame_at(const Eigen::VectorXd& q, const std::string& frame) const {
    RobotWorkspace ws = model_->make_workspace();
    model_->update(q, ws);
    return model_->world_p_frame(ws, model_->frame_index(frame));
  }

  /// Compares every task's J (except tactile, whose y is measured, not a function of q) with
  /// central differences of y; rows whose hinge switches within +-h are skipped.
  void check_jacobians(const gpis::Potential& f, const Eigen::VectorXd& q, double table_z,
                       TaskParameters params = {}) {
    GraspTasks tasks(*model_, GraspFrames{}, params);
    const Eigen::VectorXd none;
    tasks.update(q, f, table_z, none);
    const std::vector<TaskVariable> base = tasks.tasks();
    // h = 1e-6 rad: truncation ~h^2 |y'''| (y''' up to ~1e3 near the shapes' rounded edges) and
    // rounding ~1e-16 |y| / h stay below 1e-6 relative to the Jacobian's scale.
    const double h = 1e-6;
    int checked_active = 0;
    for (int id = 0; id < kNumTasks; ++id) {
      if (id == kTactile) continue;
      const TaskVariable& t = base[id];
      Eigen::MatrixXd J_fd(t.dim(), 14);
      Eigen::MatrixXd active(t.dim(), 14);
      for (int j = 0; j < 14; ++j) {
        Eigen::VectorXd qp = q, qm = q;
        qp[j] += h;
        qm[j] -= h;
        tasks.update(qp, f, table_z, none);
        const Eigen::VectorXd yp = tasks.tasks()[id].y;
        tasks.update(qm, f, table_z, none);
        const Eigen::VectorXd ym = tasks.tasks()[id].y;
        J_fd.col(j) = (yp - ym) / (2 * h);
        for (int r = 0; r < t.dim(); ++r) active(r, j) = (yp[r] == 0.0) == (ym[r] == 0.0) ? 1.0 : 0.0;
      }
      for (int r = 0; r < t.dim(); ++r) {
        if (active.row(r).minCoeff() == 0.0) continue;  // a hinge switches within +-h
        if (t.J.row(r).norm() > 0.0) ++checked_active;
        const double scale = 1.0 + t.J.row(r).cwiseAbs().maxCoeff();
        EXPECT_TRUE(matrices_near(t.J.row(r), J_fd.row(r), 1e-5 * scale))
            << "task " << t.name << " row " << r;
      }
    }
    EXPECT_GT(checked_active, 20);
  }

  std::unique_ptr<RobotModel> model_;
  int i_probe_ = 0;  // a size the compiler cannot see, so the probe allocation stays
};

}  // namespace

TEST_F(TasksTest, NamesAndSizesFollowTheTaskIds) {
  GraspTasks tasks(*model_);
  ASSERT_EQ(tasks.tasks().size(), static_cast<std::size_t>(kNumTasks));
  EXPECT_EQ(tasks.tasks()[kPalmPosition].name, "palm_position");
  EXPECT_EQ(tasks.tasks()[kTactile].name, "tactile");
  EXPECT_EQ(tasks.tasks()[kPalmPosition].dim(), 3);
  EXPECT_EQ(tasks.tasks()[kJointLimits].dim(), 14);
  EXPECT_EQ(tasks.tasks()[kPosture].dim(), 7);
  EXPECT_EQ(tasks.tasks()[kTactile].dim(), 6);
  for (const auto& t : tasks.tasks()) EXPECT_EQ(t.J.cols(), 14) << t.name;
}

TEST_F(TasksTest, JacobiansMatchCentralDifferencesWithASphere) {
  const Eigen::VectorXd q = home_q();
  // Ball just below the tips: alignments, tip values and the palm-face collision points all vary.
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.03, 0.01, -0.06);
  const gpis::SpherePotential ball(c, 0.045);
  TaskParameters params;
  params.object_margin = 0.9;   // every palm-face point inside the hinge
  params.finger_distance = 0.2;  // every finger pair inside the hinge
  check_jacobians(ball, q, frame_at(q, "palm_centre").z() - 0.1, params);
}

TEST_F(TasksTest, JacobiansMatchCentralDifferencesWithABoxAndNearJointLimits) {
  Eigen::VectorXd q = home_q();
  q[1] = -1.95 + 0.1;  // arm_2 inside its limit margin
  q[7] = 0.05;         // knuckle near 0
  q[8] = -1.5;         // finger_12 near its lower limit
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.02, -0.02, -0.05);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.5, Eigen::Vector3d(0.2, 0.3, 1.0).normalized()).toRotationMatrix();
  const gpis::BoxPotential box(c, Eigen::Vector3d(0.06, 0.06, 0.11), R);
  TaskParameters params;
  params.object_margin = 0.9;
  params.finger_distance = 0.2;
  check_jacobians(box, q, frame_at(q, "palm_centre").z() - 0.1, params);
}

TEST_F(TasksTest, JacobiansMatchCentralDifferencesWithAGpis) {
  Eigen::VectorXd q = home_q();
  q[9] = 0.9;  // finger_13 bent
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.0, 0.0, -0.07);
  const auto g = ball_gpis(c, 0.045, 60);
  TaskParameters params;
  params.object_margin = 0.9;
  params.finger_distance = 0.2;
  check_jacobians(*g, q, frame_at(q, "palm_centre").z() - 0.1, params);
}

TEST_F(TasksTest, HandAxisUpRowIsItsDefinitionAndMatchesCentralDifferences) {
  Eigen::VectorXd q = home_q();
  q[0] = 0.3;
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.05, -0.02, -0.06);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.1, 0.2, 1.0).normalized()).toRotationMatrix();
  const gpis::BoxPotential box(c, Eigen::Vector3d(0.06, 0.06, 0.11), R);
  const auto g = ball_gpis(c, 0.045, 60);
  const Eigen::VectorXd none;
  for (const gpis::Potential* f : {static_cast<const gpis::Potential*>(&box),
                                   static_cast<const gpis::Potential*>(g.get())}) {
    for (const double up : {0.7, 3.0}) {
      TaskParameters params;
      params.object_margin = 0.9;
      params.finger_distance = 0.2;
      params.hand_axis_up = up;
      GraspTasks tasks(*model_, GraspFrames{}, params);
      tasks.update(q, *f, -10.0, none);
      // y by its definition: <(n + up e_z) / |n + up e_z|, z_palm>
      const GraspState& s = tasks.state();
      const Eigen::Vector3d n = s.grad_f.row(GraspTasks::kPalm).normalized().transpose();
      const Eigen::Vector3d z = s.world_z.row(GraspTasks::kPalm).transpose();
      EXPECT_NEAR(tasks.tasks()[kHandAxis].y[0], (n + Eigen::Vector3d(0, 0, up)).normalized().dot(z),
                  1e-12)
          << "up " << up;
      EXPECT_GT(tasks.tasks()[kHandAxis].J.norm(), 1e-3);
      // Every task's Jacobian, the hand axis row included, against central differences.
      check_jacobians(*f, q, -10.0, params);
    }
  }
}

TEST_F(TasksTest, ThumbOppositionWeightsTheThumbNormalAndMatchesCentralDifferences) {
  Eigen::VectorXd q = home_q();
  q[7] = 0.4;   // knuckle between parallel and tripod
  q[12] = 0.7;  // thumb_2 flexed, so the thumb normal differs from the fingers'
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.02, 0.01, -0.05);
  const gpis::BoxPotential box(c, Eigen::Vector3d(0.06, 0.06, 0.11), Eigen::Matrix3d::Identity());
  const Eigen::VectorXd none;
  double y_plain = 0.0;
  for (const double w : {1.0, 0.5, 2.0}) {
    TaskParameters params;
    params.object_margin = 0.9;
    params.finger_distance = 0.2;
    params.thumb_opposition = w;
    GraspTasks tasks(*model_, GraspFrames{}, params);
    tasks.update(q, box, -10.0, none);
    // y by its definition: |z_tip1 + z_tip2 + w z_thumb|^2
    const GraspState& s = tasks.state();
    const Eigen::Vector3d sum = s.world_z.row(GraspTasks::kTip0).transpose() +
                                s.world_z.row(GraspTasks::kTip0 + 1).transpose() +
                                w * s.world_z.row(GraspTasks::kTip0 + 2).transpose();
    const double y = tasks.tasks()[kOpposition].y[0];
    EXPECT_NEAR(y, sum.squaredNorm(), 1e-12) << "w " << w;
    EXPECT_NEAR(tasks.opposition(), sum.norm(), 1e-12) << "w " << w;
    if (w == 1.0) {
      y_plain = y;
    } else {
      EXPECT_GT(std::abs(y - y_plain), 1e-3) << "w " << w;
    }
    check_jacobians(box, q, -10.0, params);
  }
  for (const double bad : {-0.5, std::nan(""), std::numeric_limits<double>::infinity()}) {
    TaskParameters params;
    params.thumb_opposition = bad;
    EXPECT_THROW(GraspTasks(*model_, GraspFrames{}, params), std::invalid_argument) << bad;
  }
}

TEST_F(TasksTest, TactileJacobianIsStiffnessTimesPadMotionAlongItsNormal) {
  const Eigen::VectorXd q = home_q();
  const gpis::SpherePotential ball(frame_at(q, "palm_centre"), 0.045);
  TaskParameters params;
  params.tactile_stiffness = 150.0;
  GraspTasks tasks(*model_, GraspFrames{}, params);
  Eigen::VectorXd pressure(6);
  pressure << 0.01, 0.0, 0.03, 0.0, 0.0, 0.5;
  tasks.update(q, ball, 0.0, pressure);
  const TaskVariable t = tasks.tasks()[kTactile];
  EXPECT_TRUE(matrices_near(t.y, pressure, 0.0));  // y is the measurement
  const char* pads[6] = {"finger_13_pad", "finger_23_pad", "thumb_3_pad",
                         "finger_12_pad", "finger_22_pad", "thumb_2_pad"};
  const double h = 1e-6;  // position is smooth: central differences good to ~1e-10 here
  for (int k = 0; k < 6; ++k) {
    RobotWorkspace ws = model_->make_workspace();
    model_->update(q, ws);
    const int fr = model_->frame_index(pads[k]);
    const Eigen::Vector3d z = model_->world_R_frame(ws, fr).col(2);
    Eigen::RowVectorXd J_fd(14);
    for (int j = 0; j < 14; ++j) {
      Eigen::VectorXd qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      model_->update(qp, ws);
      const Eigen::Vector3d pp = model_->world_p_frame(ws, fr);
      model_->update(qm, ws);
      const Eigen::Vector3d pm = model_->world_p_frame(ws, fr);
      J_fd[j] = 150.0 * z.dot(pp - pm) / (2 * h);
    }
    EXPECT_TRUE(matrices_near(t.J.row(k), J_fd, 1e-6)) << pads[k];
  }
}

TEST_F(TasksTest, OppositionIsTheNormOfTheSumOfTipNormals) {
  const Eigen::VectorXd q = home_q();
  const gpis::SpherePotential ball(frame_at(q, "palm_centre"), 0.045);
  GraspTasks tasks(*model_);
  tasks.update(q, ball, 0.0, Eigen::VectorXd());
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  RobotWorkspace ws = model_->make_workspace();
  model_->update(q, ws);
  for (const char* tip : {"finger_1_tip", "finger_2_tip", "thumb_tip"}) {
    c += model_->world_R_frame(ws, model_->frame_index(tip)).col(2);
  }
  EXPECT_NEAR(tasks.opposition(), c.norm(), 1e-12);
  EXPECT_NEAR(tasks.tasks()[kOpposition].y[0], c.squaredNorm(), 1e-12);
}

TEST_F(TasksTest, BadInputThrowsNamingIt) {
  GraspTasks tasks(*model_);
  const gpis::SpherePotential ball(Eigen::Vector3d(0.5, 0, 0.75), 0.045);
  Eigen::VectorXd q = home_q();
  EXPECT_THROW(tasks.update(q, ball, 0.7, Eigen::VectorXd::Zero(5)), std::invalid_argument);
  q[3] = std::nan("");
  EXPECT_THROW(tasks.update(q, ball, 0.7, Eigen::VectorXd()), std::invalid_argument);
  const gpis::ConstantPotential flat2d(2, 1.0);
  EXPECT_THROW(tasks.update(home_q(), flat2d, 0.7, Eigen::VectorXd()), std::invalid_argument);
  GraspFrames frames;
  frames.tips[0] = "no_such_frame";
  EXPECT_THROW(GraspTasks(*model_, frames), std::invalid_argument);
}

TEST_F(TasksTest, UpdateAllocatesNothing) {
  const Eigen::VectorXd q = home_q();
  const Eigen::Vector3d c = frame_at(q, "palm_centre") + Eigen::Vector3d(0.05, 0.0, -0.1);
  const gpis::SpherePotential ball(c, 0.045);
  const auto g = ball_gpis(c, 0.045, 100);
  const Eigen::VectorXd pressure = Eigen::VectorXd::Zero(6);
  for (const gpis::Potential* f : {static_cast<const gpis::Potential*>(&ball),
                                   static_cast<const gpis::Potential*>(g.get())}) {
    GraspTasks tasks(*model_);
    tasks.update(q, *f, 0.7, pressure);  // warm-up (the GPIS's per-thread buffers)
    const long before = allocation_count();
    for (int i = 0; i < 20; ++i) tasks.update(q, *f, 0.7, pressure);
    const long after = allocation_count();
    EXPECT_EQ(after - before, 0);
    // The counter does see Eigen's heap (which calls malloc, not operator new).
    const Eigen::VectorXd probe = Eigen::VectorXd::Ones(64 + i_probe_);
    EXPECT_GT(allocation_count(), after);
    EXPECT_GT(probe.sum(), 0.0);
  }
}

}  // namespace gpis_grasp::controller
