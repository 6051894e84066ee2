#pragma once
/// @file Analytic implicit shape potentials: the paper's "parametric ISP" (section IV-B) for a
/// sphere, an upright finite cylinder and a box.
///
/// Each shape gives a smooth (C-infinity) signed distance-like function d(x) in metres, 0 on the
/// surface, < 0 inside, and the potential is the original's profile on the scaled distance
/// u = d / scale:
///
///   phi(u) = 1 - exp(0.5 - 0.5 (u + 1)^2)
///
/// so phi = 0 on the surface, phi -> 1 far away, |grad phi| = |grad d| / scale on the surface, and
/// phi < 0 for -2 < u < 0 (every shape's depth is at most its inradius; choose scale above half of it,
/// the default 0.1 m is far above for the paper's objects). phi has its minimum at u = -1 and rises
/// again deeper inside; that does not matter for grasping, which works at phi in [0, 1].
///
/// How d is smoothed (the controller uses the Hessian, so C^2 is required):
/// - the Euclidean radius |v| is replaced by sqrt(|v|^2 + eps^2) and the radius R by
///   sqrt(R^2 + eps^2), so the zero set is exact and the centre (axis) is no singularity;
/// - the max of the face distances of a box or a cylinder is replaced by the log-sum-exp
///   smax_beta(t) = (1/beta) log sum_j exp(beta t_j) with beta = 1 / smoothing; its zero set is the
///   shape with edges and corners rounded: a face centre moves inwards by about
///   2 smoothing exp(-b / smoothing), b the distance to the neighbouring faces (25 um for the
///   paper's box at smoothing 5 mm), edges by smoothing log 2, corners by smoothing log 3.
///   Outside, d is the Chebyshev-like max of face distances, not the Euclidean distance to the
///   shape; it is still 0 only on the surface and rises monotonically away from it.

#include <Eigen/Core>

#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {

/// Value, gradient and Hessian of the original's profile phi(u) = 1 - exp(0.5 - 0.5 (u + 1)^2) at u.
struct ProfileValues {
  double value;
  double first;   ///< dphi/du
  double second;  ///< d2phi/du2
};
ProfileValues potential_profile(double u);

/// Common part of the analytic shapes: evaluate_into composes phi(d(x) / scale) by the chain rule.
class ShapePotential : public Potential {
 public:
  int dim() const override { return 3; }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override;

  /// The smooth signed distance-like d (m) at one world point, its gradient and its Hessian.
  virtual void distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                        Eigen::Matrix3d& hess) const = 0;
  /// Batched d at points (N, 3): value (N,), for tests and plots.
  Eigen::VectorXd distances(const PointsRef& points) const;

  /// Length (m) that maps distance to the profile argument: u = d / scale.
  double scale() const { return scale_; }
  /// Rounding length (m) of edges and of the centre singularity.
  double smoothing() const { return smoothing_; }

 protected:
  ShapePotential(double scale, double smoothing);
  double scale_;
  double smoothing_;
};

/// A ball: centre (3,) in world, radius > 0.
class SpherePotential final : public ShapePotential {
 public:
  SpherePotential(const Eigen::Vector3d& centre, double radius, double scale = 0.1,
                  double smoothing = 0.01);
  void distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                Eigen::Matrix3d& hess) const override;
  const Eigen::Vector3d& centre() const { return centre_; }
  double radius() const { return radius_; }

 private:
  Eigen::Vector3d centre_;
  double radius_;
  double radius_eps_;  ///< sqrt(radius^2 + smoothing^2)
};

/// An upright (axis = world z) finite cylinder: centre (3,) at half height, radius > 0, height > 0.
class CylinderPotential final : public ShapePotential {
 public:
  CylinderPotential(const Eigen::Vector3d& centre, double radius, double height,
                    double scale = 0.1, double smoothing = 0.005);
  void distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                Eigen::Matrix3d& hess) const override;
  const Eigen::Vector3d& centre() const { return centre_; }
  double radius() const { return radius_; }
  double height() const { return height_; }

 private:
  Eigen::Vector3d centre_;
  double radius_;
  double height_;
  double radius_eps_;
};

/// A box: centre (3,) in world, edge lengths size (3,) > 0 along the box axes, and world_R_box
/// (3, 3), a rotation (orthonormal, det +1) whose columns are the box axes in world.
class BoxPotential final : public ShapePotential {
 public:
  BoxPotential(const Eigen::Vector3d& centre, const Eigen::Vector3d& size,
               const Eigen::Matrix3d& world_R_box = Eigen::Matrix3d::Identity(), double scale = 0.1,
               double smoothing = 0.005);
  void distance(const Eigen::Vector3d& world_x, double& d, Eigen::Vector3d& grad,
                Eigen::Matrix3d& hess) const override;
  const Eigen::Vector3d& centre() const { return centre_; }
  const Eigen::Vector3d& size() const { return size_; }
  const Eigen::Matrix3d& rotation() const { return world_R_box_; }

 private:
  Eigen::Vector3d centre_;
  Eigen::Vector3d size_;
  Eigen::Matrix3d world_R_box_;
};

}  // namespace gpis_grasp::gpis
