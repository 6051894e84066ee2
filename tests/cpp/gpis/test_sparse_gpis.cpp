// The GPIS of local experts against the exact GPIS, finite differences, the prior far away, and
// the Potential interface (allocation-free after warm-up).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>

#include "allocation_counter.hpp"
#include "gpis/gpis.hpp"
#include "gpis/shapes.hpp"
#include "gpis/sparse_gpis.hpp"
#include "test_helpers.hpp"

using namespace gpis_grasp::gpis;
using gpis_grasp::RowMatrixXd;
using gpis_grasp::testing::allocation_count;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

namespace {

struct Data {
  RowMatrixXd points, normals, gnoise;
  Eigen::VectorXd values, vnoise;
};

// n random points on a sphere of the given radius with outward normals.
Data sphere_data(std::mt19937_64& gen, int n, double radius) {
  Data d;
  RowMatrixXd p = uniform(gen, n, 3, -1, 1);
  for (int i = 0; i < n; ++i) p.row(i).normalize();
  d.normals = p;
  d.points = radius * p;
  d.values = Eigen::VectorXd::Zero(n);
  d.vnoise = Eigen::VectorXd::Constant(n, 1e-6);
  d.gnoise = RowMatrixXd::Constant(n, 3, 1e-3);
  return d;
}

template <class G>
void add_all(G& gp, const Data& d, Eigen::Index begin, Eigen::Index count) {
  gp.add(d.points.middleRows(begin, count), RowMatrixXd(d.normals.middleRows(begin, count)),
         Eigen::VectorXd(d.values.segment(begin, count)), d.vnoise.segment(begin, count),
         d.gnoise.middleRows(begin, count), std::nullopt);
}

SparseGrid grid(double h, double margin, double origin = 0.013) {
  SparseGrid g;
  g.cell_size = h;
  g.margin = margin;
  g.origin = Eigen::Vector3d::Constant(origin);
  return g;
}

// Queries on the sphere and 10 % of its radius in and out.
RowMatrixXd queries(std::mt19937_64& gen, int n, double radius) {
  RowMatrixXd q = uniform(gen, n, 3, -1, 1);
  for (int i = 0; i < n; ++i) q.row(i) *= radius * (0.9 + 0.2 * (i % 3) / 2.0) / q.row(i).norm();
  return q;
}

}  // namespace

TEST(SparseGpis, OneCellIsTheExactGp) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 60, 0.3);
  const Matern52 k(0.2, 0.01);
  Gpis exact(k, 1.0);
  add_all(exact, d, 0, 60);
  // Cell [-1, 1]^3 holds every point: the sparse GP is the exact one where that cell's weight is
  // 1 (within 0.5 of its centre; its neighbours hold the points too, with weight 0 there).
  SparseGpis sparse(k, 1.0, nullptr, grid(2.0, 0.5, -1.0));
  add_all(sparse, d, 0, 60);
  EXPECT_EQ(sparse.max_cell_observations(), 60);
  EXPECT_DOUBLE_EQ(sparse.coarse_cell_size(), 0.0);
  const RowMatrixXd q = queries(gen, 20, 0.3);
  const Prediction a = exact.predict(q, true, true, true);
  const Prediction b = sparse.predict(q, true, true, true);
  EXPECT_TRUE(matrices_near(b.mean, a.mean, 1e-10));
  EXPECT_TRUE(matrices_near(b.gradient, a.gradient, 1e-9));
  EXPECT_TRUE(matrices_near(b.hessian, a.hessian, 1e-7));
  EXPECT_TRUE(matrices_near(b.variance, a.variance, 1e-12));
}

TEST(SparseGpis, ManyCellsStayCloseToTheExactGp) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 400, 0.3);
  const Matern52 k(0.15, 0.01);
  Gpis exact(k, 1.0);
  add_all(exact, d, 0, 400);
  SparseGpis sparse(k, 1.0, nullptr, grid(0.25, 0.5));
  add_all(sparse, d, 0, 400);
  ASSERT_GT(sparse.num_cells(), 20);
  // On the surface the blend is within 1e-4 (in units of the 0.6 diameter, 2e-4) of the exact
  // mean; its variance is not below the exact one.
  RowMatrixXd q = uniform(gen, 200, 3, -1, 1);
  for (int i = 0; i < q.rows(); ++i) q.row(i) *= 0.3 / q.row(i).norm();
  const Prediction a = exact.predict(q, true, false, true);
  const Prediction b = sparse.predict(q, true, false, true);
  EXPECT_LT((b.mean - a.mean).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((b.gradient - a.gradient).cwiseAbs().maxCoeff(), 1e-2);
  EXPECT_TRUE((b.variance.array() >= a.variance.array() - 1e-12).all());
  EXPECT_LT((b.variance - a.variance).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(SparseGpis, GradientAndHessianMatchCentralDifferences) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 300, 0.3);
  // Fine cells of 0.05 under a length scale of 0.2: the coarse level joins, so the blend of both
  // levels and of their weights is differentiated.
  const Matern52 k(0.2, 0.01);
  SparseGpis sparse(k, 1.0, nullptr, grid(0.05, 0.0));
  add_all(sparse, d, 0, 300);
  ASSERT_GT(sparse.coarse_cell_size(), 0.0);
  ASSERT_GT(sparse.num_coarse_cells(), 0);
  RowMatrixXd q = queries(gen, 30, 0.3);
  // Points within the blending zones of cell faces, where the weights' derivatives are largest.
  q.row(0) << 0.013 + 0.05 * 5, 0.1, 0.2;
  q.row(1) << 0.013 + 0.05 * 4 + 0.01, 0.013 - 0.05 * 2 - 0.005, 0.18;
  const Prediction p = sparse.predict(q, true, true, false);
  // The weights change over 2 overlap h = 0.025, where the blend of two experts (or of a fine one
  // and the coarse level) has third derivatives up to ~1e5: central differences with step 1e-6
  // err by ~e^2 f''' / 6 ~ 2e-8 in the gradient and ~1e-5 in the Hessian (measured: the error
  // falls 100-fold per 10-fold smaller step); rounding of f ~ 1 adds 1e-16 / 1e-6.
  const double e = 1e-6;
  for (int i = 0; i < q.rows(); ++i) {
    for (int a = 0; a < 3; ++a) {
      RowMatrixXd qp = q.row(i), qm = q.row(i);
      qp(0, a) += e;
      qm(0, a) -= e;
      const Prediction pp = sparse.predict(qp, true, false, false);
      const Prediction pm = sparse.predict(qm, true, false, false);
      EXPECT_NEAR((pp.mean(0) - pm.mean(0)) / (2 * e), p.gradient(i, a), 1e-6) << "query " << i;
      for (int b = 0; b < 3; ++b) {
        EXPECT_NEAR((pp.gradient(0, b) - pm.gradient(0, b)) / (2 * e), p.hessian(i, 3 * a + b),
                    2e-4 * (1.0 + std::abs(p.hessian(i, 3 * a + b))))
            << "query " << i;
      }
    }
  }
}

TEST(SparseGpis, IncrementalAddsEqualOneAdd) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 240, 0.3);
  const Matern52 k(0.2, 0.01);
  SparseGpis once(k, 1.0, nullptr, grid(0.06, 0.25));
  add_all(once, d, 0, 240);
  SparseGpis steps(k, 1.0, nullptr, grid(0.06, 0.25));
  add_all(steps, d, 0, 200);
  for (int i = 200; i < 240; ++i) add_all(steps, d, i, 1);  // touches, one at a time
  ASSERT_GT(once.coarse_cell_size(), 0.0);
  EXPECT_EQ(steps.num_cells(), once.num_cells());
  EXPECT_EQ(steps.num_coarse_cells(), once.num_coarse_cells());
  const RowMatrixXd q = queries(gen, 50, 0.3);
  const Prediction a = once.predict(q, true, true, true);
  const Prediction b = steps.predict(q, true, true, true);
  // The Cholesky update and the refit differ by rounding only.
  EXPECT_TRUE(matrices_near(b.mean, a.mean, 1e-9));
  EXPECT_TRUE(matrices_near(b.gradient, a.gradient, 1e-7));
  EXPECT_TRUE(matrices_near(b.hessian, a.hessian, 1e-5));
  EXPECT_TRUE(matrices_near(b.variance, a.variance, 1e-11));
}

TEST(SparseGpis, FarFromTheDataIsThePriorMean) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 100, 0.3);
  auto prior = std::make_shared<SpherePotential>(Eigen::Vector3d(0.01, 0.0, 0.0), 0.28, 0.1);
  SparseGpis sparse(Matern52(0.2, 0.01), 0.0, prior, grid(0.1, 0.25));
  add_all(sparse, d, 0, 100);
  RowMatrixXd far(3, 3);
  far << 2.0, 0.0, 0.0, 0.0, -1.5, 0.7, 1e6, 1e6, 1e6;
  const Prediction p = sparse.predict(far, true, true, true);
  const PotentialValues m = prior->evaluate(far, true, true);
  EXPECT_TRUE(matrices_near(p.mean, m.value, 0.0));
  EXPECT_TRUE(matrices_near(p.gradient, m.gradient, 0.0));
  EXPECT_TRUE(matrices_near(p.hessian, m.hessian, 0.0));
  EXPECT_TRUE(matrices_near(p.variance, Eigen::VectorXd::Constant(3, 0.01), 0.0));
}

TEST(SparseGpis, PotentialInterfaceAllocatesNothingAfterWarmUp) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 300, 0.3);
  auto sparse = std::make_shared<SparseGpis>(Matern52(0.2, 0.01), 1.0, nullptr, grid(0.05, 0.0));
  add_all(*sparse, d, 0, 300);
  const Potential& f = *sparse;
  const RowMatrixXd q = queries(gen, 4, 0.3);
  const Prediction p = sparse->predict(q, true, true, false);
  double value[4], gradient[12], hessian[36];
  f.evaluate_into(q.data(), 4, value, gradient, hessian);  // warm-up: the thread's scratch
  const long before = allocation_count();
  for (int rep = 0; rep < 10; ++rep) {
    for (int i = 0; i < 4; ++i) {
      f.evaluate_into(q.data() + 3 * i, 1, value + i, gradient + 3 * i, hessian + 9 * i);
    }
  }
  EXPECT_EQ(allocation_count() - before, 0);
  EXPECT_TRUE(matrices_near(Eigen::Map<Eigen::VectorXd>(value, 4), p.mean, 0.0));
  EXPECT_TRUE(matrices_near(Eigen::Map<RowMatrixXd>(gradient, 4, 3), p.gradient, 0.0));
  EXPECT_TRUE(matrices_near(Eigen::Map<RowMatrixXd>(hessian, 4, 9), p.hessian, 0.0));
}

TEST(SparseGpis, BadInputThrowsAndKeepsTheState) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 50, 0.3);
  SparseGpis sparse(Matern52(0.2, 0.01), 1.0, nullptr, grid(0.1, 0.25));
  add_all(sparse, d, 0, 40);
  const Eigen::Index cells = sparse.num_cells();
  d.points(43, 1) = std::nan("");
  try {
    add_all(sparse, d, 40, 10);
    FAIL() << "NaN accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("points row 3"), std::string::npos) << e.what();
  }
  EXPECT_EQ(sparse.num_observations(), 40);
  EXPECT_EQ(sparse.num_cells(), cells);
  SparseGrid bad;
  bad.overlap = 0.6;
  EXPECT_THROW(SparseGpis(Matern52(0.2), 1.0, nullptr, bad), std::invalid_argument);
  bad.overlap = 0.25;
  bad.cell_size = -1.0;
  EXPECT_THROW(SparseGpis(Matern52(0.2), 1.0, nullptr, bad), std::invalid_argument);
}
