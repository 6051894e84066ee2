// Observations as the GP takes them: normals normalised, defaults filled in, first-order input
// noise g^T Sigma g against its closed form, and every bad argument named in the error.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>

#include "gpis/observations.hpp"
#include "test_helpers.hpp"

namespace gpis_grasp::gpis {
namespace {

using gpis_grasp::testing::matrices_near;
using gpis_grasp::testing::seeded_rng;
using gpis_grasp::testing::uniform;

std::string message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no std::invalid_argument)";
}

/// Expects f to throw std::invalid_argument whose message contains `part`.
void expect_message(const std::function<void()>& f, const std::string& part) {
  const std::string m = message(f);
  EXPECT_NE(m.find(part), std::string::npos) << "message: " << m << "\nexpected: " << part;
}

Observations four_points(std::mt19937_64& gen) {
  const RowMatrixXd p = uniform(gen, 4, 3, -1.0, 1.0);
  const RowMatrixXd n = uniform(gen, 4, 3, -1.0, 1.0);
  return make_observations(p, n, std::nullopt, Eigen::VectorXd::Constant(4, 1e-4),
                           RowMatrixXd::Constant(4, 3, 1e-2));
}

TEST(Observations, MakeNormalisesNormalsAndFillsTheDefaults) {
  RowMatrixXd p(2, 2), n(2, 2);
  p << 0.0, 1.0, 2.0, 3.0;
  n << 3.0, 4.0, 0.0, -0.5;
  const Observations o =
      make_observations(p, n, std::nullopt, Eigen::Vector2d(1e-4, 2e-4), RowMatrixXd::Zero(2, 2));
  EXPECT_TRUE(matrices_near(o.points, p, 0.0));
  RowMatrixXd unit(2, 2);
  unit << 0.6, 0.8, 0.0, -1.0;
  EXPECT_TRUE(matrices_near(o.normals, unit, 1e-15));
  EXPECT_TRUE((o.has_normal.array() == 1).all());
  EXPECT_TRUE(o.values.isZero(0.0));       // surface points by default
  EXPECT_TRUE(o.input_noise.isZero(0.0));  // no point covariance yet
  EXPECT_EQ(o.value_noise[1], 2e-4);
  const Observations values_only =
      make_observations(p, std::nullopt, Eigen::Vector2d(0.5, -0.5), Eigen::Vector2d::Zero(),
                        RowMatrixXd::Zero(2, 2));
  EXPECT_TRUE((values_only.has_normal.array() == 0).all());
  EXPECT_TRUE(values_only.normals.isZero(0.0));
  EXPECT_EQ(values_only.values[1], -0.5);
}

TEST(Observations, BadArgumentsAreNamedWithTheirShapes) {
  const RowMatrixXd p = RowMatrixXd::Zero(3, 3);
  const Eigen::VectorXd vn = Eigen::VectorXd::Constant(3, 1e-4);
  const RowMatrixXd gn = RowMatrixXd::Constant(3, 3, 1e-2);
  expect_message([&] { make_observations(p, RowMatrixXd::Ones(2, 3), std::nullopt, vn, gn); },
                 "normals has shape (2, 3), points has shape (3, 3)");
  RowMatrixXd n = RowMatrixXd::Ones(3, 3);
  n.row(1).setZero();
  expect_message([&] { make_observations(p, n, std::nullopt, vn, gn); },
                 "normals row 1 has zero length");
  n(1, 0) = std::nan("");
  expect_message([&] { make_observations(p, n, std::nullopt, vn, gn); },
                 "normals row 1 holds NaN or inf");
  expect_message([&] { make_observations(p, std::nullopt, Eigen::VectorXd::Zero(2), vn, gn); },
                 "values has 2 entries, points has 3 rows");
  expect_message(
      [&] { make_observations(p, std::nullopt, Eigen::Vector3d(0, INFINITY, 0), vn, gn); },
      "values holds NaN or inf");
  expect_message(
      [&] { make_observations(p, std::nullopt, std::nullopt, Eigen::VectorXd::Zero(4), gn); },
      "value_noise has 4 entries");
  expect_message([&] { make_observations(p, std::nullopt, std::nullopt, -vn, gn); },
                 "value_noise holds a negative variance");
  expect_message(
      [&] { make_observations(p, std::nullopt, std::nullopt, vn, RowMatrixXd::Zero(3, 2)); },
      "gradient_noise has shape (3, 2), expected (3, 3)");
  expect_message([&] { check_observation_points(RowMatrixXd::Zero(2, 4), 0); },
                 "points has 4 columns");
  expect_message([&] { check_observation_points(RowMatrixXd::Zero(2, 2), 3); },
                 "points has dimension 2, but this GPIS holds points of dimension 3");
  RowMatrixXd bad = RowMatrixXd::Zero(2, 3);
  bad(1, 1) = std::nan("");
  expect_message([&] { check_observation_points(bad, 3); }, "points row 1 holds NaN or inf");
  expect_message([&] { check_point_covariance(RowMatrixXd::Zero(3, 4), 3, 3); },
                 "point_covariance has (3, 4)");
  expect_message([&] { check_point_covariance(RowMatrixXd::Constant(3, 9, NAN), 3, 3); },
                 "point_covariance holds NaN or inf");
}

TEST(Observations, InputNoiseIsGTransposeSigmaG) {
  auto gen = seeded_rng();
  const RowMatrixXd g = uniform(gen, 5, 3, -2.0, 2.0);
  // Full covariances Sigma_i = A_i A_i^T, row-major per point.
  RowMatrixXd full(5, 9);
  for (int i = 0; i < 5; ++i) {
    const Eigen::MatrixXd A = uniform(gen, 3, 3, -0.1, 0.1);
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> S = A * A.transpose();
    full.row(i) = Eigen::Map<const Eigen::RowVectorXd>(S.data(), 9);
  }
  const Eigen::VectorXd v = input_noise_variance(full, g);
  for (int i = 0; i < 5; ++i) {
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> S(full.row(i).data());
    const Eigen::Vector3d gi = g.row(i).transpose();
    EXPECT_NEAR(v[i], gi.dot(S * gi), 1e-15);
  }
  // A diagonal covariance given as (N, d) equals the same one given in full.
  const RowMatrixXd diag = uniform(gen, 5, 3, 0.0, 1e-3);
  RowMatrixXd as_full = RowMatrixXd::Zero(5, 9);
  for (int i = 0; i < 5; ++i)
    for (int a = 0; a < 3; ++a) as_full(i, 4 * a) = diag(i, a);
  EXPECT_TRUE(matrices_near(input_noise_variance(diag, g), input_noise_variance(as_full, g), 0.0));
  RowMatrixXd asymmetric = as_full;
  asymmetric(2, 1) = 1e-3;  // Sigma(0, 1) of point 2 without Sigma(1, 0)
  expect_message([&] { input_noise_variance(asymmetric, g); }, "point_covariance row 2");
  RowMatrixXd negative = diag;
  negative(3, 0) = -1e-4;
  expect_message([&] { input_noise_variance(negative, g); }, "point_covariance row 3");
}

TEST(Observations, CheckAcceptsWhatMakeGivesAndNamesWhatBreaksIt) {
  auto gen = seeded_rng();
  const Observations o = four_points(gen);
  EXPECT_NO_THROW(check_observations(o, 3));
  EXPECT_NO_THROW(check_observations(o, 0));
  expect_message([&] { check_observations(o, 2); }, "this GPIS holds dimension 2");
  Observations not_unit = o;
  not_unit.normals(1, 0) += 0.1;
  expect_message([&] { check_observations(not_unit, 3); }, "normals row 1 is not a unit vector");
  Observations stray = o;
  stray.has_normal[2] = 0;
  expect_message([&] { check_observations(stray, 3); },
                 "normals row 2 must be zero without a normal");
  Observations short_field = o;
  short_field.values.resize(3);
  expect_message([&] { check_observations(short_field, 3); }, "one row per point (4)");
  Observations negative = o;
  negative.input_noise[0] = -1.0;
  expect_message([&] { check_observations(negative, 3); }, "input_noise holds a negative variance");
}

TEST(Observations, ConcatenateKeepsTheOrderOfEveryField) {
  auto gen = seeded_rng();
  const Observations a = four_points(gen), b = four_points(gen);
  const Observations ab = concatenate(a, b);
  ASSERT_EQ(ab.points.rows(), 8);
  EXPECT_TRUE(matrices_near(ab.points.topRows(4), a.points, 0.0));
  EXPECT_TRUE(matrices_near(ab.normals.bottomRows(4), b.normals, 0.0));
  EXPECT_TRUE(matrices_near(ab.gradient_noise.bottomRows(4), b.gradient_noise, 0.0));
  EXPECT_TRUE(matrices_near(ab.value_noise.tail(4), b.value_noise, 0.0));
  EXPECT_EQ(ab.has_normal.size(), 8);
  EXPECT_EQ(ab.input_noise.size(), 8);
  const Observations only_b = concatenate(Observations{}, b);
  EXPECT_TRUE(matrices_near(only_b.points, b.points, 0.0));
}

TEST(Observations, RefusesNonPositiveSemidefiniteCovariancesAndHugeMagnitudes) {
  RowMatrixXd g(2, 2);
  g << 1.0, 0.0, 0.0, 1.0;
  RowMatrixXd S(2, 4);
  S << 1.0, 0.5, 0.5, 1.0,  // PSD
      1.0, 2.0, 2.0, 1.0;   // symmetric, positive diagonal, eigenvalues 3 and -1
  try {
    input_noise_variance(S, g);
    FAIL() << "a covariance with eigenvalue -1 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("point_covariance row 1 is not positive semi-definite "
                                         "(smallest eigenvalue -1)"),
              std::string::npos)
        << e.what();
  }
  S.row(1) << 1.0, 1.0, 1.0, 1.0;  // singular, PSD: accepted
  const Eigen::VectorXd v = input_noise_variance(S, g);
  EXPECT_DOUBLE_EQ(v[1], 1.0);

  RowMatrixXd pts(1, 3);
  pts << 1e151, 0.0, 0.0;
  EXPECT_THROW(check_observation_points(pts, 3), std::invalid_argument);
  pts(0, 0) = 1e150;
  EXPECT_NO_THROW(check_observation_points(pts, 3));
  Observations o = make_observations(pts, std::nullopt, std::nullopt, Eigen::VectorXd::Zero(1),
                                     RowMatrixXd::Zero(1, 3));
  o.values[0] = -1e151;
  EXPECT_THROW(check_observations(o, 3), std::invalid_argument);
}

}  // namespace
}  // namespace gpis_grasp::gpis
