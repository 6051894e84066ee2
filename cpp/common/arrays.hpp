#pragma once
/// @file The array types every module shares: points one per row, row-major, so that a
/// C-contiguous numpy array maps to them without a copy.
///
/// They live in the project's root namespace, so gpis, controller, sim and the bindings all name
/// them unqualified and no module depends on another for them.

#include <Eigen/Core>

namespace gpis_grasp {

/// Row-major dynamic matrix: points of any dimension d one per row (N, d), stacked Jacobians.
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// Points or directions in 3D, one per row, shape (N, 3).
using Points = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Input view of points of any dimension, one per row, shape (N, d).
using PointsRef = Eigen::Ref<const RowMatrixXd>;

/// Input view of 3D points or directions, one per row, shape (N, 3).
using Points3Ref = Eigen::Ref<const Points>;

}  // namespace gpis_grasp
