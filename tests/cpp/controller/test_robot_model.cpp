#include "controller/robot_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/treefksolverpos_recursive.hpp>
#include <random>
#include <string>

#include "allocation_counter.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::controller {
namespace {

using gpis_grasp::testing::allocation_count;
using gpis_grasp::testing::matrices_near;

const std::string kUrdf = gpis_grasp::testing::lwa3_sdh_urdf();

// KDL's JntArray and Jacobian hold Eigen objects allocated by the Debian library, which is built
// without -march=native (16-byte alignment); Eigen expressions on them in this -march=native
// translation unit would use 64-byte aligned loads and crash. Touch them through KDL's accessors.

/// rows [row0, row0 + rows) of a KDL Jacobian as an Eigen matrix.
Eigen::MatrixXd jacobian_rows(const KDL::Jacobian& jac, int row0, int rows) {
  Eigen::MatrixXd out(rows, jac.columns());
  for (int r = 0; r < rows; ++r) {
    for (unsigned c = 0; c < jac.columns(); ++c) out(r, c) = jac(row0 + r, c);
  }
  return out;
}

class RobotModelTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { model_ = new RobotModel(RobotModel::from_urdf_file(kUrdf)); }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
  }

  /// Uniform random q within the joint limits (fixed seed).
  Eigen::VectorXd random_q() {
    Eigen::VectorXd q(model_->num_joints());
    for (int i = 0; i < q.size(); ++i) {
      std::uniform_real_distribution<double> u(model_->lower_limits()[i], model_->upper_limits()[i]);
      q[i] = u(rng_);
    }
    return q;
  }

  /// KDL chain root -> frame and its joint positions for q.
  KDL::JntArray chain_positions(const KDL::Chain& chain, const Eigen::VectorXd& q) const {
    const Eigen::VectorXd q_tree = model_->tree_positions(q);
    KDL::JntArray q_chain(chain.getNrOfJoints());
    unsigned k = 0;
    for (const KDL::Segment& seg : chain.segments) {
      if (seg.getJoint().getType() == KDL::Joint::Fixed) continue;
      q_chain(k++) = q_tree[model_->tree_joint_index(seg.getJoint().getName())];
    }
    return q_chain;
  }

  /// J (rows, chain joints) -> actuated columns through the coupling matrix.
  Eigen::MatrixXd to_actuated(const KDL::Chain& chain, const Eigen::MatrixXd& J_chain) const {
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(J_chain.rows(), model_->num_joints());
    unsigned k = 0;
    for (const KDL::Segment& seg : chain.segments) {
      if (seg.getJoint().getType() == KDL::Joint::Fixed) continue;
      const int t = model_->tree_joint_index(seg.getJoint().getName());
      J += J_chain.col(k++) * model_->coupling().row(t);
    }
    return J;
  }

  static RobotModel* model_;
  std::mt19937 rng_{1058390};
};
RobotModel* RobotModelTest::model_ = nullptr;

const std::vector<std::string> kHotFrames = {"palm_centre",   "finger_13_pad", "finger_23_pad",
                                             "thumb_3_pad",   "finger_12_pad", "finger_22_pad",
                                             "thumb_2_pad"};

TEST_F(RobotModelTest, HasFourteenActuatedJointsInDocumentOrder) {
  const std::vector<std::string> expected = {"arm_1",     "arm_2",     "arm_3",     "arm_4",  "arm_5",
                                             "arm_6",     "arm_7",     "knuckle",   "finger_12",
                                             "finger_13", "finger_22", "finger_23", "thumb_2", "thumb_3"};
  EXPECT_EQ(model_->joint_names(), expected);
  EXPECT_EQ(model_->num_tree_joints(), 15);  // finger_21 mimics knuckle
  EXPECT_EQ(model_->coupling().rows(), 15);
  EXPECT_EQ(model_->coupling().cols(), 14);
  EXPECT_DOUBLE_EQ(model_->coupling()(model_->tree_joint_index("finger_21"), model_->joint_index("knuckle")),
                   1.0);
  EXPECT_DOUBLE_EQ(model_->upper_limits()[model_->joint_index("knuckle")], M_PI / 2);
  EXPECT_DOUBLE_EQ(model_->lower_limits()[model_->joint_index("arm_2")], -1.97);
  EXPECT_DOUBLE_EQ(model_->effort_limits()[0], 370.0);
}

TEST_F(RobotModelTest, StandsUprightAtZero) {
  RobotWorkspace ws = model_->make_workspace();
  model_->update(Eigen::VectorXd::Zero(14), ws);
  const Eigen::Vector3d flange = model_->world_p_frame(ws, model_->frame_index("arm_7_link"));
  // Pedestal 0.70, then 0.30 + 0.328 + 0.2765 + 0.237448 straight up.
  EXPECT_TRUE(matrices_near(flange, Eigen::Vector3d(0, 0, 0.70 + 1.141948), 1e-4));
  const Eigen::Matrix3d& world_R_palm = model_->world_R_frame(ws, model_->frame_index("palm_centre"));
  EXPECT_TRUE(matrices_near(world_R_palm.col(2), Eigen::Vector3d::UnitZ(), 1e-4));
}

TEST_F(RobotModelTest, ForwardKinematicsMatchesKdlChainSolver) {
  RobotWorkspace ws = model_->make_workspace();
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = random_q();
    model_->update(q, ws);
    for (const std::string& frame : model_->frame_names()) {
      KDL::Chain chain;
      ASSERT_TRUE(model_->tree().getChain("world", frame, chain)) << frame;
      KDL::ChainFkSolverPos_recursive fk(chain);
      KDL::Frame world_T;
      ASSERT_GE(fk.JntToCart(chain_positions(chain, q), world_T), 0);
      Eigen::Matrix4d expected = Eigen::Matrix4d::Identity();
      for (int r = 0; r < 3; ++r) {
        expected(r, 3) = world_T.p[r];
        for (int c = 0; c < 3; ++c) expected(r, c) = world_T.M(r, c);
      }
      // Both are products of the same ~20 transforms: agreement to rounding.
      EXPECT_TRUE(matrices_near(model_->world_T_frame(ws, model_->frame_index(frame)).matrix(), expected,
                                1e-12))
          << frame;
    }
  }
}

TEST_F(RobotModelTest, ForwardKinematicsMatchesKdlTreeSolver) {
  RobotWorkspace ws = model_->make_workspace();
  KDL::TreeFkSolverPos_recursive fk(model_->tree());
  const Eigen::VectorXd q = random_q();
  model_->update(q, ws);
  const Eigen::VectorXd q_tree = model_->tree_positions(q);
  KDL::JntArray q_kdl(q_tree.size());
  for (int i = 0; i < q_tree.size(); ++i) q_kdl(i) = q_tree[i];
  for (const std::string& frame : kHotFrames) {
    KDL::Frame world_T;
    ASSERT_GE(fk.JntToCart(q_kdl, world_T, frame), 0);
    const Eigen::Vector3d expected(world_T.p.x(), world_T.p.y(), world_T.p.z());
    EXPECT_TRUE(matrices_near(model_->world_p_frame(ws, model_->frame_index(frame)), expected, 1e-12));
  }
}

TEST_F(RobotModelTest, PointJacobianMatchesKdlChainJacobian) {
  RobotWorkspace ws = model_->make_workspace();
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, 14);
  const Eigen::Vector3d frame_p(0.01, -0.02, 0.03);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = random_q();
    model_->update(q, ws);
    for (const std::string& frame : kHotFrames) {
      KDL::Chain chain;
      ASSERT_TRUE(model_->tree().getChain("world", frame, chain));
      KDL::ChainJntToJacSolver jac_solver(chain);
      KDL::Jacobian jac(chain.getNrOfJoints());
      ASSERT_GE(jac_solver.JntToJac(chain_positions(chain, q), jac), 0);
      const int f = model_->frame_index(frame);
      const Eigen::Vector3d offset = model_->world_R_frame(ws, f) * frame_p;
      jac.changeRefPoint(KDL::Vector(offset.x(), offset.y(), offset.z()));
      const Eigen::MatrixXd expected = to_actuated(chain, jacobian_rows(jac, 0, 3));
      model_->point_jacobian(ws, f, frame_p, J);
      EXPECT_TRUE(matrices_near(J, expected, 1e-12)) << frame;
      // The direction Jacobian is J_omega x d column by column.
      Eigen::Matrix<double, 3, Eigen::Dynamic> J_d(3, 14);
      model_->axis_jacobian(ws, f, Eigen::Vector3d::UnitZ(), J_d);
      const Eigen::MatrixXd J_omega = to_actuated(chain, jacobian_rows(jac, 3, 3));
      const Eigen::Vector3d d = model_->world_R_frame(ws, f).col(2);
      Eigen::MatrixXd expected_d(3, 14);
      for (int j = 0; j < 14; ++j) expected_d.col(j) = Eigen::Vector3d(J_omega.col(j)).cross(d);
      EXPECT_TRUE(matrices_near(J_d, expected_d, 1e-12)) << frame;
    }
  }
}

TEST_F(RobotModelTest, JacobiansMatchCentralDifferences) {
  RobotWorkspace ws = model_->make_workspace();
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_p(3, 14), J_d(3, 14);
  const Eigen::Vector3d frame_p(0.0, 0.0, 0.02), frame_d(0.6, 0.0, 0.8);
  const double h = 1e-6;
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd q = random_q();
    for (const std::string& frame : kHotFrames) {
      const int f = model_->frame_index(frame);
      model_->update(q, ws);
      model_->point_jacobian(ws, f, frame_p, J_p);
      model_->axis_jacobian(ws, f, frame_d, J_d);
      Eigen::MatrixXd fd_p(3, 14), fd_d(3, 14);
      for (int j = 0; j < 14; ++j) {
        Eigen::VectorXd qp = q, qm = q;
        qp[j] += h;
        qm[j] -= h;
        model_->update(qp, ws);
        const Eigen::Vector3d pp = model_->world_R_frame(ws, f) * frame_p + model_->world_p_frame(ws, f);
        const Eigen::Vector3d dp = model_->world_R_frame(ws, f) * frame_d;
        model_->update(qm, ws);
        const Eigen::Vector3d pm = model_->world_R_frame(ws, f) * frame_p + model_->world_p_frame(ws, f);
        const Eigen::Vector3d dm = model_->world_R_frame(ws, f) * frame_d;
        fd_p.col(j) = (pp - pm) / (2 * h);
        fd_d.col(j) = (dp - dm) / (2 * h);
      }
      // Truncation h^2/6 |p'''| ~ 1e-13 (lengths ~1 m); rounding eps |p| / h ~ 2e-10: 1e-8 covers both.
      EXPECT_TRUE(matrices_near(J_p, fd_p, 1e-8)) << frame;
      EXPECT_TRUE(matrices_near(J_d, fd_d, 1e-8)) << frame;
    }
  }
}

TEST_F(RobotModelTest, KnuckleDrivesBothFingerBasesMirrored) {
  RobotWorkspace ws = model_->make_workspace();
  Eigen::VectorXd q = random_q();
  const double a = 0.7;
  q[model_->joint_index("knuckle")] = a;
  model_->update(q, ws);
  const Eigen::Matrix3d world_R_palm = model_->world_R_frame(ws, model_->frame_index("palm_link"));
  const Eigen::Matrix3d palm_R_f1 =
      world_R_palm.transpose() * model_->world_R_frame(ws, model_->frame_index("finger_11_link"));
  const Eigen::Matrix3d palm_R_f2 =
      world_R_palm.transpose() * model_->world_R_frame(ws, model_->frame_index("finger_21_link"));
  EXPECT_TRUE(matrices_near(palm_R_f1, Eigen::AngleAxisd(M_PI + a, Eigen::Vector3d::UnitZ()).matrix(), 1e-12));
  EXPECT_TRUE(matrices_near(palm_R_f2, Eigen::AngleAxisd(M_PI - a, Eigen::Vector3d::UnitZ()).matrix(), 1e-12));
  EXPECT_DOUBLE_EQ(ws.q_tree[model_->tree_joint_index("finger_21")], a);
}

TEST_F(RobotModelTest, HandGeometryMatchesTheDriverConstants) {
  RobotWorkspace ws = model_->make_workspace();
  model_->update(random_q(), ws);
  auto p = [&](const char* frame) { return model_->world_p_frame(ws, model_->frame_index(frame)); };
  EXPECT_NEAR((p("finger_11_link") - p("finger_21_link")).norm(), 0.066, 1e-4);
  EXPECT_NEAR((p("finger_11_link") - p("thumb_1_link")).norm(), 0.066, 1e-4);
  EXPECT_NEAR((p("finger_21_link") - p("thumb_1_link")).norm(), 0.066, 1e-4);
  for (const char* finger : {"finger_1", "finger_2", "thumb"}) {
    const std::string f(finger);
    const std::string prox = f == "thumb" ? "thumb_2_link" : f + "2_link";
    const std::string dist = f == "thumb" ? "thumb_3_link" : f + "3_link";
    EXPECT_NEAR((p(dist.c_str()) - p(prox.c_str())).norm(), 0.0865, 1e-12) << f;
    EXPECT_NEAR((p((f + "_end").c_str()) - p(dist.c_str())).norm(), 0.0685, 1e-12) << f;
  }
}

TEST_F(RobotModelTest, HotPathAllocatesNothing) {
  RobotWorkspace ws = model_->make_workspace();
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, 14);
  std::vector<int> frames = model_->frame_indices(kHotFrames);
  const Eigen::VectorXd q = random_q();
  const long before = allocation_count();
  double sink = 0.0;
  for (int rep = 0; rep < 10; ++rep) {
    model_->update(q, ws);
    for (int f : frames) {
      sink += model_->world_T_frame(ws, f).translation().x();
      model_->point_jacobian(ws, f, Eigen::Vector3d::Zero(), J);
      model_->axis_jacobian(ws, f, Eigen::Vector3d::UnitZ(), J);
      sink += J(0, 0);
    }
  }
  EXPECT_EQ(allocation_count() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(RobotModelErrors, MissingFileThrowsFileNotFound) {
  EXPECT_THROW(RobotModel::from_urdf_file("/nonexistent/robot.urdf"), FileNotFound);
}

TEST(RobotModelErrors, MalformedUrdfThrowsInvalidArgument) {
  EXPECT_THROW(RobotModel::from_urdf_string("<robot name='x'><link name='a'>"), std::invalid_argument);
  EXPECT_THROW(RobotModel::from_urdf_string("not xml at all"), std::invalid_argument);
  EXPECT_THROW(RobotModel::from_urdf_string(""), std::invalid_argument);
}

TEST_F(RobotModelTest, BadQueriesThrowWithTheName) {
  RobotWorkspace ws = model_->make_workspace();
  try {
    model_->frame_index("no_such_frame");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_frame"), std::string::npos);
  }
  EXPECT_THROW(model_->joint_index("no_such_joint"), std::invalid_argument);
  try {
    model_->joint_index("finger_21");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("mimic"), std::string::npos);
  }
  try {
    model_->update(Eigen::VectorXd::Zero(13), ws);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("13"), std::string::npos);
  }
  Eigen::VectorXd q = Eigen::VectorXd::Zero(14);
  q[3] = std::nan("");
  EXPECT_THROW(model_->update(q, ws), std::invalid_argument);
  const RowMatrixXd qs = RowMatrixXd::Zero(2, 14);
  const Points two_points = Points::Zero(2, 3);
  Points out;
  EXPECT_THROW(model_->point_positions(qs, {0, 1, 2}, two_points, &out, nullptr), std::invalid_argument);
}

}  // namespace
}  // namespace gpis_grasp::controller
