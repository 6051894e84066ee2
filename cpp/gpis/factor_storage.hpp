#pragma once
/// @file Square column-major storage for the dense GP's Cholesky factor, recycled when large.
///
/// Fresh memory is faulted in as the assembly first writes it (the kernel zeroes every page):
/// at 500-2000 points with normals that added 3-25 % of the factorisation's time to the fit
/// (docs/gpis.md). A storage of at least kRecycledBytes is its own mapping, 2 MiB aligned and
/// advised to transparent huge pages (a 512th of the faults; fresh fits closer to the
/// factorisation's time than on 4 KiB pages in the same benchmark run), and a freed one is
/// kept, one at a time, for the next storage that it holds, whose writes then land on pages
/// already mapped. A recycled storage and a fresh one start at the same alignment and are used
/// with the same leading dimension: LAPACK sees the same layout and gives the same bits.

#include <Eigen/Core>
#include <cstddef>

namespace gpis_grasp::gpis {

/// Storages at least this large are recycled.
constexpr std::size_t kRecycledBytes = std::size_t(32) << 20;

/// Uninitialised cap x cap column-major doubles (leading dimension cap).
class FactorStorage {
 public:
  FactorStorage() = default;
  /// Throws std::bad_alloc when the allocator has no memory for it.
  explicit FactorStorage(Eigen::Index capacity);
  FactorStorage(const FactorStorage& other);
  FactorStorage& operator=(const FactorStorage& other);
  FactorStorage(FactorStorage&& other) noexcept;
  FactorStorage& operator=(FactorStorage&& other) noexcept;
  ~FactorStorage();
  void swap(FactorStorage& other) noexcept;

  double* data() { return data_; }
  const double* data() const { return data_; }
  /// Rows (= columns = leading dimension): the capacity in unknowns.
  Eigen::Index rows() const { return cap_; }
  Eigen::Map<Eigen::MatrixXd> matrix() { return {data_, cap_, cap_}; }
  Eigen::Map<const Eigen::MatrixXd> matrix() const { return {data_, cap_, cap_}; }
  /// Whether this storage was a freed one's (its pages mapped already) rather than fresh memory.
  bool recycled() const { return recycled_; }

 private:
  double* data_ = nullptr;
  Eigen::Index cap_ = 0;
  std::size_t bytes_ = 0;  ///< allocated, at least 8 cap^2 (more when recycled from a larger one)
  bool recycled_ = false;
};

/// Bytes of the storage kept for the next factor (0 when none is kept).
std::size_t recycled_storage_bytes();

/// Frees the kept storage; returns its bytes.
std::size_t release_recycled_storage();

/// Whether storages from kRecycledBytes up that are mapped from now on are advised to
/// transparent huge pages (on by default; Linux); returns the setting it replaces.
bool set_huge_page_storage(bool on);

}  // namespace gpis_grasp::gpis
