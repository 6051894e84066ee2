#pragma once
/// @file A GPIS for many observations: local exact GPs (experts) on a regular grid of cells,
/// blended by a smooth partition of unity, on two levels.
///
/// Same model as Gpis (kernel, prior mean, value and gradient observations with per-observation
/// noise). Each expert is the exact GP posterior of the residual f - m given the observations in
/// its cell's data box. On one level the blend is F(x) = sum_c w_c(x) r_c(x) over the cells with
/// observations, w_c a tensor product of 1D weights
///   psi_i(t) = s((t - a_i) / (2 delta h) + 1/2) - s((t - a_{i+1}) / (2 delta h) + 1/2)
/// (a_i = o + i h the cell faces, s the quintic smoothstep, C^2). The psi_i of all cells sum to
/// exactly 1; cells without observations are left out (their residual is 0), so S = sum_c w_c is
/// 1 among the data and falls to 0 away from them. Cell c's weight lives on its box grown by
/// delta h per side; its data box is that grown by a further mu h (the margin).
///
/// The fine level holds every observation. When its cells are much smaller than the kernel's
/// length scale (dense data), a coarse level of cells about a length scale across, each an expert
/// on one observation per voxel of a third of its cell, carries the residual where the fine
/// cells hold no data (inside the object, a length scale or so off the surface):
///   f(x) = m(x) + F_fine(x) + (1 - S_fine(x)) F_coarse(x).
/// Far from all data f is the prior mean; the weights' derivatives enter the gradient and Hessian
/// exactly. An observation belongs to the few cells whose data box holds it: adding one refits
/// (by an incremental Cholesky update) only those. The variance is blended the same way, with the
/// prior variance for cells without observations; each expert's is at least the exact GP's.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "gpis/gpis.hpp"
#include "gpis/kernel.hpp"
#include "gpis/observations.hpp"
#include "gpis/potential.hpp"

namespace gpis_grasp::gpis {

/// The grid of a SparseGpis: cell edge h, the blending overlap delta and the data margin mu (both
/// in cells, per side), and the grid's origin (a corner of cell 0).
struct SparseGrid {
  double cell_size = 0.0;  ///< h > 0, or 0: chosen from the first observations
  double overlap = 0.25;   ///< delta in (0, 0.5): weights blend over 2 delta h across each face
  double margin = -1.0;    ///< mu >= 0: data beyond the blending zone each expert sees; < 0: auto
  Eigen::VectorXd origin;  ///< (d,), or empty: the first observations' bounding-box centre
};

/// A GPIS of local experts (see the file comment). Mutable only through add() and
/// set_hyperparameters(); both are atomic: when they throw, the GP keeps its earlier state.
class SparseGpis : public Potential {
 public:
  /// Points per cell that an automatic cell size aims for (observations on a surface).
  static constexpr double kTargetPointsPerCell = 16.0;
  /// A coarse level joins when the fine cells are smaller than the length scale over this.
  static constexpr double kCoarseAbove = 0.5;
  /// The automatic margin: 0.5 cells up to this many observations in the first add, 0.25 up to
  /// 4 times as many, 0 above. An expert's cost grows as (1 + 2 overlap + 2 margin)^7 at a given
  /// density, and dense data pin the surface within the box already.
  static constexpr double kWideMarginUpTo = 4000.0;

  /// Prior mean: `prior_mean` when given (its dim fixes the GP's), else the constant `bias`.
  /// Throws std::invalid_argument for a grid with cell_size < 0, overlap outside (0, 0.5) or a
  /// margin that is not finite (negative: chosen at the first add).
  SparseGpis(const Kernel& kernel, double bias = 1.0,
             std::shared_ptr<const Potential> prior_mean = nullptr, SparseGrid grid = {});

  /// As Gpis::add. The first call fixes the grid when it was not given: the origin at the points'
  /// bounding-box centre, a cell size with about kTargetPointsPerCell points per occupied cell
  /// (one cell twice the points' extent, at least the length scale, for fewer than
  /// 4 kTargetPointsPerCell points) and the margin (kWideMarginUpTo). Cost: O(k^3) per touched
  /// cell of k unknowns, O(k^2) per new unknown where a cell already had observations. Throws
  /// std::invalid_argument also for points beyond 2.6e5 cells of the origin.
  void add(const PointsRef& points, const std::optional<RowMatrixXd>& normals,
           const std::optional<Eigen::VectorXd>& values, const Eigen::VectorXd& value_noise,
           const RowMatrixXd& gradient_noise, const std::optional<RowMatrixXd>& point_covariance);

  /// As Gpis::add_observations: observations as observations() returns them.
  void add_observations(const Observations& o);

  /// Posterior at queries (M, d): mean, gradient and Hessian exact for the blended model; the
  /// variance blended as in the file comment. Without observations it is the prior.
  Prediction predict(const PointsRef& queries, bool gradient = true, bool hessian = false,
                     bool variance = true) const;

  // Potential interface: the posterior mean. Allocation-free after warm-up on each thread (for a
  // C++ prior mean).
  int dim() const override { return dim_; }
  void evaluate_into(const double* x, Eigen::Index n, double* value, double* gradient,
                     double* hessian) const override;

  /// Refits every cell with other hyperparameters (the grid stays).
  void set_hyperparameters(const Hyperparameters& h);
  Hyperparameters hyperparameters() const;

  const Kernel& kernel() const { return kernel_; }
  std::shared_ptr<const Potential> prior_mean() const { return prior_; }
  double bias() const { return bias_; }
  /// The grid; cell_size 0 and an empty origin until the first observations fix them.
  const SparseGrid& grid() const { return fine_.grid; }
  /// The coarse level's cell edge, 0 when it is not used.
  double coarse_cell_size() const { return coarse_.grid.cell_size; }
  /// Cells of the coarse level holding (thinned) observations.
  Eigen::Index num_coarse_cells() const { return static_cast<Eigen::Index>(coarse_.cells.size()); }
  Eigen::Index num_observations() const { return data_.n; }
  /// The observations as held (a copy: storage keeps spare rows for cheap appends).
  Observations observations() const;
  /// Cells holding observations in their data box.
  Eigen::Index num_cells() const { return static_cast<Eigen::Index>(fine_.cells.size()); }
  /// The most observations one expert (of either level) holds (its Gram matrix has up to (1 + d)
  /// times as many rows).
  Eigen::Index max_cell_observations() const;
  /// Observations summed over the fine cells: each counts once per data box that holds it.
  Eigen::Index total_cell_observations() const;
  /// The largest diagonal jitter any expert needed, relative to the prior variance (0 normally).
  double jitter() const;
  /// Bytes held by the experts' factors, weights and copies of their points.
  std::size_t memory_bytes() const;
  std::vector<std::string> take_warnings() const;

  /// The grid a first add of `points` fixes: the constructor's grid with what it left to choose
  /// (cell size, margin, origin) chosen as add() does.
  SparseGrid chosen_grid(const PointsRef& points) const;
  /// The coarse level's grid for fine grid g (under the current hyperparameters), or cell_size 0
  /// when the fine cells are large enough. Its thinning voxel is a third of its cell.
  SparseGrid coarse_grid(const SparseGrid& g) const;

 private:
  struct Cell {
    std::int64_t key = 0;
    std::vector<Eigen::Index> members;  ///< global observation indices, ascending
    std::vector<Eigen::Index> offset;   ///< first unknown of each member, plus the count at the end
    Eigen::MatrixXd chol;  ///< lower Cholesky factor of the noisy Gram matrix, top-left corner
    Eigen::VectorXd w;     ///< L^-1 y
    double jitter = 0.0;
    exact_gp::MeanWeights mean;  ///< alpha = L^-T w laid out for the streamed evaluation
  };

  /// Observations with their residual targets: what the experts are fitted to. Rows [0, n) are
  /// held; the arrays have spare rows beyond, so that a touch appends without copying them all.
  struct Data {
    Observations obs;
    RowMatrixXd resid;  ///< targets minus the prior mean, value then gradient, (1 + d) columns
    RowMatrixXd prior;  ///< m and grad m at each observation, (1 + d) columns
    Eigen::Index n = 0;
  };

  /// One grid of experts. The fine level conditions on every observation; the coarse level (used
  /// when the fine cells are much smaller than the kernel's length scale) on one observation per
  /// voxel of a third of its cell, the first in index order, and carries the residual away from
  /// the fine level's reach, over the distances the kernel correlates.
  struct Level {
    SparseGrid grid;
    double voxel = 0.0;  ///< thinning voxel edge; 0: every observation
    std::vector<Cell> cells;
    std::unordered_map<std::int64_t, std::int32_t> index;
    std::unordered_set<std::int64_t> voxels;  ///< occupied voxels (coarse level)
    Eigen::Index max_cell_n = 0;
  };

  /// Up to 2 cells per axis hold a point in their weight's support.
  struct Candidates {
    int count[3] = {0, 0, 0};
    std::int64_t index[3][2];
    double psi[3][2], dpsi[3][2], d2psi[3][2];
  };

  /// A level's blend at one query: F = sum_c w_c r_c over its cells with observations and
  /// S = sum_c w_c, with gradients (d) and Hessians (d x d).
  struct Blend {
    double F, S;
    double gF[3], gS[3];
    double HF[9], HS[9];
  };

  /// Packs d cell indices (each within +-2^20) into one key.
  static std::int64_t key_of(const std::int64_t* index, int d);
  /// Cells along `axis` whose box grown by `grow` cells holds coordinate t: [lo, hi] (empty when
  /// hi < lo, also for coordinates beyond the grid's index range).
  static void index_range(const SparseGrid& g, double t, int axis, double grow, std::int64_t& lo,
                          std::int64_t& hi);
  void candidates(const SparseGrid& g, const double* q, bool derivs, Candidates& out) const;
  Eigen::RowVectorXd residual_row(const Observations& o, Eigen::Index i, const double* m_value,
                                  const double* m_grad) const;
  /// Fits a cell from scratch (jitter escalation as in Gpis); returns a warning or empty.
  std::string fit_cell(const Data& data, Cell& c, double start_jitter) const;
  /// Cell `old` with more members: c.members is old's followed by the new ones. A Cholesky update
  /// writes the new rows into old's spare capacity when it has enough (c.chol then stays empty:
  /// the caller moves old's factor over on commit), else into c.chol. False when a pivot fails
  /// (nothing is written then; the caller refits).
  bool extend_cell(const Data& data, const Cell& old, Cell& c) const;
  /// alpha = L^-T w and the structure-of-arrays copies, from the factor held in chol.
  void finish_cell(const Data& data, Cell& c, const Eigen::MatrixXd& chol) const;
  /// The cells of a level that conditioning on observations `fresh` (global indices, ascending)
  /// of `data` changes, refitted aside: slot -1 for a new cell.
  struct LevelUpdate {
    std::vector<std::int64_t> keys;
    std::vector<std::int32_t> slots;
    std::vector<Cell> cells;
  };
  LevelUpdate level_update(const Level& level, const Data& data,
                           const std::vector<Eigen::Index>& fresh,
                           std::vector<std::string>& warn) const;
  static void apply(Level& level, LevelUpdate&& u);
  /// The observations among [begin, n) that the coarse level keeps (the first in a voxel not yet
  /// occupied), with their voxels' keys in `new_voxels`.
  std::vector<Eigen::Index> thinned(const Level& level, const Observations& o, Eigen::Index begin,
                                    Eigen::Index end, std::vector<std::int64_t>& new_voxels) const;
  void condition(const Observations& o);
  void blend_level(const Level& level, const double* q, bool derivs, bool hess, double* scratch,
                   Blend& b) const;
  /// Adds the blended residual and its derivatives at one query.
  void blend_one(const double* q, double* value, double* gradient, double* hessian,
                 double* scratch) const;
  /// An expert's residual mean r, gradient g (d) and Hessian H (d x d) at one query.
  void expert(const Cell& c, const double* q, bool derivs, bool hess, double* scratch, double& r,
              double* g, double* H) const;
  /// Calls visit(cell slot, weight) for each cell of `level` with observations whose weight is
  /// positive at q.
  template <class Visit>
  void weighted_cells(const Level& level, const double* q, const Visit& visit) const;
  /// Blended variance of one level's cells at queries x (m, d): per query sum_c w_c Var_c + (1 -
  /// sum_c w_c) k(0) over its cells with observations.
  Eigen::VectorXd level_variance(const Level& level, const double* x, Eigen::Index m) const;

  Kernel kernel_;
  double bias_;
  std::shared_ptr<const Potential> prior_;
  int dim_ = 0;
  exact_gp::Scales scales_;

  Data data_;
  Level fine_;
  Level coarse_;  ///< grid.cell_size 0 when not used
  mutable std::vector<std::string> warnings_;
};

}  // namespace gpis_grasp::gpis
