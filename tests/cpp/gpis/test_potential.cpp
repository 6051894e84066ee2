// The potential interface: the checked evaluate() over evaluate_into, the constant potential, and
// the translated potential against its inner one.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gpis/potential.hpp"
#include "gpis/shapes.hpp"
#include "test_helpers.hpp"

using gpis_grasp::RowMatrixXd;
using gpis_grasp::gpis::BoxPotential;
using gpis_grasp::gpis::ConstantPotential;
using gpis_grasp::gpis::CylinderPotential;
using gpis_grasp::gpis::Potential;
using gpis_grasp::gpis::SpherePotential;
using gpis_grasp::gpis::TranslatedPotential;
using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

namespace {

/// f(x) = |x - c|^2 - r^2 in d dimensions: a closed form with gradient 2 (x - c), Hessian 2 I.
class QuadraticPotential final : public Potential {
 public:
  QuadraticPotential(Eigen::VectorXd c, double r) : c_(std::move(c)), r_(r) {}
  int dim() const override { return static_cast<int>(c_.size()); }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override {
    const Eigen::Index d = c_.size();
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Map<const Eigen::VectorXd> xi(x + i * d, d);
      value[i] = (xi - c_).squaredNorm() - r_ * r_;
      for (Eigen::Index a = 0; gradient && a < d; ++a) gradient[i * d + a] = 2.0 * (xi[a] - c_[a]);
      for (Eigen::Index a = 0; hessian && a < d * d; ++a) {
        hessian[i * d * d + a] = a % (d + 1) == 0 ? 2.0 : 0.0;
      }
    }
  }

 private:
  Eigen::VectorXd c_;
  double r_;
};

std::vector<std::shared_ptr<Potential>> shapes(const Eigen::Vector3d& centre) {
  return {std::make_shared<SpherePotential>(centre, 0.045),
          std::make_shared<CylinderPotential>(centre, 0.035, 0.12),
          std::make_shared<BoxPotential>(centre, Eigen::Vector3d(0.06, 0.06, 0.11))};
}

std::string message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Potential, EvaluateReturnsWhatWasAskedForInTheInterfaceLayout) {
  auto gen = seeded_rng();
  const QuadraticPotential f(Eigen::Vector2d(0.5, -1.0), 0.3);
  const RowMatrixXd x = uniform(gen, 5, 2, -2.0, 2.0);
  const auto all = f.evaluate(x, true, true);
  ASSERT_EQ(all.value.size(), 5);
  ASSERT_EQ(all.gradient.rows(), 5);
  ASSERT_EQ(all.gradient.cols(), 2);
  ASSERT_EQ(all.hessian.cols(), 4);
  for (int i = 0; i < 5; ++i) {
    const Eigen::RowVector2d v = x.row(i) - Eigen::RowVector2d(0.5, -1.0);
    EXPECT_NEAR(all.value[i], v.squaredNorm() - 0.09, 1e-15);
    EXPECT_TRUE(matrices_near(all.gradient.row(i), 2.0 * v, 1e-15));
    EXPECT_TRUE(matrices_near(all.hessian.row(i), Eigen::RowVector4d(2, 0, 0, 2), 0.0));
  }
  const auto value_only = f.evaluate(x, false, false);
  EXPECT_TRUE(matrices_near(value_only.value, all.value, 0.0));
  EXPECT_EQ(value_only.gradient.size(), 0);
  EXPECT_EQ(value_only.hessian.size(), 0);
}

TEST(Potential, EvaluateReadsStridedRowsLikeContiguousOnes) {
  auto gen = seeded_rng();
  const QuadraticPotential f(Eigen::Vector3d(0.1, 0.2, 0.3), 0.5);
  const RowMatrixXd wide = uniform(gen, 6, 5, -1.0, 1.0);
  const RowMatrixXd dense = wide.leftCols(3);
  // A column block of a wider matrix: rows are not contiguous, so evaluate copies them first.
  const auto strided = f.evaluate(wide.leftCols(3), true, true);
  const auto contiguous = f.evaluate(dense, true, true);
  EXPECT_TRUE(matrices_near(strided.value, contiguous.value, 0.0));
  EXPECT_TRUE(matrices_near(strided.gradient, contiguous.gradient, 0.0));
}

TEST(Potential, EvaluateNamesWrongShapesAndNonFiniteRows) {
  const QuadraticPotential f(Eigen::Vector3d::Zero(), 1.0);
  EXPECT_NE(message([&] { f.evaluate(RowMatrixXd::Zero(2, 2)); }).find("2 columns, expected 3"),
            std::string::npos);
  RowMatrixXd x = RowMatrixXd::Zero(3, 3);
  x(2, 1) = std::nan("");
  EXPECT_NE(message([&] { f.evaluate(x); }).find("row 2 holds NaN or inf"), std::string::npos);
  x(2, 1) = INFINITY;
  EXPECT_NE(message([&] { f.evaluate(x); }).find("row 2"), std::string::npos);
  EXPECT_EQ(f.evaluate(RowMatrixXd::Zero(0, 3)).value.size(), 0);  // no points, no values
}

TEST(ConstantPotential, IsItsConstantWithZeroDerivativesEverywhere) {
  auto gen = seeded_rng();
  const ConstantPotential c(3, 0.7);
  EXPECT_EQ(c.dim(), 3);
  EXPECT_EQ(c.constant(), 0.7);
  const RowMatrixXd x = uniform(gen, 4, 3, -5.0, 5.0);
  const auto v = c.evaluate(x, true, true);
  EXPECT_TRUE(matrices_near(v.value, Eigen::VectorXd::Constant(4, 0.7), 0.0));
  EXPECT_TRUE(v.gradient.isZero(0.0));
  EXPECT_TRUE(v.hessian.isZero(0.0));
  EXPECT_NE(message([] { ConstantPotential(0, 1.0); }).find("dim"), std::string::npos);
  EXPECT_NE(message([] { ConstantPotential(2, std::nan("")); }).find("value"), std::string::npos);
}

// A translated potential is the inner one at x - offset, derivatives included, for batches longer
// than its stack chunk; the offset can move; bad offsets and a null inner one are errors.
TEST(TranslatedPotential, IsTheInnerPotentialAtTheShiftedPoints) {
  auto gen = seeded_rng();
  const Eigen::Vector3d offset(0.03, -0.02, 0.0);
  const Eigen::Vector3d centre(0.5, -0.05, 0.76);
  for (const auto& inner : shapes(centre)) {
    TranslatedPotential moved(inner, offset);
    EXPECT_EQ(moved.dim(), 3);
    RowMatrixXd x = uniform(gen, 150, 3, -0.1, 0.1);  // more rows than one chunk (64)
    x.rowwise() += centre.transpose();
    const RowMatrixXd shifted = x.rowwise() - offset.transpose();
    const auto a = moved.evaluate(x, true, true);
    const auto b = inner->evaluate(shifted, true, true);
    EXPECT_TRUE(matrices_near(a.value, b.value, 0.0));
    EXPECT_TRUE(matrices_near(a.gradient, b.gradient, 0.0));
    EXPECT_TRUE(matrices_near(a.hessian, b.hessian, 0.0));
    // the zero set moved with the offset: the inner shape's centre + offset is inside
    const RowMatrixXd c = (centre + offset).transpose();
    EXPECT_LT(moved.evaluate(c, false).value[0], 0.0);
    moved.set_offset(Eigen::Vector3d::Zero());
    EXPECT_TRUE(
        matrices_near(moved.evaluate(x, false).value, inner->evaluate(x, false).value, 0.0));
  }
  const auto inner = shapes(centre).front();
  EXPECT_THROW(TranslatedPotential(nullptr, offset), std::invalid_argument);
  EXPECT_THROW(TranslatedPotential(inner, Eigen::Vector2d(0.0, 0.0)), std::invalid_argument);
  TranslatedPotential moved(inner, offset);
  EXPECT_THROW(moved.set_offset(Eigen::Vector3d(0.0, std::nan(""), 0.0)), std::invalid_argument);
  EXPECT_TRUE(matrices_near(moved.offset(), offset, 0.0));  // a rejected offset changes nothing
}
