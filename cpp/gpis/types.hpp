#pragma once
/// @file Array types shared by the GP, the potentials and the bindings.

#include <Eigen/Core>

namespace gpis_grasp::gpis {

/// Points of any dimension, one per row: maps a C-contiguous numpy (N, d) float64 array without a
/// copy.
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// Input view of points, one per row, shape (N, d).
using PointsRef = Eigen::Ref<const RowMatrixXd>;

}  // namespace gpis_grasp::gpis
