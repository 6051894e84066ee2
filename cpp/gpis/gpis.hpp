#pragma once
/// @file A Gaussian-process implicit surface: a GP conditioned on surface points (f = 0), other
/// known values, and surface normals (gradient observations), each with its own noise.
///
/// Paper (Dragiev et al. 2011) section II; GP algebra from R&W (2006) ch. 2 and section 9.4.
/// Unknowns are ordered per observation: [f(x_i), (df/dx_1 .. df/dx_d)(x_i) if it has a normal].

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gpis/kernel.hpp"
#include "gpis/memory.hpp"
#include "gpis/observations.hpp"
#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {

/// Posterior quantities at M query points of dimension d. Members not asked for are empty.
struct Prediction {
  Eigen::VectorXd mean;  ///< E[f(x_i)], shape (M,): the implicit shape potential
  RowMatrixXd gradient;  ///< grad of the mean, shape (M, d); -gradient is the implicit shape field
  RowMatrixXd hessian;   ///< Hessian of the mean, row-major d x d per row, shape (M, d*d)
  Eigen::VectorXd variance;  ///< Var[f(x_i)], shape (M,), clamped to [0, prior variance]
};

/// Hyperparameters that fit_hyperparameters() tunes: the kernel's two, multipliers on the
/// per-observation value and gradient noise, and the normal scale: observed normals are unit
/// vectors, and a gradient observation asserts grad f = normal_scale * n. With 1 (the paper's
/// choice) f reads as a signed distance near the surface; a kernel whose length scale is much
/// shorter than the distance over which f returns to its bias wants about bias / length_scale.
struct Hyperparameters {
  double length_scale;
  double variance;
  double value_noise_scale = 1.0;
  double gradient_noise_scale = 1.0;
  double normal_scale = 1.0;
};

/// A GP implicit surface. Mutable only through add() and set_hyperparameters(); both are atomic:
/// when they throw, the GP keeps its earlier state. Work that needs more memory than
/// available_memory() (the factor is 8 n_u^2 bytes) throws InsufficientMemory before allocating.
class Gpis : public Potential {
 public:
  /// Prior mean: `prior_mean` when given (its dim fixes the GP's), else the constant `bias`.
  explicit Gpis(const Kernel& kernel, double bias = 1.0,
                std::shared_ptr<const Potential> prior_mean = nullptr);

  /// Conditions on n more observations at points (n, d), d in {1, 2, 3}.
  /// normals (n, d) or none (value-only); values (n,) or none (= 0, on the surface);
  /// value_noise (n,) and gradient_noise (n, d) variances >= 0; point_covariance (n, d) diagonal or
  /// (n, d*d) full, row-major, input-position covariances whose first-order effect g^T Sigma g (g
  /// the normal, else the current posterior mean gradient) is added to the value noise (McHutchon &
  /// Rasmussen 2011, paper ref. [5]). Cost O(n_old^2 k) for k new unknowns, memory 8 n_u^2 bytes
  /// for the factor (with up to 25 % headroom in rows and columns where memory allows).
  void add(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
           const std::optional<Eigen::VectorXd>& values, const Eigen::VectorXd& value_noise,
           const RowMatrixXd& gradient_noise, const std::optional<RowMatrixXd>& point_covariance);

  /// Conditions on observations as another GPIS holds them (observations()): normals already unit
  /// (rows of zeros where has_normal is 0), input noise already evaluated. For restoring a saved
  /// GPIS exactly; checked like add().
  void add_observations(const Observations& o);

  /// Posterior at queries (M, d), streamed per query: memory O(n) per thread for mean, gradient and
  /// Hessian, O(n_u B) for the variance in blocks of B queries (B <= 2048, smaller where memory is
  /// short). Without observations it is the prior.
  Prediction predict(const PointsRef& queries, bool gradient = true, bool hessian = false,
                     bool variance = true) const;

  // Potential interface: the posterior mean. Allocation-free after warm-up on each thread.
  int dim() const override { return dim_; }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override;

  /// log p(y | X, theta), R&W (2006) eq. 2.30, for the current hyperparameters.
  double log_marginal_likelihood() const;
  /// Its gradient with respect to (log length_scale, log variance, log value_noise_scale,
  /// log gradient_noise_scale, log normal_scale), R&W (2006) eq. 5.9 (the last through the
  /// targets: -alpha^T dy/dlog s). O(n^3).
  Eigen::Matrix<double, 5, 1> log_marginal_likelihood_gradient() const;

  /// Refits with other hyperparameters (the jitter is re-chosen).
  void set_hyperparameters(const Hyperparameters& h);
  Hyperparameters hyperparameters() const;

  const Kernel& kernel() const { return kernel_; }
  /// The prior mean potential, or null for the constant bias.
  std::shared_ptr<const Potential> prior_mean() const { return prior_; }
  double bias() const { return bias_; }
  Eigen::Index num_observations() const { return obs_.points.rows(); }
  /// Size of the Gram matrix: one value plus d gradient components per observation with a normal.
  Eigen::Index num_unknowns() const { return n_u_; }
  const Observations& observations() const { return obs_; }
  /// Diagonal jitter currently added, relative to each unknown's prior variance (0 normally).
  double jitter() const { return jitter_; }
  /// Weights alpha = (K + Sigma)^-1 (y - m(X)), shape (num_unknowns,).
  Eigen::VectorXd alpha() const { return alpha_.head(n_u_); }
  /// The lower Cholesky factor of the noisy Gram matrix, (num_unknowns, num_unknowns).
  Eigen::MatrixXd cholesky_factor() const;
  /// Warnings raised since the last call (jitter escalations, contradicting values at one point),
  /// for the bindings to re-emit.
  std::vector<std::string> take_warnings() const;

 private:
  void evaluate_prior(const double* x, Eigen::Index n, double* value, double* gradient,
                      double* hessian) const;
  void data_term(const double* x, Eigen::Index n, double* value, double* gradient,
                 double* hessian) const;
  Eigen::VectorXd residuals(const Observations& obs, const std::vector<Eigen::Index>& offset,
                            Eigen::Index obs_begin) const;
  void refit(Observations obs, double start_jitter);
  bool try_incremental(Observations& obs, Eigen::Index obs_begin);
  void rebuild_prediction_arrays();
  void condition(const Observations& o);
  /// A warning when observations [obs_begin, n) of `all` share a point (within 1e-9 length
  /// scales) with observations whose values differ by more than their value noise explains; empty
  /// otherwise.
  std::string conflict_warning(const Observations& all, Eigen::Index obs_begin) const;
  double diag_noise(const Observations& o, Eigen::Index i, int component) const;
  double prior_diag(int component) const;

  Kernel kernel_;
  double bias_;
  std::shared_ptr<const Potential> prior_;
  int dim_ = 0;
  double value_noise_scale_ = 1.0;
  double gradient_noise_scale_ = 1.0;
  double normal_scale_ = 1.0;
  double jitter_ = 0.0;

  Observations obs_;
  std::vector<Eigen::Index> offset_;  ///< first unknown of each observation, plus n_u at the end
  Eigen::Index n_u_ = 0;
  Eigen::MatrixXd chol_;   ///< lower factor in the top-left n_u x n_u corner; capacity = rows()
  Eigen::VectorXd resid_;  ///< y - m(X) per unknown
  Eigen::VectorXd w_;      ///< L^-1 resid
  Eigen::VectorXd alpha_;  ///< L^-T w

  // Structure-of-arrays copies for the streamed prediction: point coordinates per axis, alpha split
  // into the value weight and the gradient weights (zero without a normal), each of length n.
  Eigen::MatrixXd pts_soa_;      ///< (n, d)
  Eigen::VectorXd alpha_value_;  ///< (n,)
  Eigen::MatrixXd alpha_grad_;   ///< (n, d)
  mutable std::vector<std::string> warnings_;
};

}  // namespace gpis_grasp::gpis
