#pragma once
/// @file What Gpis and SparseGpis share: their hyperparameters and predictions, and the parts of
/// an exact GP posterior that Gpis and every expert of SparseGpis compute alike: the checks of the
/// prior mean and the hyperparameters, the observations an add() conditions on, the noisy diagonal
/// and the residual targets, the Cholesky factorisation's jitter escalation, the weights laid out
/// for the streamed mean and the mean's data term at one query, a query's cross-covariance column
/// for the variance, and the prediction's output arrays.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/arrays.hpp"
#include "gpis/kernel.hpp"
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

namespace exact_gp {

using Eigen::Index;

/// A new Cholesky pivot whose square is below this fraction of its unknown's noisy prior
/// variance means the new unknown is (numerically) determined by the old ones: duplicate points
/// with little noise. Jitter then starts at kJitterStart and grows tenfold up to kJitterMax (7
/// tries at most).
constexpr double kPivotTolerance = 1e-12;
constexpr double kJitterStart = 1e-10;
constexpr double kJitterMax = 1e-4;
/// Below this many point pairs (query-observation, or observation-observation when assembling) a
/// loop runs on the calling thread: on a shared 2-core machine waking a team costs more than
/// small loops gain, and idle team threads compete with OpenBLAS's own.
constexpr Index kParallelPairs = 1 << 16;

/// A value for a message, readable at any magnitude: "1e-10", "0.0001", "2.5".
inline std::string readable(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

/// Per-thread scratch of `arrays` arrays of `stride(n)` doubles each, the first at a 64-byte
/// boundary, grown on demand and then reused, so the control loop's calls allocate nothing once
/// warm. The alignment is part of the result: Eigen's vectorised sums peel off the elements
/// before the first aligned packet, so a buffer that lands at another address mod 32 (malloc
/// differs from run to run) sums in another order and changes the last bits of f, grad f and the
/// Hessian, enough to change a closed-loop grasp. Every array starts on a 64-byte boundary.
struct Workspace {
  std::vector<double> buf;
  static Index stride(Index n) { return (n + 7) & ~Index(7); }
  double* get(Index n, int arrays) {
    const std::size_t need = static_cast<std::size_t>(stride(n)) * arrays + 8;
    if (buf.size() < need) buf.resize(need);
    const auto addr = reinterpret_cast<std::uintptr_t>(buf.data());
    return buf.data() + ((64 - addr % 64) % 64) / sizeof(double);
  }
};
inline Workspace& thread_workspace() {
  thread_local Workspace ws;
  return ws;
}

/// The GP's dimension from its prior mean (0 for the constant bias: fixed by the first
/// observations). Throws std::invalid_argument for a bias that is not finite or beyond
/// +-kMaxMagnitude, or a prior mean of dim outside 1-3.
inline int prior_dimension(double bias, const Potential* prior_mean) {
  if (!std::isfinite(bias)) throw std::invalid_argument("prior_mean (bias) must be finite");
  if (std::abs(bias) > kMaxMagnitude) {
    throw std::invalid_argument("prior_mean (bias) " + readable(bias) +
                                " is beyond +-1e150: the GP's weights would overflow");
  }
  if (!prior_mean) return 0;
  const int dim = prior_mean->dim();
  if (dim < 1 || dim > 3) {
    throw std::invalid_argument("prior_mean has dim " + std::to_string(dim) +
                                ", expected 1, 2 or 3");
  }
  return dim;
}

/// The prior mean m, grad m and its Hessian at n points of dimension d: the potential, or the
/// constant bias (gradient and Hessian 0). gradient and hessian may be null.
inline void evaluate_prior_mean(const Potential* prior_mean, double bias, int d, const double* x,
                                Index n, double* value, double* gradient, double* hessian) {
  if (prior_mean) {
    prior_mean->evaluate_into(x, n, value, gradient, hessian);
    return;
  }
  std::fill(value, value + n, bias);
  if (gradient) std::fill(gradient, gradient + n * d, 0.0);
  if (hessian) std::fill(hessian, hessian + n * d * d, 0.0);
}

/// The hyperparameters besides the kernel's: multipliers on the given noises, the normal scale.
struct Scales {
  double value_noise_scale = 1.0;
  double gradient_noise_scale = 1.0;
  double normal_scale = 1.0;
};

inline Hyperparameters hyperparameters_of(const Kernel& kernel, const Scales& s) {
  return {kernel.length_scale(), kernel.variance(), s.value_noise_scale, s.gradient_noise_scale,
          s.normal_scale};
}

/// Sets the kernel's parameters and the scales to h and calls refit(); when that throws, puts
/// the earlier ones back and rethrows, so that set_hyperparameters is atomic.
template <class Refit>
void assign_hyperparameters(const Hyperparameters& h, Kernel& kernel, Scales& scales,
                            const Refit& refit) {
  const Kernel old_kernel = kernel;
  const Scales old_scales = scales;
  kernel = kernel.with_parameters(h.length_scale, h.variance);
  scales = {h.value_noise_scale, h.gradient_noise_scale, h.normal_scale};
  try {
    refit();
  } catch (...) {
    kernel = old_kernel;
    scales = old_scales;
    throw;
  }
}

/// Throws std::invalid_argument unless h's noise and normal scales are positive and finite.
inline void check_scales(const Hyperparameters& h) {
  if (!(h.value_noise_scale > 0.0) || !std::isfinite(h.value_noise_scale)) {
    throw std::invalid_argument("value_noise_scale must be positive and finite");
  }
  if (!(h.gradient_noise_scale > 0.0) || !std::isfinite(h.gradient_noise_scale)) {
    throw std::invalid_argument("gradient_noise_scale must be positive and finite");
  }
  if (!(h.normal_scale > 0.0) || !std::isfinite(h.normal_scale)) {
    throw std::invalid_argument("normal_scale must be positive and finite");
  }
}

/// The prior variance of unknown `component` of an observation: k(0) for the value (0), -k'(0)
/// for a gradient component.
inline double prior_variance(const Kernel& kernel, int component) {
  const Radial g = kernel.radial(0.0);
  return component == 0 ? g.g0 : -g.g1;
}

/// The noise on the diagonal of observation i's unknown `component` (0 the value, 1 + b gradient
/// component b), the given variances times the hyperparameters' scales.
inline double diag_noise(const Observations& o, Index i, int component, const Hyperparameters& h) {
  if (component == 0) return h.value_noise_scale * o.value_noise(i) + o.input_noise(i);
  return h.gradient_noise_scale * o.gradient_noise(i, component - 1);
}

/// Observation i's targets minus the prior mean (m_value, m_grad): the value at r[0] and, with a
/// normal, normal_scale n - grad m at r[1..d] (r is left as it is there without one).
inline void residual_targets(const Observations& o, Index i, double m_value, const double* m_grad,
                             double normal_scale, double* r) {
  r[0] = o.values(i) - m_value;
  if (o.has_normal(i)) {
    for (Index b = 0; b < o.points.cols(); ++b)
      r[1 + b] = normal_scale * o.normals(i, b) - m_grad[b];
  }
}

/// add()'s arguments as observations (checked; normals normalised), with the first-order input
/// noise of point_covariance about the normal or, without one, the current posterior mean
/// gradient of `gp` (of dimension dim; 0 for an empty GP with a constant prior, where the input
/// noise then vanishes). Precondition: check_observation_points passed; at least one point.
inline Observations observations_to_add(const Potential& gp, int dim, const PointsRef& points,
                                        const std::optional<RowMatrixXd>& normals,
                                        const std::optional<Eigen::VectorXd>& values,
                                        const Eigen::VectorXd& value_noise,
                                        const RowMatrixXd& gradient_noise,
                                        const std::optional<RowMatrixXd>& point_covariance) {
  const Index k = points.rows();
  const Index d = points.cols();
  Observations o = make_observations(points, normals, values, value_noise, gradient_noise);
  if (point_covariance) {
    check_point_covariance(*point_covariance, k, d);
    RowMatrixXd g = o.normals;
    if (!normals && dim != 0) {
      Eigen::VectorXd tmp(k);
      const RowMatrixXd pts = o.points;
      gp.evaluate_into(pts.data(), k, tmp.data(), g.data(), nullptr);
    }
    o.input_noise = input_noise_variance(*point_covariance, g);
  }
  return o;
}

/// Offsets of each observation's first unknown (1 + d with a normal, else 1) for observations
/// `members` of o (all of them when null), plus the total at the end.
inline std::vector<Index> unknown_offsets(const Observations& o,
                                          const std::vector<Index>* members) {
  const Index n = members ? static_cast<Index>(members->size()) : o.points.rows();
  const Index d = o.points.cols();
  std::vector<Index> off(n + 1, 0);
  for (Index i = 0; i < n; ++i) {
    off[i + 1] = off[i] + 1 + (o.has_normal(members ? (*members)[i] : i) ? d : 0);
  }
  return off;
}

/// True when every pivot L(u, u), u in [u0, u1), keeps at least kPivotTolerance of its unknown's
/// variance diag(u - u0): the new unknowns are not (numerically) copies of earlier ones.
template <class Matrix>
bool pivots_ok(const Matrix& L, Index u0, Index u1, const Eigen::VectorXd& diag) {
  for (Index u = u0; u < u1; ++u) {
    const double p = L(u, u);
    if (!std::isfinite(p) || p * p < kPivotTolerance * diag(u - u0)) return false;
  }
  return true;
}

/// Calls factor(jitter) with jitter from start_jitter up (0, then kJitterStart, then tenfold)
/// until it returns true, and returns that jitter; beyond kJitterMax throws std::runtime_error
/// saying that `matrix` ("the Gram matrix") is not positive definite.
template <class Factor>
double factor_with_jitter(double start_jitter, const char* matrix, const Factor& factor) {
  double jitter = start_jitter;
  while (!factor(jitter)) {
    jitter = jitter == 0.0 ? kJitterStart : jitter * 10.0;
    if (jitter > kJitterMax * 1.0001) {
      throw std::runtime_error(std::string(matrix) +
                               " is not positive definite even with diagonal jitter " +
                               readable(kJitterMax) +
                               " x prior variance: look for duplicate points with conflicting "
                               "values or normals and zero noise");
    }
  }
  return jitter;
}

/// The warning for a factorisation that needed jitter: "<matrix> is near-singular ...".
inline std::string jitter_warning(const std::string& matrix, double jitter) {
  return matrix +
         " is near-singular (duplicate or near-duplicate observations with little noise); added "
         "diagonal jitter " +
         readable(jitter) + " x prior variance";
}

/// Throws std::runtime_error when the weights alpha overflowed.
inline void check_weights(const Eigen::VectorXd& alpha) {
  if (!alpha.allFinite()) {
    throw std::runtime_error(
        "the GP's weights overflow: the observations' values (or the prior mean at them) are too "
        "large for the kernel and noise");
  }
}

/// The weights alpha = (K + Sigma)^-1 (y - m(X)) as the streamed mean reads them: per
/// observation its coordinates (one array per axis), its value weight and its gradient weights
/// (zero without a normal).
struct MeanWeights {
  Eigen::MatrixXd points;  ///< (n, d)
  Eigen::VectorXd value;   ///< (n,)
  Eigen::MatrixXd grad;    ///< (n, d)
  bool has_gradient = false;  ///< some observation has a normal (grad is not all zero)
  std::size_t bytes() const {
    return sizeof(double) * (points.size() + value.size() + grad.size());
  }
};

/// alpha (laid out by `offset`) of observations `members` of o (all of them when null).
inline MeanWeights mean_weights(const Observations& o, const std::vector<Index>* members,
                                const std::vector<Index>& offset, const Eigen::VectorXd& alpha) {
  const Index n = members ? static_cast<Index>(members->size()) : o.points.rows();
  const int d = static_cast<int>(o.points.cols());
  MeanWeights w;
  if (members) {
    w.points.resize(n, d);
    for (Index k = 0; k < n; ++k) w.points.row(k) = o.points.row((*members)[k]);
  } else {
    w.points = o.points;
  }
  w.value.resize(n);
  w.grad.setZero(n, d);
  for (Index k = 0; k < n; ++k) {
    w.value(k) = alpha(offset[k]);
    if (o.has_normal(members ? (*members)[k] : k)) {
      for (int b = 0; b < d; ++b) w.grad(k, b) = alpha(offset[k] + 1 + b);
      w.has_gradient = true;
    }
  }
  return w;
}

/// Scratch arrays (of Workspace::stride(n) doubles) that add_data_term needs in dimension d.
constexpr int data_term_arrays(int d) { return d + 8; }

/// Adds the data part k_*^T alpha of the posterior mean (R&W (2006) eq. 2.25) at query q to
/// *value, and its gradient (d) and Hessian (d x d, row-major) to gradient and hessian when they
/// are not null. With D = q - X (per axis), s = alpha_grad . D and the kernel's radial functions:
///   mean    += sum_j g0 a_v - g1 s
///   grad_c  += sum_j (g1 a_v - g2 s) D_c - g1 a_g,c
///   hess_ce += sum_j delta_ce (g1 a_v - g2 s) + (g2 a_v - g3 s) D_c D_e
///              - g2 (a_g,c D_e + a_g,e D_c)
/// scratch: data_term_arrays(d) arrays of Workspace::stride(n), the first 64-byte aligned.
inline void add_data_term(const Kernel& kernel, const MeanWeights& w, const double* q,
                          double* scratch, double* value, double* gradient, double* hessian) {
  const Index n = w.points.rows();
  const int d = static_cast<int>(w.points.cols());
  const Index ns = Workspace::stride(n);
  using Arr = Eigen::Map<Eigen::ArrayXd>;
  using CArr = Eigen::Map<const Eigen::ArrayXd>;
  // scratch layout: D (d arrays), r2, g0, g1, g2, g3, s, u, t, each ns doubles
  Arr r2(scratch + d * ns, n), g0(scratch + (d + 1) * ns, n), g1(scratch + (d + 2) * ns, n),
      g2(scratch + (d + 3) * ns, n), g3(scratch + (d + 4) * ns, n), s(scratch + (d + 5) * ns, n),
      u(scratch + (d + 6) * ns, n), t(scratch + (d + 7) * ns, n);
  const CArr av(w.value.data(), n);
  if (gradient == nullptr && hessian == nullptr && !w.has_gradient) {
    // The value alone of a GP without gradient observations: s = 0, so the sum below reduces
    // to that of g0 a_v, in a third of the passes (the same terms, summed to rounding: the
    // compiler may vectorise and fuse the two sums differently).
    if (d == 3) {  // one pass, the same sums in the same order
      const double *x = w.points.col(0).data(), *y = w.points.col(1).data(),
                   *z = w.points.col(2).data();
      for (Index j = 0; j < n; ++j) {
        const double a = q[0] - x[j], b = q[1] - y[j], c = q[2] - z[j];
        r2[j] = a * a + b * b + c * c;
      }
    } else {
      r2.setZero();
      for (int c = 0; c < d; ++c) r2 += (q[c] - w.points.col(c).array()).square();
    }
    if (r2.minCoeff() > kernel.far_squared_distance()) return;
    kernel.radial_value(r2.data(), n, g0.data(), g1.data(), g2.data());
    *value += (g0 * av).sum();
    return;
  }
  r2.setZero();
  s.setZero();
  for (int c = 0; c < d; ++c) {
    Arr D(scratch + c * ns, n);
    D = q[c] - w.points.col(c).array();
    r2 += D.square();
    s += w.grad.col(c).array() * D;
  }
  // Far from every observation the data term is exactly 0; computing it would multiply those
  // zeros by s, which may overflow there (0 * inf).
  if (r2.minCoeff() > kernel.far_squared_distance()) return;
  kernel.radial(r2.data(), n, g0.data(), g1.data(), g2.data(), hessian ? g3.data() : nullptr);
  *value += (g0 * av - g1 * s).sum();
  if (gradient == nullptr && hessian == nullptr) return;
  u = g1 * av - g2 * s;
  if (gradient) {
    for (int c = 0; c < d; ++c) {
      const Arr D(scratch + c * ns, n);
      gradient[c] += (u * D - g1 * w.grad.col(c).array()).sum();
    }
  }
  if (hessian) {
    t = g2 * av - g3 * s;
    const double usum = u.sum();
    for (int c = 0; c < d; ++c) {
      const Arr Dc(scratch + c * ns, n);
      for (int e = c; e < d; ++e) {
        const Arr De(scratch + e * ns, n);
        double h =
            (t * Dc * De - g2 * (w.grad.col(c).array() * De + w.grad.col(e).array() * Dc)).sum();
        if (c == e) h += usum;
        hessian[c * d + e] += h;
        if (e != c) hessian[e * d + c] += h;
      }
    }
  }
}

/// The cross-covariance k_* between query q and the unknowns of observations at rows j of
/// `points` (their unknowns laid out by `offset`; a gradient observation where an observation
/// has more than one unknown), written into column (zero where nothing is written).
template <class Points>
void cross_covariance(const Kernel& kernel, const double* q, const Points& points,
                      const std::vector<Index>& offset, double* column) {
  const Index n = points.rows();
  const int d = static_cast<int>(points.cols());
  for (Index j = 0; j < n; ++j) {
    double dv[3];
    double r2 = 0.0;
    for (int c = 0; c < d; ++c) {
      dv[c] = q[c] - points(j, c);
      r2 += dv[c] * dv[c];
    }
    const Radial g = kernel.radial(r2);
    const Index o = offset[j];
    column[o] = g.g0;
    if (offset[j + 1] - o > 1) {
      for (int b = 0; b < d; ++b) column[o + 1 + b] = -g.g1 * dv[b];
    }
  }
}

/// Throws std::invalid_argument for a GP without a dimension yet (no observations, no prior
/// mean potential), which cannot predict.
inline void require_dimension(int dim) {
  if (dim == 0) {
    throw std::invalid_argument(
        "this GPIS has no observations and no prior-mean potential, so its dimension is unknown; "
        "add observations first");
  }
}

/// The prediction's mean and, when asked, its gradient and Hessian at m queries x (m, d), from
/// gp's evaluate_into; the variance is left empty.
inline Prediction mean_prediction(const Potential& gp, const double* x, Index m, bool gradient,
                                  bool hessian) {
  const int d = gp.dim();
  Prediction p;
  p.mean.resize(m);
  if (gradient) p.gradient.resize(m, d);
  if (hessian) p.hessian.resize(m, d * d);
  gp.evaluate_into(x, m, p.mean.data(), gradient ? p.gradient.data() : nullptr,
                   hessian ? p.hessian.data() : nullptr);
  return p;
}

}  // namespace exact_gp
}  // namespace gpis_grasp::gpis
