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

#include "gpis/exact_gp.hpp"
#include "gpis/factor_storage.hpp"
#include "gpis/kernel.hpp"
#include "gpis/memory.hpp"
#include "gpis/observations.hpp"
#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {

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
  void data_term(const double* x, Eigen::Index n, double* value, double* gradient,
                 double* hessian) const;
  Eigen::VectorXd residuals(const Observations& obs, const std::vector<Eigen::Index>& offset,
                            Eigen::Index obs_begin) const;
  /// Fits obs from scratch, the jitter escalating from start_jitter. In a fresh storage, or with
  /// in_place in chol_'s (which then no longer holds the earlier factor when this throws).
  void refit(Observations obs, double start_jitter, bool in_place = false);
  /// Recomputes in chol_ the factor that the last refit computed there (refit_storage_), with the
  /// current hyperparameters and jitter: the same arithmetic on the same data, so the same bits.
  void recompute_factor();
  bool try_incremental(Observations& obs, Eigen::Index obs_begin);
  void condition(const Observations& o);
  /// A warning when observations [obs_begin, n) of `all` share a point (within 1e-9 length
  /// scales) with observations whose values differ by more than their value noise explains; empty
  /// otherwise.
  std::string conflict_warning(const Observations& all, Eigen::Index obs_begin) const;

  Kernel kernel_;
  double bias_;
  std::shared_ptr<const Potential> prior_;
  int dim_ = 0;
  exact_gp::Scales scales_;
  double jitter_ = 0.0;

  Observations obs_;
  std::vector<Eigen::Index> offset_;  ///< first unknown of each observation, plus n_u at the end
  Eigen::Index n_u_ = 0;
  FactorStorage chol_;  ///< lower factor in the top-left n_u x n_u corner; capacity = rows()
  /// chol_'s storage when a refit computed the factor in it, null once an incremental add changed
  /// it (or in a copy): set_hyperparameters refits in place only there.
  const double* refit_storage_ = nullptr;
  Eigen::VectorXd resid_;  ///< y - m(X) per unknown
  Eigen::VectorXd w_;      ///< L^-1 resid
  Eigen::VectorXd alpha_;  ///< L^-T w

  exact_gp::MeanWeights weights_;  ///< alpha laid out for the streamed prediction
  mutable std::vector<std::string> warnings_;
};

/// Whether factors from 32 MiB up are assembled with the kernel's vectorised radial functions
/// (on by default) rather than the scalar ones that smaller factors use; returns the setting it
/// replaces. For benchmarks: the scalar assembly is the vectorised one's baseline.
bool set_vector_radial_assembly(bool on);

}  // namespace gpis_grasp::gpis
