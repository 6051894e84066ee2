#pragma once
/// @file Generalised winding numbers of an oriented point cloud (Barill, Dickson, Schmidt, Levin
/// and Jacobson, "Fast winding numbers for soups and clouds", SIGGRAPH 2018, eq. 9):
///
///   w(q) = sum_i a_i (p_i - q) . n_i / (4 pi |p_i - q|^3)
///
/// for points p_i with outward unit normals n_i, each standing for a_i of surface area. Of a
/// closed, densely sampled surface w is about 1 inside and 0 outside, a few sample spacings from
/// it; unlike the distance to the nearest tangent plane, it sums the whole cloud, so points facing
/// the other way on a thin wall or across a hollow do not turn its sign.

#include <Eigen/Core>

#include "common/arrays.hpp"

namespace gpis_grasp::gpis {

/// w (M,) at queries (M, 3) of points (N, 3) with normals (N, 3) and areas (N,) (direct sums,
/// OpenMP across queries; O(N M)). A source within 1e-12 of a query adds nothing. Throws
/// std::invalid_argument naming the argument for mismatched shapes, NaN or inf, negative areas.
Eigen::VectorXd winding_numbers(const PointsRef& points, const PointsRef& normals,
                                const Eigen::Ref<const Eigen::VectorXd>& areas,
                                const PointsRef& queries);

}  // namespace gpis_grasp::gpis
