#include "gpis/gpis.hpp"

#include <omp.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <system_error>
#include <thread>
#include <utility>

#include "gpis/exact_gp.hpp"
#include "gpis/linalg.hpp"
#include "gpis/memory.hpp"

namespace gpis_grasp::gpis {
namespace {

using Eigen::Index;
using exact_gp::kJitterStart;
using exact_gp::kParallelPairs;
using exact_gp::readable;
using exact_gp::thread_workspace;
using exact_gp::Workspace;

/// Throws unless every coordinate of points is within the kernel's range (Kernel::max_coordinate).
void check_kernel_range(const Kernel& kernel, const PointsRef& points, const char* name) {
  const double limit = kernel.max_coordinate();
  if (points.size() == 0 || std::isinf(limit)) return;
  const double largest = points.cwiseAbs().maxCoeff();
  if (largest > limit) {
    throw std::invalid_argument(
        std::string(name) + " holds a coordinate of magnitude " + readable(largest) + ", beyond " +
        readable(limit) + " (1e49 x the " + kernel.name() + " radius): its r^3 would overflow");
  }
}

/// The thin-plate kernel is a covariance only for points closer than its radius R: new points
/// (rows of `points`) must be within R of each other and of the observations already held.
void check_kernel_support(const Kernel& kernel, const RowMatrixXd& held, const PointsRef& points) {
  if (kernel.type() != Kernel::Type::ThinPlate || points.rows() == 0) return;
  const double radius = kernel.length_scale();
  const double limit2 = radius * radius * (1.0 + 1e-12);
  for (Index i = 0; i < points.rows(); ++i) {
    auto report = [&](double dist2, const std::string& other) {
      throw std::invalid_argument(
          "points[" + std::to_string(i) + "] is " + readable(std::sqrt(dist2)) + " from " + other +
          ", beyond the ThinPlate radius " + readable(radius) +
          ": the kernel is a covariance only for points within its radius (choose a radius of at "
          "least the data's diameter)");
    };
    for (Index j = 0; j < held.rows(); ++j) {
      const double dist2 = (points.row(i) - held.row(j)).squaredNorm();
      if (dist2 > limit2) report(dist2, "observation " + std::to_string(j));
    }
    for (Index j = 0; j < i; ++j) {
      const double dist2 = (points.row(i) - points.row(j)).squaredNorm();
      if (dist2 > limit2) report(dist2, "points[" + std::to_string(j) + "]");
    }
  }
}

}  // namespace

Gpis::Gpis(const Kernel& kernel, double bias, std::shared_ptr<const Potential> prior_mean)
    : kernel_(kernel),
      bias_(bias),
      prior_(std::move(prior_mean)),
      dim_(exact_gp::prior_dimension(bias, prior_.get())) {
  offset_.push_back(0);
}

void Gpis::evaluate_into(const double* x, Index n, double* value, double* gradient,
                         double* hessian) const {
  exact_gp::evaluate_prior_mean(prior_.get(), bias_, dim_, x, n, value, gradient, hessian);
  data_term(x, n, value, gradient, hessian);
}

// Adds the data part of the posterior mean and its derivatives at m queries
// (exact_gp::add_data_term), in parallel for many query-observation pairs.
void Gpis::data_term(const double* x, Index m, double* value, double* gradient,
                     double* hessian) const {
  const Index n = num_observations();
  if (n == 0 || m == 0) return;
  const int d = dim_;
  auto one_query = [&](Index i, double* scratch) {
    exact_gp::add_data_term(kernel_, weights_, x + i * d, scratch, value + i,
                            gradient ? gradient + i * d : nullptr,
                            hessian ? hessian + i * d * d : nullptr);
  };
  const int arrays = exact_gp::data_term_arrays(d);
  if (m * n < kParallelPairs) {
    double* scratch = thread_workspace().get(n, arrays);
    for (Index i = 0; i < m; ++i) one_query(i, scratch);
    return;
  }
#pragma omp parallel
  {
    double* scratch = thread_workspace().get(n, arrays);
#pragma omp for schedule(static)
    for (Index i = 0; i < m; ++i) one_query(i, scratch);
  }
}

Prediction Gpis::predict(const PointsRef& queries, bool gradient, bool hessian,
                         bool variance) const {
  exact_gp::require_dimension(dim_);
  const Index m = queries.rows();
  const int d = dim_;
  if (queries.cols() != d) check_points(queries, d, "queries");
  // Refused before anything is allocated, or read: the results, a dense copy of strided queries,
  // and for the variance blocks of B queries against all n_u unknowns, B as large as memory allows
  // up to the block size that keeps dtrsm efficient.
  const Index n = num_observations();
  const double results = 8.0 * double(m) *
                         (1.0 + (gradient ? d : 0) + (hessian ? d * d : 0) + (variance ? 1 : 0) +
                          (m > 1 && queries.outerStride() != d ? d : 0));
  Index B = 0;
  if (variance && n > 0 && m > 0) {
    B = std::min(m, std::max<Index>(16, std::min<Index>(2048, (Index(1) << 24) / (n_u_ + 1))));
  }
  const std::size_t avail = memory_for(results + 8.0 * double(n_u_) * double(B));
  if (B > 0) {
    // With little memory to spare, smaller blocks (down to one query) rather than a refusal.
    const double spare = static_cast<double>(avail) - results;
    if (spare < 8.0 * double(n_u_) * double(B)) {
      B = std::max<Index>(1, static_cast<Index>(std::max(spare, 0.0) / (8.0 * double(n_u_))));
    }
  }
  const double needed = results + 8.0 * double(n_u_) * double(B);
  require_memory(needed, avail,
                 "predicting at " + std::to_string(m) + " queries against " + std::to_string(n_u_) +
                     " unknowns",
                 "predict in batches of fewer queries");
  check_points(queries, d, "queries");
  check_kernel_range(kernel_, queries, "queries");
  RowMatrixXd storage;
  const double* x = dense_rows(queries, storage);
  Prediction p = exact_gp::mean_prediction(*this, x, m, gradient, hessian);

  if (variance) {
    const double prior_var = kernel_.radial(0.0).g0;
    p.variance.setConstant(m, prior_var);
    if (n > 0) {
      // R&W (2006) eq. 2.26: V = k(x, x) - v^T v, v = L^-1 k_*, in blocks of B queries so that
      // memory stays O(n_u B).
      Eigen::MatrixXd Ks;
      for (Index q0 = 0; q0 < m; q0 += B) {
        const Index nb = std::min(B, m - q0);
        Ks.setZero(n_u_, nb);
        const bool par = nb * n >= kParallelPairs;
#pragma omp parallel for schedule(static) if (par)
        for (Index k = 0; k < nb; ++k) {
          exact_gp::cross_covariance(kernel_, x + (q0 + k) * d, obs_.points, offset_,
                                     Ks.col(k).data());
        }
        linalg::solve_lower(
            {const_cast<double*>(chol_.data()), int(n_u_), int(n_u_), int(chol_.rows())},
            linalg::block_of(Ks, int(n_u_), int(nb)), false);
        for (Index k = 0; k < nb; ++k) {
          p.variance(q0 + k) = std::clamp(prior_var - Ks.col(k).squaredNorm(), 0.0, prior_var);
        }
      }
    }
  }
  return p;
}

namespace {

/// Runs body(begin, end) over chunks of `chunk` indices of [0, n), handed out in order, on
/// `threads` threads (the calling one among them). Plain threads, not an OpenMP team, for work that
/// OpenBLAS follows: libgomp's team keeps spinning for milliseconds after its loop (its default
/// wait policy), on the cores that the factorisation needs next.
template <class Body>
void run_chunks(Index n, Index chunk, int threads, const Body& body) {
  std::atomic<Index> next{0};
  auto work = [&] {
    for (Index b = next.fetch_add(chunk); b < n; b = next.fetch_add(chunk)) {
      body(b, std::min(n, b + chunk));
    }
  };
  std::vector<std::thread> team;
  for (int t = 1; t < threads; ++t) {
    try {
      team.emplace_back(work);
    } catch (const std::system_error&) {
      break;  // no more threads to be had: the others share the work
    }
  }
  work();
  for (std::thread& t : team) t.join();
}

/// Writes a, b, c, e to p[0..3]; with `stream`, past the caches where p is 16-byte aligned.
inline void store4(double* p, double a, double b, double c, double e, bool stream) {
#if defined(__SSE2__)
  if (stream && (reinterpret_cast<std::uintptr_t>(p) & 15) == 0) {
    _mm_stream_pd(p, _mm_set_pd(b, a));
    _mm_stream_pd(p + 2, _mm_set_pd(e, c));
    return;
  }
#endif
  p[0] = a;
  p[1] = b;
  p[2] = c;
  p[3] = e;
}

/// The 4 x 4 block of a pair of 3-D observations with normals at out (leading dimension ld):
/// covariance_block's expressions for the common case, written here where the compiler sees the
/// block's shape (the same operations, so the same bits).
inline void store_gradient_pair(double* out, Index ld, const Radial& g, const double* dv,
                                bool stream) {
  store4(out, g.g0, g.g1 * dv[0], g.g1 * dv[1], g.g1 * dv[2], stream);
  for (int b = 0; b < 3; ++b) {
    store4(out + (1 + b) * ld, -g.g1 * dv[b], -((0 == b ? g.g1 : 0.0) + g.g2 * dv[0] * dv[b]),
           -((1 == b ? g.g1 : 0.0) + g.g2 * dv[1] * dv[b]),
           -((2 == b ? g.g1 : 0.0) + g.g2 * dv[2] * dv[b]), stream);
  }
}

/// Bytes of a cap x cap factor storage.
double storage_bytes(Index cap) { return 8.0 * double(cap) * double(cap); }

/// Whether a factor storage of capacity cap is a large one (kRecycledBytes or more): larger than
/// the caches, recycled when freed.
bool large_factor(Index cap) { return storage_bytes(cap) >= static_cast<double>(kRecycledBytes); }

/// set_vector_radial_assembly()'s setting.
std::atomic<bool>& vector_radial_assembly() {
  static std::atomic<bool> on{true};
  return on;
}

/// Fills the lower block triangle of K (column-major, leading dimension ld) at absolute unknown
/// indices: rows of observations [obs_begin, n) against columns of observations [0, i], then adds
/// diag_extra(i, component) on the diagonal. Only what the factorisation reads is written, in
/// place. Column by column: the blocks of one column observation lie one below the other, so the
/// writes stream through whole cache lines (row by row they would straddle 1 + d columns a leading
/// dimension apart, filling each cache line half at a time). With `stream` (a whole matrix, whose
/// columns are written from top to bottom) the 4 x 4 blocks go past the caches: a matrix larger
/// than them is read back from memory by the factorisation anyway, and ordinary stores would first
/// read every line they fill (at 2000 unknowns the assembly took 2-3.5 ms against 1.6 ms for
/// writing its 16 MB once).
/// In a large factor (large_factor(ld)) the radial functions come from the kernel's vectorised
/// radial(), kRadialBatch rows of a column at a time: a scalar exp per pair made most of the
/// assembly's time there (bench_gpis.py, "vectorised / scalar kernel"). Smaller factors keep the
/// scalar radial() (set_vector_radial_assembly(false) gives it to all), whose bits the simulated
/// grasps' GPs were measured with (those grasps are chaotic); the two agree to the vectorised
/// exp's rounding.
template <class DiagExtra>
void assemble_lower(const Kernel& kernel, const Observations& o, const std::vector<Index>& off,
                    Index obs_begin, double* K, Index ld, bool stream,
                    const DiagExtra& diag_extra) {
  const Index n = o.points.rows();
  const int d = static_cast<int>(o.points.cols());
  const Index k = n - obs_begin;
  const bool par = k * obs_begin + k * (k + 1) / 2 >= kParallelPairs;
  const bool vector_radial = large_factor(ld) && vector_radial_assembly().load();
  // One pair's block of column observation j at row observation i, dv = x_i - x_j.
  auto block = [&](Index i, bool grad_j, const Radial& g, const double* dv, double* column) {
    double* out = column + off[i];
    if (d == 3 && grad_j && o.has_normal(i)) {
      store_gradient_pair(out, ld, g, dv, stream);
    } else {
      covariance_block(g, dv, d, o.has_normal(i) != 0, grad_j, out, ld);
    }
  };
  auto columns = [&](Index j0, Index j1) {
    double dv[3];
    constexpr Index kRadialBatch = 256;
    double r2[kRadialBatch], g0[kRadialBatch], g1[kRadialBatch], g2[kRadialBatch];
    for (Index j = j0; j < j1; ++j) {
      const bool grad_j = o.has_normal(j) != 0;
      double* column = K + off[j] * ld;
      const Index i_first = std::max(j, obs_begin);
      if (vector_radial) {
        for (Index b0 = i_first; b0 < n; b0 += kRadialBatch) {
          const Index b1 = std::min(n, b0 + kRadialBatch);
          for (Index i = b0; i < b1; ++i) {
            double s = 0.0;
            for (int c = 0; c < d; ++c) {
              const double t = o.points(i, c) - o.points(j, c);
              s += t * t;
            }
            r2[i - b0] = s;
          }
          kernel.radial(r2, b1 - b0, g0, g1, g2, nullptr);
          for (Index i = b0; i < b1; ++i) {
            for (int c = 0; c < d; ++c) dv[c] = o.points(i, c) - o.points(j, c);
            block(i, grad_j, Radial{g0[i - b0], g1[i - b0], g2[i - b0], 0.0}, dv, column);
          }
        }
      } else {
        for (Index i = i_first; i < n; ++i) {
          double s = 0.0;
          for (int c = 0; c < d; ++c) {
            dv[c] = o.points(i, c) - o.points(j, c);
            s += dv[c] * dv[c];
          }
          block(i, grad_j, kernel.radial(s), dv, column);
        }
      }
      if (j >= obs_begin) {
        for (Index u = off[j]; u < off[j + 1]; ++u) K[u + u * ld] += diag_extra(j, int(u - off[j]));
      }
    }
#if defined(__SSE2__)
    if (stream) _mm_sfence();  // the streamed stores visible before the factorisation reads them
#endif
  };
  // Columns hold from k (old observations) down to 1 block: small chunks balance that. Inside an
  // OpenMP parallel region the caller's threads are busy already, as OpenMP's own nesting assumes.
  run_chunks(n, 8, par && !omp_in_parallel() ? omp_get_max_threads() : 1, columns);
}

/// "30000 observations with normals need 120000 unknowns", for messages about the factor's size.
std::string unknowns_phrase(const Observations& o, Index nu) {
  const Index n = o.points.rows();
  const Index with = o.has_normal.count();
  const std::string obs = std::to_string(n) + (n == 1 ? " observation" : " observations");
  std::string which;
  if (with == n) {
    which = " with normals";
  } else if (with == 0) {
    which = " without normals";
  } else {
    which = " (" + std::to_string(with) + " with normals)";
  }
  return obs + which + " need " + std::to_string(nu) + " unknowns";
}

constexpr const char* kFewerPoints = "use fewer points or a sparse GPIS";

/// Rows (= columns) of the factor storage for nu unknowns beside `workspace` bytes: nu plus 25 %
/// headroom, so that a stream of incremental adds copies the factor rarely, less headroom where
/// the memory available does not hold it. Throws InsufficientMemory, naming `what`, when nu
/// unknowns do not fit.
Index factor_capacity(Index nu, double workspace, const std::string& what) {
  const Index want = nu + std::max<Index>(64, nu / 4);
  const std::size_t avail = memory_for(storage_bytes(want) + workspace);
  require_memory(storage_bytes(nu) + workspace, avail, what, kFewerPoints);
  if (storage_bytes(want) + workspace <= static_cast<double>(avail)) return want;
  const auto fits = static_cast<Index>(std::sqrt((static_cast<double>(avail) - workspace) / 8.0));
  return std::clamp(fits, nu, want);
}

/// Whether a refit of nu unknowns in storage of capacity cap computes w = L^-1 r within the
/// factorisation: the residuals r appended as row nu of the matrix make row nu of its factor w^T
/// (the Cholesky factor of [K, r; r^T, c] is [L, 0; w^T, sqrt(c - w^T w)]), which saves the
/// separate forward solve, a pass over the factor (1-3 % of a fit). Only for factors from
/// kRecycledBytes up (over 1600 unknowns): the summation order differs from dtrsv's in the last
/// bits, and the smaller GPs of the simulated grasps, which are chaotic, keep dtrsv's.
bool folds_residuals(Index nu, Index cap) { return cap > nu && large_factor(cap); }

/// Writes r^T as row nu of the lower triangle (columns 0..nu-1) and a corner c so large that
/// c - w^T w is c: the last pivot is positive whatever w is, and stays far from overflow.
void append_residual_row(const Eigen::VectorXd& r, Index nu, double* K, Index ld) {
  for (Index u = 0; u < nu; ++u) K[nu + u * ld] = r(u);
  K[nu + nu * ld] = 1e200;
}

}  // namespace

Eigen::VectorXd Gpis::residuals(const Observations& obs, const std::vector<Index>& off,
                                Index obs_begin) const {
  const Index n = obs.points.rows();
  const Index k = n - obs_begin;
  const int d = static_cast<int>(obs.points.cols());
  Eigen::VectorXd m_value(k);
  RowMatrixXd m_grad(k, d);
  exact_gp::evaluate_prior_mean(prior_.get(), bias_, d, obs.points.data() + obs_begin * d, k,
                                m_value.data(), m_grad.data(), nullptr);
  Eigen::VectorXd r(off[n] - off[obs_begin]);
  for (Index i = obs_begin; i < n; ++i) {
    exact_gp::residual_targets(obs, i, m_value(i - obs_begin), m_grad.row(i - obs_begin).data(),
                               scales_.normal_scale, r.data() + off[i] - off[obs_begin]);
  }
  return r;
}

void Gpis::refit(Observations obs, double start_jitter, bool in_place) {
  const std::vector<Index> off = exact_gp::unknown_offsets(obs, nullptr);
  const Index nu = off.back();
  // Beside the factor: the diagonal, residuals, w and alpha (n_u each) and the prediction arrays.
  const double workspace = 8.0 * (4.0 * double(nu) + 2.0 * double(obs.points.size()));
  FactorStorage fresh;
  if (in_place) {
    require_memory(workspace, memory_for(workspace),
                   "refitting " + std::to_string(nu) + " unknowns in place", kFewerPoints);
  } else {
    const Index cap =
        factor_capacity(nu, workspace, unknowns_phrase(obs, nu) + ": the Gram factor");
    fresh = FactorStorage(cap);
  }
  FactorStorage& L = in_place ? chol_ : fresh;
  const Index cap = L.rows();
  // Everything that may throw before the factor is written comes first.
  Eigen::VectorXd resid = residuals(obs, off, 0);
  Eigen::VectorXd diag(nu);
  const Hyperparameters h = hyperparameters();
  const bool folded = folds_residuals(nu, cap);
  // Streamed stores only into a matrix larger than the caches (which the factorisation reads back
  // from memory anyway) and into pages mapped already: a fresh page's first write faults it in
  // and the kernel zeroes it through the caches, where ordinary stores then find it (at 2000
  // unknowns streaming made fits into fresh storage 1.38-1.40 times the factorisation, against
  // 1.28-1.32).
  const bool stream = (in_place || L.recycled()) && large_factor(cap);
  const double jitter =
      exact_gp::factor_with_jitter(start_jitter, "the Gram matrix", [&](double j) {
        assemble_lower(kernel_, obs, off, 0, L.data(), cap, stream, [&](Index i, int comp) {
          return exact_gp::diag_noise(obs, i, comp, h) +
                 j * exact_gp::prior_variance(kernel_, comp);
        });
        if (folded) append_residual_row(resid, nu, L.data(), cap);
        diag = L.matrix().diagonal().head(nu);
        const int info =
            linalg::cholesky_lower({L.data(), int(nu + folded), int(nu + folded), int(cap)});
        return info == 0 && exact_gp::pivots_ok(L.matrix(), 0, nu, diag);
      });
  const linalg::Block Lb{L.data(), int(nu), int(nu), int(cap)};
  Eigen::VectorXd w;
  if (folded) {
    w = L.matrix().row(nu).head(nu).transpose();
  } else {
    w = resid;
    linalg::solve_lower(Lb, {w.data(), int(nu), 1, int(std::max<Index>(nu, 1))}, false);
  }
  Eigen::VectorXd alpha = w;
  linalg::solve_lower(Lb, {alpha.data(), int(nu), 1, int(std::max<Index>(nu, 1))}, true);
  exact_gp::check_weights(alpha);

  // An incremental add that fell back to a refit starts above the jitter the GP had: that rise is
  // reported too.
  if (jitter > start_jitter || jitter > jitter_) {
    warnings_.push_back(exact_gp::jitter_warning("GPIS: the Gram matrix", jitter));
  }

  dim_ = static_cast<int>(obs.points.cols());
  obs_ = std::move(obs);
  offset_ = off;
  n_u_ = nu;
  if (!in_place) chol_ = std::move(fresh);
  refit_storage_ = chol_.data();
  resid_ = std::move(resid);
  w_ = std::move(w);
  alpha_ = std::move(alpha);
  jitter_ = jitter;
  weights_ = exact_gp::mean_weights(obs_, nullptr, offset_, alpha_);
}

void Gpis::recompute_factor() {
  const Index cap = chol_.rows();
  const Hyperparameters h = hyperparameters();
  const bool folded = folds_residuals(n_u_, cap);
  const bool stream = large_factor(cap);  // in place: its pages are mapped
  assemble_lower(kernel_, obs_, offset_, 0, chol_.data(), cap, stream, [&](Index i, int comp) {
    return exact_gp::diag_noise(obs_, i, comp, h) +
           jitter_ * exact_gp::prior_variance(kernel_, comp);
  });
  // Factorised as the refit did, with the residual row where it had one: the same bits.
  if (folded) append_residual_row(resid_, n_u_, chol_.data(), cap);
  linalg::cholesky_lower({chol_.data(), int(n_u_ + folded), int(n_u_ + folded), int(cap)});
}

bool Gpis::try_incremental(Observations& obs, Index obs_begin) {
  const std::vector<Index> off = exact_gp::unknown_offsets(obs, nullptr);
  const Index n0 = n_u_;
  const Index nu = off.back();
  const Index m = nu - n0;
  // Workspace: the transposed copy of the new rows (solve_lower_right_transpose), residuals, w,
  // alpha and the diagonal.
  const double workspace = 8.0 * (double(m) * double(n0) + 4.0 * double(nu));
  if (nu > chol_.rows()) {
    // Grow the storage with headroom, so that a stream of touches copies the factor rarely.
    const Index cap = factor_capacity(
        nu, workspace,
        unknowns_phrase(obs, nu) + ": the Gram factor, grown beside the current one,");
    FactorStorage grown(cap);
    grown.matrix().topLeftCorner(n0, n0).triangularView<Eigen::Lower>() =
        chol_.matrix().topLeftCorner(n0, n0).triangularView<Eigen::Lower>();
    chol_.swap(grown);
    refit_storage_ = nullptr;
  } else {
    require_memory(workspace, memory_for(workspace),
                   "adding " + std::to_string(obs.points.rows() - obs_begin) +
                       " observations to a GPIS of " + std::to_string(n0) + " unknowns",
                   "add fewer points at a time");
  }
  const int ld = static_cast<int>(chol_.rows());
  // Rows of the new unknowns: [K21 K22]; the old factor L11 is not touched, so a failure below
  // leaves the GP as it was.
  const Hyperparameters h = hyperparameters();
  assemble_lower(kernel_, obs, off, obs_begin, chol_.data(), ld, false, [&](Index i, int comp) {
    return exact_gp::diag_noise(obs, i, comp, h) +
           jitter_ * exact_gp::prior_variance(kernel_, comp);
  });
  const Eigen::VectorXd diag = chol_.matrix().diagonal().segment(n0, m);
  double* L11 = chol_.data();
  double* L21 = chol_.data() + n0;
  double* L22 = chol_.data() + n0 + n0 * ld;
  // L21 = K21 L11^-T; L22 L22^T = K22 - L21 L21^T. O(n0^2 m).
  linalg::solve_lower_right_transpose({L11, int(n0), int(n0), ld}, {L21, int(m), int(n0), ld});
  linalg::subtract_aat_lower({L21, int(m), int(n0), ld}, {L22, int(m), int(m), ld});
  if (linalg::cholesky_lower({L22, int(m), int(m), ld}) != 0) return false;
  if (!exact_gp::pivots_ok(chol_.matrix(), n0, nu, diag)) return false;

  // w2 = L22^-1 (r2 - L21 w1); alpha = L^-T w.
  Eigen::VectorXd resid(nu), w(nu);
  resid << resid_.head(n0), residuals(obs, off, obs_begin);
  w.head(n0) = w_.head(n0);
  w.tail(m) = resid.tail(m);
  linalg::subtract_ab({L21, int(m), int(n0), ld},
                      {w.data(), int(n0), 1, int(std::max<Index>(n0, 1))},
                      {w.data() + n0, int(m), 1, int(m)});
  linalg::solve_lower({L22, int(m), int(m), ld}, {w.data() + n0, int(m), 1, int(m)}, false);
  Eigen::VectorXd alpha = w;
  linalg::solve_lower({L11, int(nu), int(nu), ld}, {alpha.data(), int(nu), 1, int(nu)}, true);
  exact_gp::check_weights(alpha);

  obs_ = std::move(obs);
  offset_ = off;
  n_u_ = nu;
  refit_storage_ = nullptr;
  resid_ = std::move(resid);
  w_ = std::move(w);
  alpha_ = std::move(alpha);
  weights_ = exact_gp::mean_weights(obs_, nullptr, offset_, alpha_);
  return true;
}

void Gpis::add(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
               const std::optional<Eigen::VectorXd>& values, const Eigen::VectorXd& value_noise,
               const RowMatrixXd& gradient_noise,
               const std::optional<RowMatrixXd>& point_covariance) {
  check_observation_points(points, dim_);
  check_kernel_range(kernel_, points, "points");
  check_kernel_support(kernel_, obs_.points, points);
  if (points.rows() == 0) return;
  condition(exact_gp::observations_to_add(*this, dim_, points, normals, values, value_noise,
                                          gradient_noise, point_covariance));
}

std::string Gpis::conflict_warning(const Observations& all, Index obs_begin) const {
  const Index n = all.points.rows();
  const int d = static_cast<int>(all.points.cols());
  // Points this close (relative to the length scale) are one point to the GP.
  const double tol = 1e-9 * kernel_.length_scale();
  const Hyperparameters h = hyperparameters();
  std::vector<Index> order(n);
  for (Index i = 0; i < n; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](Index a, Index b) { return all.points(a, 0) < all.points(b, 0); });
  std::vector<double> sorted_x(n);
  for (Index i = 0; i < n; ++i) sorted_x[i] = all.points(order[i], 0);
  double worst = 0.0;
  Index worst_point = -1, worst_count = 0;
  double worst_lo = 0.0, worst_hi = 0.0, worst_noise = 0.0;
  for (Index i = obs_begin; i < n; ++i) {
    const double x = all.points(i, 0);
    const auto first = std::lower_bound(sorted_x.begin(), sorted_x.end(), x - tol);
    double lo = all.values(i), hi = lo, noise = exact_gp::diag_noise(all, i, 0, h);
    Index count = 0;
    for (auto it = first; it != sorted_x.end() && *it <= x + tol; ++it) {
      const Index j = order[it - sorted_x.begin()];
      if ((all.points.row(j) - all.points.row(i)).norm() > tol) continue;
      ++count;
      lo = std::min(lo, all.values(j));
      hi = std::max(hi, all.values(j));
      noise = std::max(noise, exact_gp::diag_noise(all, j, 0, h));
    }
    // Values further apart than three standard deviations of their noise contradict each other.
    if (hi - lo > 3.0 * std::sqrt(2.0 * noise) && hi - lo > worst) {
      worst = hi - lo;
      worst_point = i;
      worst_count = count;
      worst_lo = lo;
      worst_hi = hi;
      worst_noise = noise;
    }
  }
  if (worst_point < 0) return {};
  std::string at = "(";
  for (int c = 0; c < d; ++c) at += (c ? ", " : "") + readable(all.points(worst_point, c));
  return "GPIS: " + std::to_string(worst_count) + " observations at " + at + ") have values from " +
         readable(worst_lo) + " to " + readable(worst_hi) + " (" + readable(worst_hi - worst_lo) +
         " apart, value noise s.d. at most " + readable(std::sqrt(worst_noise)) +
         "): they contradict each other, and the posterior mean there lies between them";
}

void Gpis::condition(const Observations& o) {
  const Index n_old = num_observations();
  Observations all = concatenate(obs_, o);
  std::string conflict = conflict_warning(all, n_old);
  if (n_old == 0) {
    refit(std::move(all), jitter_);
  } else if (!try_incremental(all, n_old)) {
    refit(std::move(all), jitter_ == 0.0 ? kJitterStart : jitter_ * 10.0);
  }
  if (!conflict.empty()) warnings_.push_back(std::move(conflict));
}

void Gpis::add_observations(const Observations& o) {
  check_observations(o, dim_);
  check_kernel_range(kernel_, o.points, "points");
  check_kernel_support(kernel_, obs_.points, o.points);
  if (o.points.rows() == 0) return;
  condition(o);
}

double Gpis::log_marginal_likelihood() const {
  if (n_u_ == 0) return 0.0;
  const double log_det_half = chol_.matrix().diagonal().head(n_u_).array().log().sum();
  return -0.5 * w_.head(n_u_).squaredNorm() - log_det_half -
         0.5 * static_cast<double>(n_u_) * std::log(2.0 * M_PI);
}

Eigen::Matrix<double, 5, 1> Gpis::log_marginal_likelihood_gradient() const {
  Eigen::Matrix<double, 5, 1> grad = Eigen::Matrix<double, 5, 1>::Zero();
  if (n_u_ == 0) return grad;
  // R&W (2006) eq. 5.9: dL/dtheta = 1/2 tr((alpha alpha^T - K^-1) dK/dtheta).
  require_memory(storage_bytes(n_u_), memory_for(storage_bytes(n_u_)),
                 "the log marginal likelihood's gradient at " + std::to_string(n_u_) +
                     " unknowns: the inverse Gram matrix",
                 kFewerPoints);
  Eigen::MatrixXd W = chol_.matrix().topLeftCorner(n_u_, n_u_);
  if (linalg::inverse_from_cholesky(linalg::block_of(W, int(n_u_), int(n_u_))) != 0) {
    throw std::runtime_error("log_marginal_likelihood_gradient: inverting the Gram matrix failed");
  }
  const Eigen::VectorXd a = alpha_.head(n_u_);
  const Index n = num_observations();
  const int d = dim_;
  double g_len = 0.0, g_var = 0.0, g_vn = 0.0, g_gn = 0.0, g_ns = 0.0;
  const bool par = n * n >= 2 * kParallelPairs;
#pragma omp parallel for schedule(dynamic, 8) reduction(+ : g_len, g_var, g_vn, g_gn, g_ns) if (par)
  for (Index i = 0; i < n; ++i) {
    double dv[3];
    double Kb[16], Hb[16];  // (1+d) x (1+d) blocks, column-major with ld 4
    const Index oi = offset_[i], ni = offset_[i + 1] - oi;
    for (Index j = 0; j <= i; ++j) {
      const Index oj = offset_[j], nj = offset_[j + 1] - oj;
      double r2 = 0.0;
      for (int c = 0; c < d; ++c) {
        dv[c] = obs_.points(i, c) - obs_.points(j, c);
        r2 += dv[c] * dv[c];
      }
      covariance_block(kernel_.radial(r2), dv, d, ni > 1, nj > 1, Kb, 4);
      covariance_block(kernel_.radial_dlog_length_scale(r2), dv, d, ni > 1, nj > 1, Hb, 4);
      for (Index c = 0; c < nj; ++c) {
        for (Index r = 0; r < ni; ++r) {
          const Index u = oi + r, v = oj + c;
          if (u < v) continue;
          const double weight = u == v ? 1.0 : 2.0;
          const double Wuv = a(u) * a(v) - W(u, v);  // lower triangle of K^-1
          g_len += weight * Wuv * Hb[r + 4 * c];
          g_var += weight * Wuv * Kb[r + 4 * c];
        }
      }
    }
    g_vn += (a(oi) * a(oi) - W(oi, oi)) * scales_.value_noise_scale * obs_.value_noise(i);
    for (Index r = 1; r < ni; ++r) {
      g_gn += (a(oi + r) * a(oi + r) - W(oi + r, oi + r)) * scales_.gradient_noise_scale *
              obs_.gradient_noise(i, r - 1);
      // The targets depend on the normal scale: dL/dlog s = -alpha^T dy/dlog s, dy = s n.
      g_ns -= a(oi + r) * scales_.normal_scale * obs_.normals(i, r - 1);
    }
  }
  grad << 0.5 * g_len, 0.5 * g_var, 0.5 * g_vn, 0.5 * g_gn, g_ns;
  return grad;
}

void Gpis::set_hyperparameters(const Hyperparameters& h) {
  exact_gp::check_scales(h);
  check_kernel_range(kernel_.with_parameters(h.length_scale, h.variance), obs_.points,
                     "the observations' points");
  // A factor that a refit computed in chol_'s storage is refitted there, without allocating and
  // faulting in a fresh storage: when that refit fails, the earlier factor is recomputed in place
  // (bit for bit, with the earlier hyperparameters restored). Another factor (one that incremental
  // adds changed) is refitted in a fresh storage, as it could not be recomputed.
  const bool in_place = num_observations() > 0 && refit_storage_ == chol_.data();
  try {
    exact_gp::assign_hyperparameters(h, kernel_, scales_, [&] {
      if (num_observations() > 0) refit(obs_, 0.0, in_place);
    });
  } catch (const InsufficientMemory&) {
    throw;  // refused before anything was written
  } catch (...) {
    if (in_place) recompute_factor();
    throw;
  }
}

Hyperparameters Gpis::hyperparameters() const {
  return exact_gp::hyperparameters_of(kernel_, scales_);
}

Eigen::MatrixXd Gpis::cholesky_factor() const {
  require_memory(storage_bytes(n_u_), memory_for(storage_bytes(n_u_)),
                 "a copy of the Cholesky factor of " + std::to_string(n_u_) + " unknowns",
                 kFewerPoints);
  Eigen::MatrixXd L = chol_.matrix().topLeftCorner(n_u_, n_u_).triangularView<Eigen::Lower>();
  return L;
}

std::vector<std::string> Gpis::take_warnings() const {
  std::vector<std::string> out;
  out.swap(warnings_);
  return out;
}

bool set_vector_radial_assembly(bool on) { return vector_radial_assembly().exchange(on); }

}  // namespace gpis_grasp::gpis
