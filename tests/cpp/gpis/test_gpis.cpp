// The GPIS posterior against a dense reference solve, finite differences, and known shapes.
#include <gtest/gtest.h>
#include <sys/mman.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "gpis/gpis.hpp"
#include "test_helpers.hpp"

using namespace gpis_grasp::gpis;
using Eigen::Index;
using gpis_grasp::RowMatrixXd;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

namespace {

struct Data {
  RowMatrixXd points, normals, gnoise;
  Eigen::VectorXd values, vnoise;
};

// Random points on a sphere of radius 0.3 with outward normals; the first `with_normals` carry one.
Data sphere_data(std::mt19937_64& gen, int n, int dim = 3, double radius = 0.3) {
  Data d;
  RowMatrixXd p = uniform(gen, n, dim, -1, 1);
  for (int i = 0; i < n; ++i) p.row(i).normalize();
  d.normals = p;
  d.points = radius * p;
  d.values = Eigen::VectorXd::Zero(n);
  d.vnoise = Eigen::VectorXd::Constant(n, 1e-4);
  d.gnoise = RowMatrixXd::Constant(n, dim, 1e-2);
  return d;
}

// Dense reference: build the joint covariance of all unknowns with covariance_block, add noise,
// and solve with LDLT; mean and variance at queries.
struct Dense {
  Eigen::MatrixXd K;
  Eigen::VectorXd y;
  std::vector<int> off;
  const Data& data;
  Kernel kernel;
  std::vector<bool> has;

  Dense(const Data& dd, const Kernel& k, const std::vector<bool>& has_normal, double bias)
      : data(dd), kernel(k), has(has_normal) {
    const int n = static_cast<int>(dd.points.rows()), dim = static_cast<int>(dd.points.cols());
    off.push_back(0);
    for (int i = 0; i < n; ++i) off.push_back(off.back() + 1 + (has[i] ? dim : 0));
    K.setZero(off.back(), off.back());
    y.setZero(off.back());
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        Eigen::VectorXd d = (dd.points.row(i) - dd.points.row(j)).transpose();
        Eigen::Matrix4d B;
        covariance_block(k.radial(d.squaredNorm()), d.data(), dim, has[i], has[j], B.data(), 4);
        const int ni = off[i + 1] - off[i], nj = off[j + 1] - off[j];
        K.block(off[i], off[j], ni, nj) = B.topLeftCorner(ni, nj);
      }
      K(off[i], off[i]) += dd.vnoise(i);
      y(off[i]) = dd.values(i) - bias;
      if (has[i]) {
        for (int b = 0; b < dim; ++b) {
          K(off[i] + 1 + b, off[i] + 1 + b) += dd.gnoise(i, b);
          y(off[i] + 1 + b) = dd.normals(i, b);
        }
      }
    }
  }

  Eigen::VectorXd kstar(const Eigen::VectorXd& q) const {
    const int n = static_cast<int>(data.points.rows()), dim = static_cast<int>(q.size());
    Eigen::VectorXd ks(off.back());
    for (int j = 0; j < n; ++j) {
      Eigen::VectorXd d = q - data.points.row(j).transpose();
      const Radial g = kernel.radial(d.squaredNorm());
      ks(off[j]) = g.g0;
      if (has[j])
        for (int b = 0; b < dim; ++b) ks(off[j] + 1 + b) = -g.g1 * d(b);
    }
    return ks;
  }
  double mean(const Eigen::VectorXd& q, double bias) const {
    return bias + kstar(q).dot(K.ldlt().solve(y));
  }
  double variance(const Eigen::VectorXd& q) const {
    const Eigen::VectorXd ks = kstar(q);
    return kernel.variance() - ks.dot(K.ldlt().solve(ks));
  }
};

Gpis fitted(const Data& d, const Kernel& k, bool normals = true, double bias = 1.0) {
  Gpis gp(k, bias);
  gp.add(d.points, normals ? std::optional<RowMatrixXd>(d.normals) : std::nullopt, d.values,
         d.vnoise, d.gnoise, std::nullopt);
  return gp;
}

std::vector<Kernel> kernels() {
  return {SquaredExponential(0.25, 1.0), ThinPlate(1.5, 1.0), Matern52(0.3, 1.0)};
}

}  // namespace

TEST(Gpis, PredictionEqualsDenseReferenceSolve) {
  auto gen = seeded_rng();
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 15);
    Gpis gp = fitted(d, k);
    Dense ref(d, k, std::vector<bool>(15, true), 1.0);
    const RowMatrixXd q = uniform(gen, 7, 3, -0.5, 0.5);
    const Prediction p = gp.predict(q, true, false, true);
    for (int i = 0; i < 7; ++i) {
      const Eigen::VectorXd qi = q.row(i).transpose();
      EXPECT_NEAR(p.mean(i), ref.mean(qi, 1.0), 1e-9) << k.name();
      EXPECT_NEAR(p.variance(i), std::max(0.0, ref.variance(qi)), 1e-9) << k.name();
    }
  }
}

TEST(Gpis, MixedValueAndGradientObservationsMatchDenseReference) {
  auto gen = seeded_rng();
  const Kernel k = SquaredExponential(0.25);
  Data d = sphere_data(gen, 10);
  Gpis gp(k, 1.0);
  gp.add(d.points.topRows(6), RowMatrixXd(d.normals.topRows(6)), Eigen::VectorXd(d.values.head(6)),
         Eigen::VectorXd(d.vnoise.head(6)), RowMatrixXd(d.gnoise.topRows(6)), std::nullopt);
  gp.add(d.points.bottomRows(4), std::nullopt, Eigen::VectorXd(d.values.tail(4)),
         Eigen::VectorXd(d.vnoise.tail(4)), RowMatrixXd(d.gnoise.bottomRows(4)), std::nullopt);
  std::vector<bool> has(10, true);
  for (int i = 6; i < 10; ++i) has[i] = false;
  Dense ref(d, k, has, 1.0);
  const RowMatrixXd q = uniform(gen, 5, 3, -0.5, 0.5);
  const Prediction p = gp.predict(q, false, false, true);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(p.mean(i), ref.mean(q.row(i).transpose(), 1.0), 1e-9);
    EXPECT_NEAR(p.variance(i), std::max(0.0, ref.variance(q.row(i).transpose())), 1e-9);
  }
}

TEST(Gpis, GradientAndHessianMatchCentralDifferences) {
  auto gen = seeded_rng();
  // h = 1e-5 on a mean of size O(1) with curvature up to ~1/l^2 = 16: error ~1e-8.
  const double h = 1e-5;
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 20);
    Gpis gp = fitted(d, k);
    const RowMatrixXd q = uniform(gen, 6, 3, -0.5, 0.5);
    const Prediction p = gp.predict(q, true, true, false);
    for (int i = 0; i < 6; ++i) {
      RowMatrixXd qp(6, 3), qm(6, 3);
      for (int a = 0; a < 3; ++a) {
        qp.row(a) = q.row(i);
        qm.row(a) = q.row(i);
        qp(a, a) += h;
        qm(a, a) -= h;
      }
      const Prediction pp = gp.predict(qp.topRows(3), true, false, false);
      const Prediction pm = gp.predict(qm.topRows(3), true, false, false);
      Eigen::Vector3d fd_grad;
      Eigen::Matrix3d fd_hess;
      for (int a = 0; a < 3; ++a) {
        fd_grad(a) = (pp.mean(a) - pm.mean(a)) / (2 * h);
        fd_hess.row(a) = (pp.gradient.row(a) - pm.gradient.row(a)) / (2 * h);
      }
      EXPECT_TRUE(matrices_near(p.gradient.row(i).transpose(), fd_grad, 1e-7)) << k.name();
      Eigen::Matrix3d H =
          Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(p.hessian.row(i).data());
      EXPECT_TRUE(matrices_near(H, fd_hess, 1e-6)) << k.name();
    }
  }
}

TEST(Gpis, IncrementalAddEqualsRefit) {
  auto gen = seeded_rng();
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 60);
    Gpis once = fitted(d, k);
    Gpis inc(k, 1.0);
    int start = 0;
    for (int len : {20, 1, 7, 30, 2}) {
      inc.add(d.points.middleRows(start, len), RowMatrixXd(d.normals.middleRows(start, len)),
              Eigen::VectorXd(d.values.segment(start, len)),
              Eigen::VectorXd(d.vnoise.segment(start, len)),
              RowMatrixXd(d.gnoise.middleRows(start, len)), std::nullopt);
      start += len;
    }
    ASSERT_EQ(inc.num_observations(), 60);
    EXPECT_TRUE(matrices_near(inc.alpha(), once.alpha(), 1e-9, 1e-9)) << k.name();
    EXPECT_TRUE(matrices_near(inc.cholesky_factor(), once.cholesky_factor(), 1e-9, 1e-9));
    EXPECT_NEAR(inc.log_marginal_likelihood(), once.log_marginal_likelihood(),
                1e-9 * std::abs(once.log_marginal_likelihood()));
  }
}

TEST(Gpis, PapersOneDimensionalSegment) {
  // Paper Fig. 2: object [2, 3], bias 1; both ends observed with normals -1 and +1.
  Gpis gp(SquaredExponential(0.5), 1.0);
  RowMatrixXd pts(2, 1), nrm(2, 1);
  pts << 2.0, 3.0;
  nrm << -1.0, 1.0;
  gp.add(pts, nrm, Eigen::VectorXd::Zero(2), Eigen::VectorXd::Constant(2, 1e-8),
         RowMatrixXd::Constant(2, 1, 1e-8), std::nullopt);
  RowMatrixXd q(5, 1);
  q << 2.0, 3.0, 2.5, 1.0, 4.0;
  const Prediction p = gp.predict(q, true, false, true);
  EXPECT_NEAR(p.mean(0), 0.0, 1e-6);
  EXPECT_NEAR(p.mean(1), 0.0, 1e-6);
  EXPECT_LT(p.mean(2), 0.0);
  EXPECT_GT(p.mean(3), 0.0);
  EXPECT_GT(p.mean(4), 0.0);
  EXPECT_NEAR(p.gradient(0, 0), -1.0, 1e-6);
  EXPECT_NEAR(p.gradient(1, 0), 1.0, 1e-6);
  EXPECT_LT(p.variance(0), 1e-6);
  EXPECT_GT(p.variance(3), p.variance(0));
}

TEST(Gpis, SphereReconstructionHasZeroMeanAndNormalGradientOnTheSurface) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 200);
  Gpis gp = fitted(d, SquaredExponential(0.3));
  Data test = sphere_data(gen, 50);
  const Prediction p = gp.predict(test.points, true, false, false);
  for (int i = 0; i < 50; ++i) {
    EXPECT_NEAR(p.mean(i), 0.0, 0.02);
    const Eigen::Vector3d g = p.gradient.row(i).transpose();
    EXPECT_GT(g.normalized().dot(test.normals.row(i).transpose()), 0.98);
  }
  RowMatrixXd inside(1, 3), outside(1, 3);
  inside << 0.0, 0.05, 0.0;
  outside << 0.0, 0.6, 0.0;
  EXPECT_LT(gp.predict(inside, false, false, false).mean(0), 0.0);
  EXPECT_GT(gp.predict(outside, false, false, false).mean(0), 0.0);
}

TEST(Gpis, QueryAtATrainingPointAndVeryCloseToIt) {
  auto gen = seeded_rng();
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 10);
    Gpis gp = fitted(d, k);
    RowMatrixXd q(2, 3);
    q.row(0) = d.points.row(3);
    q.row(1) = d.points.row(3) + Eigen::RowVector3d(1e-8, 0, 0);
    const Prediction p = gp.predict(q, true, true, true);
    EXPECT_TRUE(p.mean.allFinite() && p.gradient.allFinite() && p.hessian.allFinite());
    EXPECT_NEAR(p.mean(0), p.mean(1), 1e-6) << k.name();
    EXPECT_TRUE(matrices_near(p.gradient.row(0), p.gradient.row(1), 1e-5)) << k.name();
  }
}

TEST(Gpis, DuplicatePointsWithZeroNoiseGetJitterNotNaN) {
  Gpis gp(SquaredExponential(0.2), 1.0);
  RowMatrixXd pts(3, 2);
  pts << 0.1, 0.0, 0.1, 0.0, -0.1, 0.0;
  gp.add(pts, std::nullopt, Eigen::Vector3d(0.0, 0.5, 0.0), Eigen::VectorXd::Zero(3),
         RowMatrixXd::Zero(3, 2), std::nullopt);
  EXPECT_GT(gp.jitter(), 0.0);
  EXPECT_LE(gp.jitter(), 1e-4);
  const std::vector<std::string> warnings = gp.take_warnings();
  // The jitter, then the two values at (0.1, 0) that contradict each other.
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_NE(warnings[1].find("2 observations at (0.1, 0) have values from 0 to 0.5"),
            std::string::npos)
      << warnings[1];
  // The jitter printed as a number a reader can use (it is 1e-10 here, far below 1e-6).
  char jitter[32];
  std::snprintf(jitter, sizeof jitter, "%.3g", gp.jitter());
  EXPECT_NE(warnings[0].find(std::string("jitter ") + jitter + " x prior variance"),
            std::string::npos)
      << warnings[0];
  EXPECT_EQ(warnings[0].find("0.000000"), std::string::npos) << warnings[0];
  const Prediction p = gp.predict(pts, true, true, true);
  EXPECT_TRUE(p.mean.allFinite() && p.gradient.allFinite() && p.variance.allFinite());
}

TEST(Gpis, RejectedAddKeepsTheEarlierState) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 10);
  Gpis gp = fitted(d, SquaredExponential(0.3));
  const Eigen::VectorXd alpha = gp.alpha();
  RowMatrixXd bad = d.points.topRows(2);
  bad(1, 2) = std::nan("");
  EXPECT_THROW(gp.add(bad, std::nullopt, std::nullopt, Eigen::VectorXd::Zero(2),
                      RowMatrixXd::Zero(2, 3), std::nullopt),
               std::invalid_argument);
  RowMatrixXd zero_normal = RowMatrixXd::Zero(2, 3);
  EXPECT_THROW(gp.add(d.points.topRows(2), zero_normal, std::nullopt, Eigen::VectorXd::Zero(2),
                      RowMatrixXd::Zero(2, 3), std::nullopt),
               std::invalid_argument);
  EXPECT_THROW(gp.add(RowMatrixXd::Zero(2, 2), std::nullopt, std::nullopt, Eigen::VectorXd::Zero(2),
                      RowMatrixXd::Zero(2, 2), std::nullopt),
               std::invalid_argument);
  EXPECT_THROW(gp.add(d.points.topRows(2), std::nullopt, std::nullopt,
                      Eigen::VectorXd::Constant(2, -1.0), RowMatrixXd::Zero(2, 3), std::nullopt),
               std::invalid_argument);
  EXPECT_EQ(gp.num_observations(), 10);
  EXPECT_TRUE(matrices_near(gp.alpha(), alpha, 0.0));
}

TEST(Gpis, RefitsWithOtherHyperparametersEqualFreshFitsBitForBit) {
  auto gen = seeded_rng();
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 40);
    Gpis gp = fitted(d, k);
    // Twice: the second refit starts from a factor that a refit computed.
    for (double factor : {1.3, 0.9}) {
      Hyperparameters h = gp.hyperparameters();
      h.length_scale *= factor;
      h.value_noise_scale = factor;
      gp.set_hyperparameters(h);
      Gpis fresh(k.with_parameters(h.length_scale, h.variance), 1.0);
      fresh.set_hyperparameters(h);
      fresh.add(d.points, d.normals, d.values, d.vnoise, d.gnoise, std::nullopt);
      EXPECT_TRUE(matrices_near(gp.cholesky_factor(), fresh.cholesky_factor(), 0.0)) << k.name();
      EXPECT_TRUE(matrices_near(gp.alpha(), fresh.alpha(), 0.0)) << k.name();
    }
  }
}

TEST(Gpis, FailedRefitKeepsTheFactorBitForBit) {
  // A thin-plate radius far below the data's diameter: the Gram matrix is indefinite even with
  // the largest jitter, so set_hyperparameters throws after writing the factor's storage.
  // 420 points: a factor whose refit takes w from the factorisation (its residual row).
  for (int n : {40, 420}) {
    auto gen = seeded_rng();
    Data d = sphere_data(gen, n);
    Gpis gp = fitted(d, ThinPlate(1.5, 1.0));
    Hyperparameters h = gp.hyperparameters();
    h.length_scale = 2.0;
    gp.set_hyperparameters(h);  // a factor that a refit computed: refitted in its storage
    Data more = sphere_data(gen, 3);
    Gpis grown = gp;
    grown.add(more.points, more.normals, more.values, more.vnoise, more.gnoise, std::nullopt);
    for (Gpis* g : {&gp, &grown}) {  // grown's factor comes from an incremental add
      const Eigen::MatrixXd L = g->cholesky_factor();
      const Eigen::VectorXd alpha = g->alpha();
      const Prediction before = g->predict(d.points, false, false, true);
      Hyperparameters bad = h;
      bad.length_scale = 0.05;
      EXPECT_THROW(g->set_hyperparameters(bad), std::runtime_error);
      EXPECT_EQ(g->hyperparameters().length_scale, 2.0);
      EXPECT_TRUE(matrices_near(g->cholesky_factor(), L, 0.0));
      EXPECT_TRUE(matrices_near(g->alpha(), alpha, 0.0));
      const Prediction after = g->predict(d.points, false, false, true);
      EXPECT_TRUE(matrices_near(after.mean, before.mean, 0.0));
      EXPECT_TRUE(matrices_near(after.variance, before.variance, 0.0));
    }
  }
}

TEST(Gpis, ALargeFitTakesItsForwardSolveFromTheFactorisationAndMatchesTheDenseReference) {
  // 1680 unknowns in a 35 MB storage: w = L^-1 r comes out of dpotrf as the factor's row n_u.
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 420);
  const Kernel k = SquaredExponential(0.25, 1.0);
  const Gpis gp = fitted(d, k);
  const Dense ref(d, k, std::vector<bool>(420, true), 1.0);
  const Eigen::LLT<Eigen::MatrixXd> llt(ref.K);
  ASSERT_EQ(llt.info(), Eigen::Success);
  const Eigen::VectorXd w = llt.matrixL().solve(ref.y);
  const double log_det_half = llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
  const double lml = -0.5 * w.squaredNorm() - log_det_half - 0.5 * 1680.0 * std::log(2.0 * M_PI);
  EXPECT_NEAR(gp.log_marginal_likelihood(), lml, 1e-9 * std::abs(lml));
  const Eigen::VectorXd alpha = llt.solve(ref.y);
  EXPECT_LE((gp.alpha() - alpha).norm(), 1e-9 * alpha.norm());
  const RowMatrixXd q = uniform(gen, 5, 3, -0.5, 0.5);
  const Prediction p = gp.predict(q, false, false, false);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(p.mean(i), 1.0 + ref.kstar(q.row(i).transpose()).dot(alpha), 1e-9);
  }
}

TEST(Gpis, ALargeFactorsVectorisedAssemblyMatchesTheDenseReferenceForEachKernel) {
  // Factors from 32 MiB assemble with the kernel's vectorised radial functions: 1680 unknowns of
  // points with normals (a storage of 2100^2), then 60 value-only points added incrementally into
  // the same storage, which take covariance_block's mixed blocks. In 3-D for each kernel, and in
  // 2-D (points in a square, random unit normals).
  auto gen = seeded_rng();
  std::vector<std::pair<int, Kernel>> cases;
  for (const Kernel& k : kernels()) cases.emplace_back(3, k);
  cases.emplace_back(2, SquaredExponential(0.25, 1.0));
  for (const auto& [dim, k] : cases) {
    const int with = dim == 3 ? 420 : 560, without = 60;
    Data d = sphere_data(gen, with + without, dim);
    if (dim == 2) d.points = uniform(gen, with + without, 2, -0.3, 0.3);
    Gpis gp(k, 1.0);
    gp.add(d.points.topRows(with), RowMatrixXd(d.normals.topRows(with)),
           Eigen::VectorXd(d.values.head(with)), Eigen::VectorXd(d.vnoise.head(with)),
           RowMatrixXd(d.gnoise.topRows(with)), std::nullopt);
    const Eigen::MatrixXd L0 = gp.cholesky_factor();
    gp.add(d.points.bottomRows(without), std::nullopt, Eigen::VectorXd(d.values.tail(without)),
           Eigen::VectorXd(d.vnoise.tail(without)), RowMatrixXd(d.gnoise.bottomRows(without)),
           std::nullopt);
    ASSERT_EQ(gp.jitter(), 0.0) << k.name();
    // The incremental add kept the first factor: it wrote into the same storage.
    EXPECT_TRUE(matrices_near(gp.cholesky_factor().topLeftCorner(L0.rows(), L0.cols()), L0, 0.0));
    std::vector<bool> has(with + without, false);
    std::fill(has.begin(), has.begin() + with, true);
    const Dense ref(d, k, has, 1.0);
    const Eigen::MatrixXd L = gp.cholesky_factor();
    ASSERT_EQ(L.rows(), ref.K.rows());
    // Every 29th column of L L^T against the reference's: the assembled matrix to rounding.
    const double scale = ref.K.cwiseAbs().maxCoeff();
    double worst = 0.0;
    for (Index c = 0; c < L.cols(); c += 29) {
      const Eigen::VectorXd col = L * L.row(c).transpose();
      worst = std::max(worst, (col - ref.K.col(c)).cwiseAbs().maxCoeff());
    }
    EXPECT_LE(worst, 1e-12 * scale) << k.name() << " in " << dim << "-D";
    // The weights solve the reference's system (a residual: the thin-plate Gram matrix is too
    // ill-conditioned here for the weights of two factorisations to agree to 1e-9).
    EXPECT_LE((ref.K * gp.alpha() - ref.y).norm(), 1e-10 * ref.y.norm())
        << k.name() << " in " << dim << "-D";
  }
}

TEST(Gpis, ALargeFactorsScalarAndVectorisedAssembliesAgreeToRounding) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 420);  // 1680 unknowns in a storage of 2100^2
  const Kernel k = SquaredExponential(0.25, 1.0);
  const Gpis vectorised = fitted(d, k);
  EXPECT_TRUE(set_vector_radial_assembly(false));  // on by default
  const Gpis scalar = fitted(d, k);
  EXPECT_FALSE(set_vector_radial_assembly(true));
  const Eigen::MatrixXd a = vectorised.cholesky_factor(), b = scalar.cholesky_factor();
  const double largest = (a - b).cwiseAbs().maxCoeff();
  EXPECT_GT(largest, 0.0);  // two ways of computing exp
  EXPECT_LE(largest, 1e-11 * a.cwiseAbs().maxCoeff());
  EXPECT_TRUE(matrices_near(vectorised.alpha(), scalar.alpha(), 1e-8, 1e-8));
}

TEST(Gpis, AFitIntoAFreedGpsStorageGivesTheSameBitsAsAFreshOne) {
  // 420 points with normals: 1680 unknowns in a storage of 2100^2 (35 MB), which is recycled.
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 420);
  const Kernel k = SquaredExponential(0.25, 1.0);
  release_recycled_storage();
  Eigen::MatrixXd L;
  Eigen::VectorXd alpha;
  {
    const Gpis fresh = fitted(d, k);
    L = fresh.cholesky_factor();
    alpha = fresh.alpha();
  }
  ASSERT_GT(recycled_storage_bytes(), 0u);
  const Gpis recycled = fitted(d, k);
  EXPECT_EQ(recycled_storage_bytes(), 0u);  // it took the freed storage
  EXPECT_TRUE(matrices_near(recycled.cholesky_factor(), L, 0.0));
  EXPECT_TRUE(matrices_near(recycled.alpha(), alpha, 0.0));
}

TEST(Gpis, LogMarginalLikelihoodGradientMatchesCentralDifferences) {
  auto gen = seeded_rng();
  for (const Kernel& k : kernels()) {
    Data d = sphere_data(gen, 12);
    Gpis gp = fitted(d, k);
    const Eigen::Matrix<double, 5, 1> g = gp.log_marginal_likelihood_gradient();
    Hyperparameters h0 = gp.hyperparameters();
    h0.normal_scale = 1.7;  // away from 1, so a missing factor s would show
    gp.set_hyperparameters(h0);
    const Eigen::Matrix<double, 5, 1> g1 = gp.log_marginal_likelihood_gradient();
    EXPECT_NE(g(4), g1(4));
    const double h = 1e-5;
    Eigen::Matrix<double, 5, 1> fd;
    for (int p = 0; p < 5; ++p) {
      auto at = [&](double s) {
        Hyperparameters hh = h0;
        double* field[5] = {&hh.length_scale, &hh.variance, &hh.value_noise_scale,
                            &hh.gradient_noise_scale, &hh.normal_scale};
        *field[p] *= std::exp(s);
        Gpis copy = gp;
        copy.set_hyperparameters(hh);
        return copy.log_marginal_likelihood();
      };
      fd(p) = (at(h) - at(-h)) / (2 * h);
    }
    // LML is O(100) here; central differences with h = 1e-5 are good to ~1e-5 relative.
    EXPECT_TRUE(matrices_near(g1, fd, 1e-4, 1e-5)) << k.name();
  }
}

TEST(Gpis, ParallelAndSerialPredictionAgree) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 300);
  Gpis gp = fitted(d, SquaredExponential(0.3));
  const RowMatrixXd q = uniform(gen, 400, 3, -0.5, 0.5);  // 400 x 300 pairs: the parallel path
  const Prediction big = gp.predict(q, true, true, true);
  for (int i = 0; i < 400; i += 37) {
    const Prediction one = gp.predict(q.row(i), true, true, true);  // the serial path
    EXPECT_NEAR(one.mean(0), big.mean(i), 1e-12);
    EXPECT_TRUE(matrices_near(one.gradient.row(0), big.gradient.row(i), 1e-12));
    EXPECT_TRUE(matrices_near(one.hessian.row(0), big.hessian.row(i), 1e-11));
    EXPECT_NEAR(one.variance(0), big.variance(i), 1e-12);
  }
}

TEST(Gpis, ValueOnlyMeanOfValueObservationsEqualsTheGeneralPath) {
  // Without gradient observations the mean alone takes a shorter path (no alpha_grad term, one
  // pass for the squared distances in 3D): the same terms as the mean computed beside the
  // gradient, summed to rounding (the compiler may vectorise and fuse the two sums differently),
  // and the dense reference's value. In 2D and 3D, every kernel.
  auto gen = seeded_rng();
  for (int dim : {2, 3}) {
    for (const Kernel& k : kernels()) {
      Data d = sphere_data(gen, 40, dim);
      Gpis gp = fitted(d, k, false);
      Dense ref(d, k, std::vector<bool>(40, false), 1.0);
      const RowMatrixXd q = uniform(gen, 300, dim, -0.5, 0.5);
      const Prediction value = gp.predict(q, false, false, false);
      const Prediction full = gp.predict(q, true, false, false);
      for (int i = 0; i < 300; ++i) {
        // 40 terms of at most the kernel variance (1) summed in another order: 40 eps ~ 1e-14
        EXPECT_NEAR(value.mean(i), full.mean(i), 1e-14)
            << k.name() << " dim " << dim << " query " << i;
      }
      for (int i = 0; i < 300; i += 29) {
        EXPECT_NEAR(value.mean(i), ref.mean(q.row(i).transpose(), 1.0), 1e-9) << k.name();
      }
    }
  }
}

TEST(Gpis, InputNoiseAddsFirstOrderValueNoise) {
  // A point with position covariance Sigma and normal n gets value noise n^T Sigma n.
  Gpis gp(SquaredExponential(0.3), 1.0);
  RowMatrixXd p(1, 3), n(1, 3), cov(1, 3);
  p << 0.3, 0, 0;
  n << 2.0, 0, 0;         // normalised to (1, 0, 0)
  cov << 4e-4, 9.0, 9.0;  // imprecise across the normal: no effect to first order
  gp.add(p, n, std::nullopt, Eigen::VectorXd::Constant(1, 1e-6), RowMatrixXd::Constant(1, 3, 1e-4),
         cov);
  EXPECT_NEAR(gp.observations().input_noise(0), 4e-4, 1e-15);
  EXPECT_NEAR(gp.observations().normals(0, 0), 1.0, 1e-15);
}

TEST(Gpis, AddObservationsRestoresAGpisExactly) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 20);
  Gpis gp(Matern52(0.3), 1.0);
  gp.add(d.points.topRows(12), RowMatrixXd(d.normals.topRows(12)), std::nullopt,
         Eigen::VectorXd(d.vnoise.head(12)), RowMatrixXd(d.gnoise.topRows(12)), std::nullopt);
  gp.add(d.points.bottomRows(8) * 1.1, std::nullopt, std::nullopt,
         Eigen::VectorXd(d.vnoise.tail(8)), RowMatrixXd(d.gnoise.bottomRows(8)),
         RowMatrixXd::Constant(8, 3, 1e-4));
  Gpis back(Matern52(0.3), 1.0);
  back.add_observations(gp.observations());
  EXPECT_TRUE(matrices_near(back.alpha(), gp.alpha(), 1e-10, 1e-10));
  Observations bad = gp.observations();
  bad.normals(0, 0) += 0.5;  // no longer a unit vector
  Gpis other(Matern52(0.3), 1.0);
  EXPECT_THROW(other.add_observations(bad), std::invalid_argument);
  EXPECT_EQ(other.num_observations(), 0);
}

namespace {

// n zero-noise value observations at `pts` (the GP's dimension), values `values`.
void add_values(Gpis& gp, const RowMatrixXd& pts, const Eigen::VectorXd& values) {
  const Eigen::Index n = pts.rows();
  gp.add(pts, std::nullopt, values, Eigen::VectorXd::Zero(n), RowMatrixXd::Zero(n, pts.cols()),
         std::nullopt);
}

std::string joined(const std::vector<std::string>& w) {
  std::string s;
  for (const std::string& x : w) s += x + "\n";
  return s;
}

}  // namespace

TEST(Gpis, FarQueriesGiveThePriorWithZeroDerivatives) {
  // Far from every observation the data term underflows: the posterior is the prior, exactly, with
  // zero gradient and Hessian (not the overflow of exp's smallest value times powers of d).
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 20);
  for (const Kernel& k : {Kernel(SquaredExponential(0.25, 1.0)), Kernel(Matern52(0.3, 1.0))}) {
    const Gpis gp = fitted(d, k);
    for (double far : {1e3, 1e10, 1e153, 1e154, 1e200, 1e300, -1e300, 1.7e308}) {
      RowMatrixXd q(2, 3);
      q << far, 0.0, 0.0, 0.1, far, -far;
      const Prediction p = gp.predict(q, true, true, true);
      EXPECT_TRUE(matrices_near(p.mean, Eigen::VectorXd::Ones(2), 0.0)) << k.name() << " " << far;
      EXPECT_TRUE(matrices_near(p.gradient, RowMatrixXd::Zero(2, 3), 0.0)) << k.name() << far;
      EXPECT_TRUE(matrices_near(p.hessian, RowMatrixXd::Zero(2, 9), 0.0)) << k.name() << far;
      EXPECT_TRUE(matrices_near(p.variance, Eigen::VectorXd::Ones(2), 0.0)) << k.name() << far;
    }
  }
}

TEST(Gpis, ThinPlateRefusesCoordinatesBeyondItsRange) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 20);
  Gpis gp = fitted(d, ThinPlate(1.5, 1.0));
  RowMatrixXd q(1, 3);
  q << 1e40, 0.0, 0.0;  // within 1e49 R: huge but finite
  const Prediction p = gp.predict(q, true, true, true);
  EXPECT_TRUE(p.mean.allFinite() && p.gradient.allFinite() && p.hessian.allFinite() &&
              p.variance.allFinite());
  q(0, 0) = 1e300;
  try {
    gp.predict(q);
    FAIL() << "a query at 1e300 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("queries holds a coordinate of magnitude 1e+300"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(add_values(gp, q, Eigen::VectorXd::Zero(1)), std::invalid_argument);
  EXPECT_EQ(gp.num_observations(), 20);
}

TEST(Gpis, ThinPlateRefusesPointsFurtherApartThanItsRadius) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 20);  // on a sphere of radius 0.3 at the origin
  Gpis gp = fitted(d, ThinPlate(1.5, 1.0));
  const Eigen::VectorXd before = gp.alpha();
  RowMatrixXd far(1, 3);
  far << 1.9, 0.0, 0.0;  // 1.6 or more from every observation
  try {
    add_values(gp, far, Eigen::VectorXd::Zero(1));
    FAIL() << "a point beyond the radius was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("beyond the ThinPlate radius 1.5"), std::string::npos)
        << e.what();
  }
  // Two new points, each near the data, too far from each other.
  RowMatrixXd pair(2, 3);
  pair << 0.9, 0.0, 0.0, -0.9, 0.0, 0.0;
  EXPECT_THROW(add_values(gp, pair, Eigen::VectorXd::Zero(2)), std::invalid_argument);
  EXPECT_EQ(gp.num_observations(), 20);
  EXPECT_EQ(gp.alpha(), before);
  // Within the radius of everything: accepted.
  far(0, 0) = 1.15;
  add_values(gp, far, Eigen::VectorXd::Zero(1));
  EXPECT_EQ(gp.num_observations(), 21);
}

TEST(Gpis, RefusesObservationsAndBiasBeyondTheDocumentedRange) {
  auto gen = seeded_rng();
  const Data d = sphere_data(gen, 10);
  Gpis gp = fitted(d, SquaredExponential(0.25));
  const Eigen::VectorXd alpha = gp.alpha();
  auto message = [](auto f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no std::invalid_argument");
  };
  const RowMatrixXd far = d.points.topRows(3) * 1e300;
  EXPECT_NE(message([&] {
              add_values(gp, far, Eigen::VectorXd::Zero(3));
            }).find("points holds a magnitude above 1e150 (largest"),
            std::string::npos);
  EXPECT_NE(message([&] {
              add_values(gp, d.points.topRows(1) * 0.5, Eigen::VectorXd::Constant(1, 1e200));
            }).find("values holds a magnitude above 1e150"),
            std::string::npos);
  EXPECT_EQ(gp.num_observations(), 10);
  EXPECT_TRUE(matrices_near(gp.alpha(), alpha, 0.0));
  EXPECT_NE(message([] { Gpis(SquaredExponential(0.25), 1e308); }).find("beyond +-1e150"),
            std::string::npos);
  // At the edge of the range everything stays finite.
  Gpis edge(SquaredExponential(0.25), 1e150);
  add_values(edge, d.points, Eigen::VectorXd::Constant(10, -1e150));
  RowMatrixXd q = d.points.topRows(2) * 1.1;
  const Prediction p = edge.predict(q, true, true, true);
  EXPECT_TRUE(p.mean.allFinite() && p.gradient.allFinite() && p.hessian.allFinite());
}

TEST(Gpis, IncrementalAddsThatRaiseTheJitterWarn) {
  // Zero-noise copies of existing points, one per call: the first copy needs jitter, which the
  // refit behind the failed incremental update reports.
  Gpis gp(SquaredExponential(0.2), 1.0);
  auto gen = seeded_rng();
  const RowMatrixXd pts = uniform(gen, 10, 3, -0.3, 0.3);
  add_values(gp, pts, Eigen::VectorXd::Zero(10));
  EXPECT_EQ(gp.jitter(), 0.0);
  EXPECT_TRUE(gp.take_warnings().empty());
  std::vector<std::string> warnings;
  for (int i = 0; i < 100; ++i) {
    const double before = gp.jitter();
    add_values(gp, pts.row(i % 10), Eigen::VectorXd::Zero(1));
    const std::vector<std::string> w = gp.take_warnings();
    if (gp.jitter() > before) {
      EXPECT_EQ(w.size(), 1u) << "copy " << i << ": " << joined(w);
    } else {
      EXPECT_TRUE(w.empty()) << "copy " << i << ": " << joined(w);
    }
    warnings.insert(warnings.end(), w.begin(), w.end());
  }
  EXPECT_GT(gp.jitter(), 0.0);
  ASSERT_FALSE(warnings.empty());
  EXPECT_NE(warnings[0].find("added diagonal jitter 1e-10 x prior variance"), std::string::npos)
      << warnings[0];
}

TEST(Gpis, ContradictingValuesAtOnePointAreReportedWithTheirSpread) {
  Gpis gp(SquaredExponential(0.2), 1.0);
  RowMatrixXd pts = RowMatrixXd::Zero(50, 3);
  pts.rowwise() += Eigen::RowVector3d(0.1, -0.2, 0.3);
  Eigen::VectorXd values(50);
  for (int i = 0; i < 50; ++i) values[i] = i;
  gp.add(pts, std::nullopt, values, Eigen::VectorXd::Constant(50, 1e-4), RowMatrixXd::Zero(50, 3),
         std::nullopt);
  const std::string w = joined(gp.take_warnings());
  EXPECT_NE(w.find("50 observations at (0.1, -0.2, 0.3) have values from 0 to 49 (49 apart, "
                   "value noise s.d. at most 0.01)"),
            std::string::npos)
      << w;
  // Copies that agree within their noise, and distinct points, are not a contradiction.
  Gpis agree(SquaredExponential(0.2), 1.0);
  agree.add(pts, std::nullopt, values * 1e-3, Eigen::VectorXd::Constant(50, 1e-2),
            RowMatrixXd::Zero(50, 3), std::nullopt);
  EXPECT_EQ(joined(agree.take_warnings()).find("observations at"), std::string::npos);
  auto gen = seeded_rng();
  Gpis spread(SquaredExponential(0.2), 1.0);
  add_values(spread, uniform(gen, 50, 3, -0.3, 0.3), values);
  EXPECT_EQ(joined(spread.take_warnings()).find("observations at"), std::string::npos);
  // A later add that contradicts an earlier one is reported too.
  Gpis later(SquaredExponential(0.2), 1.0);
  add_values(later, pts.topRows(1), Eigen::VectorXd::Zero(1));
  add_values(later, pts.topRows(1), Eigen::VectorXd::Constant(1, 2.0));
  EXPECT_NE(joined(later.take_warnings()).find("have values from 0 to 2"), std::string::npos);
}

TEST(Gpis, AddsBeyondTheAvailableMemoryAreRefusedBeforeAllocatingAndKeepTheState) {
  // 200,000 points with normals: 800,000 unknowns, a 4.7 TiB factor. Refused before any O(n^2)
  // allocation, so the test itself needs a few megabytes.
  auto gen = seeded_rng();
  const Index n = 200000;
  const RowMatrixXd pts = uniform(gen, n, 3, -1.0, 1.0);
  const RowMatrixXd nrm = uniform(gen, n, 3, 0.5, 1.0);
  const Eigen::VectorXd vn = Eigen::VectorXd::Constant(n, 1e-4);
  const RowMatrixXd gn = RowMatrixXd::Constant(n, 3, 1e-2);
  Gpis empty(SquaredExponential(0.1));
  try {
    empty.add(pts, nrm, std::nullopt, vn, gn, std::nullopt);
    FAIL() << "no exception";
  } catch (const InsufficientMemory& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("200000 observations with normals need 800000 unknowns: the Gram factor "
                      "needs 4768.4 GiB, more than the ",
                      0),
              0u)
        << m;
    EXPECT_NE(m.find(" GiB available; use fewer points or a sparse GPIS"), std::string::npos) << m;
  }
  EXPECT_EQ(empty.num_observations(), 0);

  // Growing a fitted GP: the same refusal, and the GP as it was.
  Data d = sphere_data(gen, 10);
  Gpis gp = fitted(d, SquaredExponential(0.3));
  const Eigen::VectorXd alpha = gp.alpha();
  try {
    gp.add(pts, std::nullopt, std::nullopt, vn, gn, std::nullopt);
    FAIL() << "no exception";
  } catch (const std::bad_alloc& e) {
    EXPECT_NE(std::string(e.what()).find("200010 observations (10 with normals) need 200040 "
                                         "unknowns: the Gram factor, grown beside the current "
                                         "one, needs 298.2 GiB"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(gp.num_observations(), 10);
  EXPECT_TRUE(matrices_near(gp.alpha(), alpha, 0.0));
  EXPECT_TRUE(matrices_near(gp.predict(d.points).mean, Eigen::VectorXd::Zero(10), 1e-2));
}

TEST(Gpis, PredictionsBeyondTheAvailableMemoryAreRefusedBeforeReadingTheQueries) {
  auto gen = seeded_rng();
  Data d = sphere_data(gen, 10);
  Gpis gp = fitted(d, SquaredExponential(0.3));
  // 10^11 queries in memory that cannot be read (PROT_NONE): the mean alone would need 745 GiB.
  // The refusal must come before the queries are read or copied, or the test crashes.
  const Index m = 100000000000;
  const std::size_t bytes = sizeof(double) * 3 * static_cast<std::size_t>(m);
  void* unreadable =
      mmap(nullptr, bytes, PROT_NONE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (unreadable == MAP_FAILED) GTEST_SKIP() << "cannot reserve 2.2 TiB of address space";
  const Eigen::Map<const RowMatrixXd> many(static_cast<const double*>(unreadable), m, 3);
  const gpis_grasp::PointsRef ref(many);
  ASSERT_EQ(ref.data(), unreadable);  // a view, not a copy
  try {
    gp.predict(ref, false, false, false);
    FAIL() << "no exception";
  } catch (const InsufficientMemory& e) {
    EXPECT_NE(std::string(e.what()).find("predicting at 100000000000 queries against 40 unknowns "
                                         "needs 745.1 GiB, more than the "),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("; predict in batches of fewer queries"),
              std::string::npos);
  }
  munmap(unreadable, bytes);
  // A shape error still comes first.
  const RowMatrixXd two_columns = RowMatrixXd::Zero(2, 2);
  EXPECT_THROW(gp.predict(two_columns), std::invalid_argument);
}
