#include "gpis/sparse_gpis.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <stdexcept>
#include <unordered_set>
#include <utility>

namespace gpis_grasp::gpis {
namespace {

using Eigen::Index;

using exact_gp::kJitterStart;
using exact_gp::kParallelPairs;
using exact_gp::readable;
using exact_gp::thread_workspace;
using exact_gp::Workspace;

// Cell indices per axis are packed in 21 bits each; points must lie within this many cells of the
// origin (queries beyond it are far from every cell and get the prior).
constexpr std::int64_t kIndexBias = std::int64_t(1) << 20;
constexpr double kMaxCells = 0.5 * static_cast<double>(kIndexBias);
// Spare rows and columns in a fitted cell's factor: four observations with normals in 3D.
constexpr Index kSpareUnknowns = 16;

/// The quintic smoothstep s(z) = 10 z^3 - 15 z^4 + 6 z^5 on [0, 1] (0 below, 1 above) and its
/// first two derivatives: C^2, with s(z) + s(1 - z) = 1.
inline void smoothstep(double z, double& s, double& ds, double& d2s) {
  if (z <= 0.0) {
    s = ds = d2s = 0.0;
  } else if (z >= 1.0) {
    s = 1.0;
    ds = d2s = 0.0;
  } else {
    const double z2 = z * z;
    s = z2 * z * (10.0 + z * (-15.0 + 6.0 * z));
    ds = 30.0 * z2 * (1.0 - z) * (1.0 - z);
    d2s = 60.0 * z * (1.0 - z) * (1.0 - 2.0 * z);
  }
}

/// The noisy Gram matrix's lower block rows of members [row_begin, n) against members [0, i],
/// into K with unknown u at row u - row0 (column u), adding diag(observation, component) on the
/// diagonal.
template <class Diag>
void assemble_rows(const Kernel& kernel, const Observations& o, const std::vector<Index>& members,
                   const std::vector<Index>& off, std::size_t row_begin, Eigen::MatrixXd& K,
                   Index row0, const Diag& diag) {
  const int d = static_cast<int>(o.points.cols());
  const Index ld = K.rows();
  double dv[3];
  for (std::size_t i = row_begin; i < members.size(); ++i) {
    const Index gi = members[i];
    for (std::size_t j = 0; j <= i; ++j) {
      const Index gj = members[j];
      double r2 = 0.0;
      for (int c = 0; c < d; ++c) {
        dv[c] = o.points(gi, c) - o.points(gj, c);
        r2 += dv[c] * dv[c];
      }
      covariance_block(kernel.radial(r2), dv, d, o.has_normal(gi) != 0, o.has_normal(gj) != 0,
                       K.data() + (off[i] - row0) + off[j] * ld, ld);
    }
    for (Index u = off[i]; u < off[i + 1]; ++u) {
      K(u - row0, u) += diag(gi, static_cast<int>(u - off[i]));
    }
  }
}

}  // namespace

SparseGpis::SparseGpis(const Kernel& kernel, double bias, std::shared_ptr<const Potential> prior,
                       SparseGrid grid)
    : kernel_(kernel),
      bias_(bias),
      prior_(std::move(prior)),
      dim_(exact_gp::prior_dimension(bias, prior_.get())) {
  SparseGrid& grid_ = fine_.grid;
  grid_ = std::move(grid);
  if (!(grid_.cell_size >= 0.0) || !std::isfinite(grid_.cell_size)) {
    throw std::invalid_argument(
        "cell_size must be positive and finite (or None: chosen from the "
        "first observations), got " +
        readable(grid_.cell_size));
  }
  if (!(grid_.overlap > 0.0 && grid_.overlap < 0.5)) {
    throw std::invalid_argument("overlap must be in (0, 0.5) cells, got " +
                                readable(grid_.overlap));
  }
  if (!std::isfinite(grid_.margin)) {
    throw std::invalid_argument("margin must be finite (>= 0 cells, or negative: automatic), got " +
                                readable(grid_.margin));
  }
  if (grid_.origin.size() != 0) {
    if (dim_ != 0 && grid_.origin.size() != dim_) {
      throw std::invalid_argument("origin has " + std::to_string(grid_.origin.size()) +
                                  " entries, the prior mean's dimension is " +
                                  std::to_string(dim_));
    }
    if (grid_.origin.size() > 3 || !grid_.origin.allFinite()) {
      throw std::invalid_argument("origin must hold 1 to 3 finite coordinates");
    }
  }
}

std::int64_t SparseGpis::key_of(const std::int64_t* index, int d) {
  std::int64_t key = 0;
  for (int c = 0; c < d; ++c) key = (key << 21) | (index[c] + kIndexBias);
  return key;
}

void SparseGpis::index_range(const SparseGrid& g, double t, int axis, double grow, std::int64_t& lo,
                             std::int64_t& hi) {
  // Cell i's box grown by `grow` is [i - grow, i + 1 + grow] in cell units.
  const double u = (t - g.origin(axis)) / g.cell_size;
  if (!(std::abs(u) < kMaxCells)) {
    lo = 1;
    hi = 0;
    return;
  }
  lo = static_cast<std::int64_t>(std::ceil(u - 1.0 - grow));
  hi = static_cast<std::int64_t>(std::floor(u + grow));
}

SparseGrid SparseGpis::chosen_grid(const PointsRef& points) const {
  SparseGrid g = fine_.grid;
  const Index n = points.rows();
  const int d = static_cast<int>(points.cols());
  const Eigen::RowVectorXd lo = points.colwise().minCoeff(), hi = points.colwise().maxCoeff();
  const double extent = (hi - lo).maxCoeff();
  const bool auto_origin = g.origin.size() == 0;
  if (g.margin < 0.0) {
    const double dn = static_cast<double>(n);
    g.margin = dn <= kWideMarginUpTo ? 0.5 : (dn <= 4.0 * kWideMarginUpTo ? 0.25 : 0.0);
  }
  if (auto_origin) g.origin = (0.5 * (lo + hi)).transpose();
  if (g.cell_size > 0.0) return g;
  if (n < 4 * kTargetPointsPerCell || extent <= 0.0) {
    // One cell around all of them: an exact GP until observations arrive elsewhere.
    g.cell_size = std::max(2.0 * extent, kernel_.length_scale());
    if (auto_origin) g.origin.array() -= 0.5 * g.cell_size;
    return g;
  }
  // Occupied cells grow as h^-2 on a surface: rescale h towards the target occupancy.
  double h = extent * std::sqrt(kTargetPointsPerCell / static_cast<double>(n));
  std::unordered_set<std::int64_t> occupied;
  for (int iter = 0; iter < 6; ++iter) {
    occupied.clear();
    occupied.reserve(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) {
      std::int64_t key = 0;
      for (int c = 0; c < d; ++c) {
        key = (key << 21) +
              static_cast<std::int64_t>(std::floor((points(i, c) - g.origin(c)) / h)) + kIndexBias;
      }
      occupied.insert(key);
    }
    const double per_cell = static_cast<double>(n) / static_cast<double>(occupied.size());
    h *= std::clamp(std::sqrt(kTargetPointsPerCell / per_cell), 0.5, 2.0);
  }
  g.cell_size = h;
  return g;
}

Eigen::RowVectorXd SparseGpis::residual_row(const Observations& o, Index i, const double* m_value,
                                            const double* m_grad) const {
  Eigen::RowVectorXd r = Eigen::RowVectorXd::Zero(1 + o.points.cols());
  exact_gp::residual_targets(o, i, *m_value, m_grad, scales_.normal_scale, r.data());
  return r;
}

std::string SparseGpis::fit_cell(const Data& data, Cell& c, double start_jitter) const {
  const Observations& o = data.obs;
  c.offset = exact_gp::unknown_offsets(o, &c.members);
  const Index nu = c.offset.back();
  const Hyperparameters h = hyperparameters();
  // Room for a few more observations with normals, so that the first touches of a cell extend its
  // factor in place.
  const Index cap = nu + kSpareUnknowns;
  const double jitter =
      exact_gp::factor_with_jitter(start_jitter, "a cell's Gram matrix", [&](double j) {
        c.chol.resize(cap, cap);
        assemble_rows(kernel_, o, c.members, c.offset, 0, c.chol, 0, [&](Index i, int comp) {
          return exact_gp::diag_noise(o, i, comp, h) + j * exact_gp::prior_variance(kernel_, comp);
        });
        const Eigen::VectorXd diag = c.chol.diagonal().head(nu);
        Eigen::Ref<Eigen::MatrixXd> K = c.chol.topLeftCorner(nu, nu);
        Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(K);
        return llt.info() == Eigen::Success && exact_gp::pivots_ok(c.chol, 0, nu, diag);
      });
  c.w.resize(nu);
  for (std::size_t k = 0; k < c.members.size(); ++k) {
    c.w.segment(c.offset[k], c.offset[k + 1] - c.offset[k]) =
        data.resid.row(c.members[k]).head(c.offset[k + 1] - c.offset[k]).transpose();
  }
  c.chol.topLeftCorner(nu, nu).triangularView<Eigen::Lower>().solveInPlace(c.w);
  const bool raised = jitter > start_jitter;
  c.jitter = jitter;
  finish_cell(data, c, c.chol);
  if (!raised) return {};
  return exact_gp::jitter_warning("SparseGPIS: a cell's Gram matrix", jitter);
}

bool SparseGpis::extend_cell(const Data& data, const Cell& old, Cell& c) const {
  const Observations& o = data.obs;
  const std::size_t n_old = old.members.size();
  const std::vector<Index> off = exact_gp::unknown_offsets(o, &c.members);
  const Index n0 = old.offset.back();
  const Index nu = off.back();
  const Index m = nu - n0;
  const Hyperparameters h = hyperparameters();
  c.key = old.key;
  c.jitter = old.jitter;
  // Rows of the new unknowns [K21 K22] against all columns.
  Eigen::MatrixXd rows(m, nu);
  assemble_rows(kernel_, o, c.members, off, n_old, rows, n0, [&](Index i, int comp) {
    return exact_gp::diag_noise(o, i, comp, h) + c.jitter * exact_gp::prior_variance(kernel_, comp);
  });
  const Eigen::VectorXd diag = rows.rightCols(m).diagonal();
  const auto L11 = old.chol.topLeftCorner(n0, n0).triangularView<Eigen::Lower>();
  // L21 = K21 L11^-T, L22 L22^T = K22 - L21 L21^T.
  Eigen::MatrixXd L21t = rows.leftCols(n0).transpose();
  L11.solveInPlace(L21t);
  Eigen::MatrixXd S = rows.rightCols(m);
  S.selfadjointView<Eigen::Lower>().rankUpdate(L21t.transpose(), -1.0);
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(S);
  if (llt.info() != Eigen::Success || !exact_gp::pivots_ok(S, 0, m, diag)) return false;
  // The new rows go below the old factor: in its spare capacity when it has enough (the old
  // factor's first n0 rows and columns are not touched, so a later failure leaves the GP as it
  // was), else into a copy with room for more touches.
  Eigen::MatrixXd* target = const_cast<Eigen::MatrixXd*>(&old.chol);
  if (old.chol.rows() < nu) {
    const Index cap = nu + std::max<Index>(16, nu / 8);
    c.chol.resize(cap, cap);
    c.chol.topLeftCorner(n0, n0).triangularView<Eigen::Lower>() = L11;
    target = &c.chol;
  }
  target->block(n0, 0, m, n0) = L21t.transpose();
  target->block(n0, n0, m, m).triangularView<Eigen::Lower>() = S.triangularView<Eigen::Lower>();
  // w2 = L22^-1 (y2 - L21 w1).
  Eigen::VectorXd w(nu);
  w.head(n0) = old.w;
  for (std::size_t k = n_old; k < c.members.size(); ++k) {
    w.segment(off[k], off[k + 1] - off[k]) =
        data.resid.row(c.members[k]).head(off[k + 1] - off[k]).transpose();
  }
  w.tail(m) -= L21t.transpose() * old.w;
  S.triangularView<Eigen::Lower>().solveInPlace(w.tail(m));
  c.w.swap(w);
  c.offset = off;
  finish_cell(data, c, *target);
  return true;
}

void SparseGpis::finish_cell(const Data& data, Cell& c, const Eigen::MatrixXd& chol) const {
  const Index nu = c.offset.back();
  Eigen::VectorXd alpha = c.w;
  chol.topLeftCorner(nu, nu).triangularView<Eigen::Lower>().transpose().solveInPlace(alpha);
  exact_gp::check_weights(alpha);
  c.mean = exact_gp::mean_weights(data.obs, &c.members, c.offset, alpha);
}

void SparseGpis::add(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
                     const std::optional<Eigen::VectorXd>& values,
                     const Eigen::VectorXd& value_noise, const RowMatrixXd& gradient_noise,
                     const std::optional<RowMatrixXd>& point_covariance) {
  check_observation_points(points, dim_);
  if (points.rows() == 0) return;
  condition(exact_gp::observations_to_add(*this, dim_, points, normals, values, value_noise,
                                          gradient_noise, point_covariance));
}

void SparseGpis::add_observations(const Observations& o) {
  check_observations(o, dim_);
  if (o.points.rows() == 0) return;
  condition(o);
}

SparseGrid SparseGpis::coarse_grid(const SparseGrid& g) const {
  SparseGrid c;
  c.overlap = 0.25;
  c.margin = 0.5;
  c.origin = g.origin;
  // Fine cells at least about a length scale across already see what the kernel correlates.
  const double l = kernel_.length_scale();
  if (kernel_.type() == Kernel::Type::ThinPlate || g.cell_size * kCoarseAbove >= l) return c;
  c.cell_size = std::max(l, 3.0 * g.cell_size);
  return c;
}

std::vector<Index> SparseGpis::thinned(const Level& level, const Observations& o, Index begin,
                                       Index end, std::vector<std::int64_t>& new_voxels) const {
  std::vector<Index> keep;
  std::unordered_set<std::int64_t> batch;
  const int d = static_cast<int>(o.points.cols());
  for (Index i = begin; i < end; ++i) {
    std::int64_t idx[3];
    for (int c = 0; c < d; ++c) {
      idx[c] = static_cast<std::int64_t>(
          std::floor((o.points(i, c) - level.grid.origin(c)) / level.voxel));
    }
    const std::int64_t key = key_of(idx, d);
    if (level.voxels.count(key) || !batch.insert(key).second) continue;
    keep.push_back(i);
    new_voxels.push_back(key);
  }
  return keep;
}

SparseGpis::LevelUpdate SparseGpis::level_update(const Level& level, const Data& data,
                                                 const std::vector<Index>& fresh,
                                                 std::vector<std::string>& warn) const {
  const Observations& o = data.obs;
  const int d = static_cast<int>(o.points.cols());
  const SparseGrid& grid = level.grid;
  // Which cells the new points fall in (data boxes), and the new members of each.
  const double grow = grid.overlap + grid.margin;
  std::unordered_map<std::int64_t, std::vector<Index>> touched;
  std::vector<std::int64_t> order;  // first-touch order, for a deterministic cell layout
  for (const Index i : fresh) {
    std::int64_t lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    for (int c = 0; c < d; ++c) index_range(grid, o.points(i, c), c, grow, lo[c], hi[c]);
    std::int64_t idx[3];
    for (idx[0] = lo[0]; idx[0] <= hi[0]; ++idx[0]) {
      for (idx[1] = lo[1]; idx[1] <= (d > 1 ? hi[1] : lo[1]); ++idx[1]) {
        for (idx[2] = lo[2]; idx[2] <= (d > 2 ? hi[2] : lo[2]); ++idx[2]) {
          const std::int64_t key = key_of(idx, d);
          auto [it, inserted] = touched.try_emplace(key);
          if (inserted) order.push_back(key);
          it->second.push_back(i);
        }
      }
    }
  }
  // Refit the touched cells into copies.
  const std::size_t nt = order.size();
  std::vector<Cell> updated(nt);
  std::vector<std::int32_t> slot(nt, -1);
  std::vector<const std::vector<Index>*> members_of(nt);
  std::vector<std::string> w(nt);
  Index work = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const auto found = level.index.find(order[t]);
    if (found != level.index.end()) slot[t] = found->second;
    members_of[t] = &touched[order[t]];
    const Index members =
        static_cast<Index>(members_of[t]->size()) +
        (slot[t] >= 0 ? static_cast<Index>(level.cells[slot[t]].members.size()) : 0);
    work += members * members;
  }
  std::exception_ptr error;
  const bool par = nt > 1 && work >= kParallelPairs;
#pragma omp parallel for schedule(dynamic, 1) if (par)
  for (std::size_t t = 0; t < nt; ++t) {
    try {
      Cell& c = updated[t];
      const std::vector<Index>& add = *members_of[t];
      if (slot[t] >= 0) {
        const Cell& old = level.cells[slot[t]];
        c.members.reserve(old.members.size() + add.size());
        c.members = old.members;
        c.members.insert(c.members.end(), add.begin(), add.end());
        if (!extend_cell(data, old, c)) {
          c.key = old.key;
          c.chol.resize(0, 0);
          w[t] = fit_cell(data, c, old.jitter == 0.0 ? kJitterStart : old.jitter * 10.0);
        }
      } else {
        c.key = order[t];
        c.members = add;
        w[t] = fit_cell(data, c, 0.0);
      }
    } catch (...) {
#pragma omp critical(sparse_gpis_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);

  LevelUpdate out;
  out.keys = std::move(order);
  out.slots = std::move(slot);
  out.cells = std::move(updated);
  for (std::string& m : w) {
    if (!m.empty()) warn.push_back(std::move(m));
  }
  return out;
}

void SparseGpis::apply(Level& level, LevelUpdate&& u) {
  for (std::size_t t = 0; t < u.keys.size(); ++t) {
    level.max_cell_n = std::max<Index>(level.max_cell_n, u.cells[t].members.size());
    if (u.slots[t] >= 0) {
      // Extended in place: the factor stays where it is.
      if (u.cells[t].chol.size() == 0) u.cells[t].chol.swap(level.cells[u.slots[t]].chol);
      level.cells[u.slots[t]] = std::move(u.cells[t]);
    } else {
      level.index.emplace(u.keys[t], static_cast<std::int32_t>(level.cells.size()));
      level.cells.push_back(std::move(u.cells[t]));
    }
  }
}

void SparseGpis::condition(const Observations& o) {
  const Index n_old = num_observations();
  const Index k = o.points.rows();
  const int d = static_cast<int>(o.points.cols());
  const SparseGrid& grid_now = fine_.grid;
  if (grid_now.origin.size() != 0 && grid_now.origin.size() != d) {
    throw std::invalid_argument("points has dimension " + std::to_string(d) +
                                ", the grid's origin has " +
                                std::to_string(grid_now.origin.size()) + " coordinates");
  }
  const SparseGrid grid = n_old == 0 ? chosen_grid(o.points) : grid_now;
  for (Index i = 0; i < k; ++i) {
    for (int c = 0; c < d; ++c) {
      const double u = (o.points(i, c) - grid.origin(c)) / grid.cell_size;
      if (!(std::abs(u) < 0.5 * kMaxCells)) {
        throw std::invalid_argument(
            "points row " + std::to_string(i) + " is " + readable(std::abs(u)) + " cells of size " +
            readable(grid.cell_size) +
            " from the grid's origin, beyond the grid's range (2.6e5 cells): use a larger "
            "cell_size");
      }
    }
  }
  // The prior mean and the residual targets at the new points (one batched prior call).
  RowMatrixXd m_at(k, 1 + d);
  {
    Eigen::VectorXd mv(k);
    RowMatrixXd mg(k, d);
    exact_gp::evaluate_prior_mean(prior_.get(), bias_, d, o.points.data(), k, mv.data(), mg.data(),
                                  nullptr);
    m_at << mv, mg;
  }
  // Append to the held arrays' spare rows (an eighth more than needed when they grow, so that
  // the touches after a large add do not copy them): rows [0, n_old) and the count stay as they
  // are until the commit below.
  Data& data = data_;
  if (n_old == 0 || data.obs.points.rows() < n_old + k) {
    const Index cap = n_old + k + std::max<Index>(64, (n_old + k) / 8);
    auto grow = [&](auto& a) { a.conservativeResize(cap, Eigen::NoChange); };
    auto grow_vec = [&](auto& v) { v.conservativeResize(cap); };
    if (n_old == 0) {
      data.obs.points.resize(cap, d);
      data.obs.normals.resize(cap, d);
      data.obs.gradient_noise.resize(cap, d);
      data.obs.has_normal.resize(cap);
      data.obs.values.resize(cap);
      data.obs.value_noise.resize(cap);
      data.obs.input_noise.resize(cap);
      data.resid.resize(cap, 1 + d);
      data.prior.resize(cap, 1 + d);
    } else {
      grow(data.obs.points);
      grow(data.obs.normals);
      grow(data.obs.gradient_noise);
      grow_vec(data.obs.has_normal);
      grow_vec(data.obs.values);
      grow_vec(data.obs.value_noise);
      grow_vec(data.obs.input_noise);
      grow(data.resid);
      grow(data.prior);
    }
  }
  data.obs.points.middleRows(n_old, k) = o.points;
  data.obs.normals.middleRows(n_old, k) = o.normals;
  data.obs.gradient_noise.middleRows(n_old, k) = o.gradient_noise;
  data.obs.has_normal.segment(n_old, k) = o.has_normal;
  data.obs.values.segment(n_old, k) = o.values;
  data.obs.value_noise.segment(n_old, k) = o.value_noise;
  data.obs.input_noise.segment(n_old, k) = o.input_noise;
  data.prior.middleRows(n_old, k) = m_at;
  for (Index i = 0; i < k; ++i) {
    data.resid.row(n_old + i) = residual_row(o, i, &m_at(i, 0), &m_at(i, 1));
  }
  if (!data.resid.middleRows(n_old, k).allFinite()) {
    throw std::runtime_error("the prior mean is not finite at the observations");
  }

  std::vector<std::string> warn;
  std::vector<Index> fresh(k);
  for (Index i = 0; i < k; ++i) fresh[i] = n_old + i;
  // The levels' changes are built aside and committed when all succeeded.
  Level empty_fine, empty_coarse;
  if (n_old == 0) {
    empty_fine.grid = grid;
    empty_coarse.grid = coarse_grid(grid);
    empty_coarse.voxel = empty_coarse.grid.cell_size / 3.0;
  }
  const Level& fine = n_old == 0 ? empty_fine : fine_;
  const Level& coarse = n_old == 0 ? empty_coarse : coarse_;
  LevelUpdate fine_update = level_update(fine, data, fresh, warn);
  LevelUpdate coarse_update;
  std::vector<std::int64_t> new_voxels;
  if (coarse.grid.cell_size > 0.0) {
    const std::vector<Index> keep = thinned(coarse, data.obs, n_old, n_old + k, new_voxels);
    coarse_update = level_update(coarse, data, keep, warn);
  }

  // Commit.
  if (n_old == 0) {
    fine_ = std::move(empty_fine);
    coarse_ = std::move(empty_coarse);
  }
  apply(fine_, std::move(fine_update));
  apply(coarse_, std::move(coarse_update));
  coarse_.voxels.insert(new_voxels.begin(), new_voxels.end());
  data_.n = n_old + k;
  dim_ = d;
  for (std::string& w : warn) warnings_.push_back(std::move(w));
}

void SparseGpis::candidates(const SparseGrid& g, const double* q, bool derivs,
                            Candidates& out) const {
  const double h = g.cell_size;
  const double delta = g.overlap;
  for (int a = 0; a < dim_; ++a) {
    std::int64_t lo, hi;
    index_range(g, q[a], a, delta, lo, hi);
    out.count[a] = 0;
    const double u = (q[a] - g.origin(a)) / h;
    for (std::int64_t i = lo; i <= hi; ++i) {
      // psi_i(u) = S(u - i) - S(u - i - 1), S(v) = s(v / (2 delta) + 1/2).
      double s0, ds0, d2s0, s1, ds1, d2s1;
      smoothstep((u - static_cast<double>(i)) / (2.0 * delta) + 0.5, s0, ds0, d2s0);
      smoothstep((u - static_cast<double>(i) - 1.0) / (2.0 * delta) + 0.5, s1, ds1, d2s1);
      const double psi = s0 - s1;
      if (!(psi > 0.0)) continue;
      const int k = out.count[a]++;
      out.index[a][k] = i;
      out.psi[a][k] = psi;
      if (derivs) {
        const double a1 = 1.0 / (2.0 * delta * h);
        out.dpsi[a][k] = (ds0 - ds1) * a1;
        out.d2psi[a][k] = (d2s0 - d2s1) * a1 * a1;
      }
    }
  }
  for (int a = dim_; a < 3; ++a) {
    out.count[a] = 1;
    out.index[a][0] = 0;
    out.psi[a][0] = 1.0;
    out.dpsi[a][0] = out.d2psi[a][0] = 0.0;
  }
}

// One expert's residual mean and its derivatives (exact_gp::add_data_term).
void SparseGpis::expert(const Cell& c, const double* q, bool derivs, bool hess, double* scratch,
                        double& r, double* g, double* H) const {
  const int d = dim_;
  r = 0.0;
  if (derivs) std::fill(g, g + d, 0.0);
  if (hess) std::fill(H, H + d * d, 0.0);
  exact_gp::add_data_term(kernel_, c.mean, q, scratch, &r, derivs ? g : nullptr,
                          hess ? H : nullptr);
}

// F = sum_c w_c r_c, grad F = sum_c (grad w_c r_c + w_c grad r_c),
// H F = sum_c (H w_c r_c + grad w_c grad r_c^T + grad r_c grad w_c^T + w_c H r_c); S likewise with
// r_c = 1. Cells without observations are left out of both.
void SparseGpis::blend_level(const Level& level, const double* q, bool derivs, bool hess,
                             double* scratch, Blend& b) const {
  const int d = dim_;
  b.F = b.S = 0.0;
  std::fill(b.gF, b.gF + 3, 0.0);
  std::fill(b.gS, b.gS + 3, 0.0);
  std::fill(b.HF, b.HF + 9, 0.0);
  std::fill(b.HS, b.HS + 9, 0.0);
  if (level.cells.empty()) return;
  Candidates cand;
  candidates(level.grid, q, derivs, cand);
  std::int64_t idx[3];
  for (int i0 = 0; i0 < cand.count[0]; ++i0) {
    for (int i1 = 0; i1 < cand.count[1]; ++i1) {
      for (int i2 = 0; i2 < cand.count[2]; ++i2) {
        const int pick[3] = {i0, i1, i2};
        for (int a = 0; a < d; ++a) idx[a] = cand.index[a][pick[a]];
        const auto it = level.index.find(key_of(idx, d));
        if (it == level.index.end()) continue;
        const Cell& c = level.cells[it->second];
        double r, gr[3], Hr[9];
        expert(c, q, derivs, hess, scratch, r, gr, Hr);
        double psi[3], dpsi[3], d2psi[3];
        for (int a = 0; a < d; ++a) {
          psi[a] = cand.psi[a][pick[a]];
          if (derivs) {
            dpsi[a] = cand.dpsi[a][pick[a]];
            d2psi[a] = cand.d2psi[a][pick[a]];
          }
        }
        double w = 1.0;
        for (int a = 0; a < d; ++a) w *= psi[a];
        b.F += w * r;
        b.S += w;
        if (!derivs) continue;
        // grad w_a = dpsi_a prod_{b != a} psi_b (no division: psi may be tiny).
        double gw[3];
        for (int a = 0; a < d; ++a) {
          gw[a] = dpsi[a];
          for (int e = 0; e < d; ++e) {
            if (e != a) gw[a] *= psi[e];
          }
          b.gF[a] += gw[a] * r + w * gr[a];
          b.gS[a] += gw[a];
        }
        if (!hess) continue;
        for (int a = 0; a < d; ++a) {
          for (int e = 0; e < d; ++e) {
            double hw = 1.0;
            for (int f = 0; f < d; ++f) {
              if (a == e) {
                hw *= f == a ? d2psi[f] : psi[f];
              } else {
                hw *= (f == a || f == e) ? dpsi[f] : psi[f];
              }
            }
            b.HF[a * d + e] += hw * r + gw[a] * gr[e] + gr[a] * gw[e] + w * Hr[a * d + e];
            b.HS[a * d + e] += hw;
          }
        }
      }
    }
  }
}

// f = m + F_fine + (1 - S_fine) F_coarse: the coarse level fills in where fine cells without
// observations hold weight. With rho = F_coarse, S = S_fine:
//   grad f = grad m + grad F_fine - grad S rho + (1 - S) grad rho
//   H f    = H m + H F_fine - H S rho - grad S grad rho^T - grad rho grad S^T + (1 - S) H rho
void SparseGpis::blend_one(const double* q, double* value, double* gradient, double* hessian,
                           double* scratch) const {
  const int d = dim_;
  const bool derivs = gradient != nullptr || hessian != nullptr;
  const bool hess = hessian != nullptr;
  Blend fine, coarse;
  blend_level(fine_, q, derivs, hess, scratch, fine);
  *value += fine.F;
  if (gradient) {
    for (int a = 0; a < d; ++a) gradient[a] += fine.gF[a];
  }
  if (hess) {
    for (int a = 0; a < d * d; ++a) hessian[a] += fine.HF[a];
  }
  const double rest = 1.0 - fine.S;
  if (coarse_.cells.empty() || !(rest > 0.0)) return;
  blend_level(coarse_, q, derivs, hess, scratch, coarse);
  const double rho = coarse.F;
  *value += rest * rho;
  if (gradient) {
    for (int a = 0; a < d; ++a) gradient[a] += rest * coarse.gF[a] - fine.gS[a] * rho;
  }
  if (hess) {
    for (int a = 0; a < d; ++a) {
      for (int e = 0; e < d; ++e) {
        hessian[a * d + e] += rest * coarse.HF[a * d + e] - fine.HS[a * d + e] * rho -
                              fine.gS[a] * coarse.gF[e] - coarse.gF[a] * fine.gS[e];
      }
    }
  }
}

void SparseGpis::evaluate_into(const double* x, Index m, double* value, double* gradient,
                               double* hessian) const {
  exact_gp::evaluate_prior_mean(prior_.get(), bias_, dim_, x, m, value, gradient, hessian);
  if (fine_.cells.empty() || m == 0) return;
  const int d = dim_;
  const int arrays = exact_gp::data_term_arrays(d);
  const Index widest = std::max(fine_.max_cell_n, coarse_.max_cell_n);
  auto one = [&](Index i, double* scratch) {
    blend_one(x + i * d, value + i, gradient ? gradient + i * d : nullptr,
              hessian ? hessian + i * d * d : nullptr, scratch);
  };
  if (m * widest < kParallelPairs) {
    double* scratch = thread_workspace().get(widest, arrays);
    for (Index i = 0; i < m; ++i) one(i, scratch);
    return;
  }
#pragma omp parallel
  {
    double* scratch = thread_workspace().get(widest, arrays);
#pragma omp for schedule(dynamic, 64)
    for (Index i = 0; i < m; ++i) one(i, scratch);
  }
}

template <class Visit>
void SparseGpis::weighted_cells(const Level& level, const double* q, const Visit& visit) const {
  const int d = dim_;
  Candidates cand;
  candidates(level.grid, q, false, cand);
  std::int64_t idx[3];
  for (int i0 = 0; i0 < cand.count[0]; ++i0) {
    for (int i1 = 0; i1 < cand.count[1]; ++i1) {
      for (int i2 = 0; i2 < cand.count[2]; ++i2) {
        const int pick[3] = {i0, i1, i2};
        double w = 1.0;
        for (int a = 0; a < d; ++a) {
          idx[a] = cand.index[a][pick[a]];
          w *= cand.psi[a][pick[a]];
        }
        const auto it = level.index.find(key_of(idx, d));
        if (it != level.index.end()) visit(it->second, w);
      }
    }
  }
}

Eigen::VectorXd SparseGpis::level_variance(const Level& level, const double* x, Index m) const {
  const double k0 = kernel_.radial(0.0).g0;
  const int d = dim_;
  Eigen::VectorXd out = Eigen::VectorXd::Constant(m, k0);
  if (level.cells.empty()) return out;
  // (query, cell, weight) for every cell with observations whose weight is positive at a query,
  // grouped by cell so that each expert solves for its queries in blocks.
  struct Pair {
    Index query;
    std::int32_t cell;
    double weight;
  };
  std::vector<Pair> pairs;
  for (Index i = 0; i < m; ++i) {
    weighted_cells(level, x + i * d, [&](std::int32_t cell, double w) {
      pairs.push_back({i, cell, w});
    });
  }
  const std::size_t n_cells = level.cells.size();
  std::vector<Index> start(n_cells + 1, 0);
  for (const Pair& pr : pairs) ++start[pr.cell + 1];
  for (std::size_t c = 0; c < n_cells; ++c) start[c + 1] += start[c];
  std::vector<Index> by_cell(pairs.size());
  {
    std::vector<Index> fill(start.begin(), start.end() - 1);
    for (std::size_t k = 0; k < pairs.size(); ++k) by_cell[fill[pairs[k].cell]++] = k;
  }
  std::vector<double> var_of_pair(pairs.size(), k0);
  const bool par = static_cast<Index>(pairs.size()) * level.max_cell_n >= kParallelPairs;
#pragma omp parallel for schedule(dynamic, 4) if (par)
  for (std::size_t ci = 0; ci < n_cells; ++ci) {
    const Cell& c = level.cells[ci];
    const Index nu = c.offset.back();
    constexpr Index kBlock = 128;
    Eigen::MatrixXd Ks;
    for (Index b0 = start[ci]; b0 < start[ci + 1]; b0 += kBlock) {
      const Index nb = std::min(kBlock, start[ci + 1] - b0);
      Ks.setZero(nu, nb);
      for (Index k = 0; k < nb; ++k) {
        exact_gp::cross_covariance(kernel_, x + pairs[by_cell[b0 + k]].query * d, c.mean.points,
                                   c.offset, Ks.col(k).data());
      }
      // R&W (2006) eq. 2.26 per expert: Var = k(x, x) - |L^-1 k_*|^2.
      c.chol.topLeftCorner(nu, nu).triangularView<Eigen::Lower>().solveInPlace(Ks);
      for (Index k = 0; k < nb; ++k) {
        var_of_pair[by_cell[b0 + k]] = std::clamp(k0 - Ks.col(k).squaredNorm(), 0.0, k0);
      }
    }
  }
  // Blend in the pairs' order (by query, then cell), so the sum does not depend on threads.
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    out(pairs[k].query) += pairs[k].weight * (var_of_pair[k] - k0);
  }
  return out;
}

Prediction SparseGpis::predict(const PointsRef& queries, bool gradient, bool hessian,
                               bool variance) const {
  exact_gp::require_dimension(dim_);
  check_points(queries, dim_, "queries");
  const Index m = queries.rows();
  const int d = dim_;
  RowMatrixXd storage;
  const double* x = dense_rows(queries, storage);
  Prediction p = exact_gp::mean_prediction(*this, x, m, gradient, hessian);
  if (!variance) return p;
  const double k0 = kernel_.radial(0.0).g0;
  // Var = sum_fine w_c Var_c + (1 - S_fine) V_coarse, where cells without observations have the
  // prior variance: level_variance gives sum w_c Var_c + (1 - S) k0 per level.
  p.variance = level_variance(fine_, x, m);
  if (!coarse_.cells.empty()) {
    // The fine blend's share of k0 is (1 - S_fine) k0; replace it by (1 - S_fine) V_coarse.
    const Eigen::VectorXd vc = level_variance(coarse_, x, m);
    for (Index i = 0; i < m; ++i) {
      double s_fine = 0.0;
      weighted_cells(fine_, x + i * d, [&](std::int32_t, double w) { s_fine += w; });
      p.variance(i) += (1.0 - s_fine) * (vc(i) - k0);
    }
  }
  for (Index i = 0; i < m; ++i) p.variance(i) = std::clamp(p.variance(i), 0.0, k0);
  return p;
}

void SparseGpis::set_hyperparameters(const Hyperparameters& h) {
  exact_gp::check_scales(h);
  exact_gp::assign_hyperparameters(h, kernel_, scales_, [&] {
    if (num_observations() == 0) return;
    // Every cell is refitted: the fine level keeps its cells, the coarse level is rebuilt (its
    // cell follows the length scale).
    const Index n = num_observations();
    const int d = dim_;
    Data data{data_.obs, RowMatrixXd(data_.obs.points.rows(), 1 + d), data_.prior, n};
    for (Index i = 0; i < n; ++i) {
      data.resid.row(i) = residual_row(data.obs, i, &data.prior(i, 0), &data.prior(i, 1));
    }
    std::vector<std::string> warn;
    std::vector<Index> all(n);
    for (Index i = 0; i < n; ++i) all[i] = i;
    Level fine;
    fine.grid = fine_.grid;
    LevelUpdate fine_update = level_update(fine, data, all, warn);
    Level coarse;
    coarse.grid = coarse_grid(fine_.grid);
    coarse.voxel = coarse.grid.cell_size / 3.0;
    LevelUpdate coarse_update;
    std::vector<std::int64_t> voxels;
    if (coarse.grid.cell_size > 0.0) {
      const std::vector<Index> keep = thinned(coarse, data.obs, 0, n, voxels);
      coarse_update = level_update(coarse, data, keep, warn);
    }
    apply(fine, std::move(fine_update));
    apply(coarse, std::move(coarse_update));
    coarse.voxels.insert(voxels.begin(), voxels.end());
    fine_ = std::move(fine);
    coarse_ = std::move(coarse);
    data_ = std::move(data);
    for (std::string& w : warn) warnings_.push_back(std::move(w));
  });
}

Hyperparameters SparseGpis::hyperparameters() const {
  return exact_gp::hyperparameters_of(kernel_, scales_);
}

Index SparseGpis::max_cell_observations() const {
  return std::max(fine_.max_cell_n, coarse_.max_cell_n);
}

Index SparseGpis::total_cell_observations() const {
  Index total = 0;
  for (const Cell& c : fine_.cells) total += static_cast<Index>(c.members.size());
  return total;
}

double SparseGpis::jitter() const {
  double j = 0.0;
  for (const Level* level : {&fine_, &coarse_}) {
    for (const Cell& c : level->cells) j = std::max(j, c.jitter);
  }
  return j;
}

std::size_t SparseGpis::memory_bytes() const {
  std::size_t b = 0;
  for (const Level* level : {&fine_, &coarse_}) {
    for (const Cell& c : level->cells) {
      b += sizeof(double) * (c.chol.size() + c.w.size()) + c.mean.bytes() +
           sizeof(Index) * (c.members.size() + c.offset.size());
    }
  }
  return b;
}

Observations SparseGpis::observations() const {
  const Observations& o = data_.obs;
  const Index n = data_.n;
  if (n == 0) return {};
  return {o.points.topRows(n),  o.normals.topRows(n),  o.has_normal.head(n),
          o.values.head(n),     o.value_noise.head(n), o.gradient_noise.topRows(n),
          o.input_noise.head(n)};
}

std::vector<std::string> SparseGpis::take_warnings() const {
  std::vector<std::string> out;
  out.swap(warnings_);
  return out;
}

}  // namespace gpis_grasp::gpis
