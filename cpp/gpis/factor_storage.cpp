#include "gpis/factor_storage.hpp"

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <new>
#include <utility>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "gpis/memory.hpp"

namespace gpis_grasp::gpis {
namespace {

/// The one kept storage. Never destroyed: a GP freed during the process's exit still finds it.
struct Kept {
  std::mutex mutex;
  double* data = nullptr;
  std::size_t bytes = 0;
};

Kept& kept() {
  static Kept* k = new Kept;
  return *k;
}

constexpr std::size_t kHugePage = std::size_t(2) << 20;

std::atomic<bool>& huge_pages() {
  static std::atomic<bool> on{true};
  return on;
}

/// A large storage: its own mapping, 2 MiB aligned and advised to transparent huge pages.
double* map_large(std::size_t& bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  bytes = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  const std::size_t span = bytes + kHugePage;
  void* raw = mmap(nullptr, span, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const auto base = reinterpret_cast<std::uintptr_t>(raw);
  const std::uintptr_t start = (base + kHugePage - 1) / kHugePage * kHugePage;
  if (start > base) munmap(raw, start - base);
  if (base + span > start + bytes) {
    munmap(reinterpret_cast<void*>(start + bytes), base + span - start - bytes);
  }
  if (huge_pages()) madvise(reinterpret_cast<void*>(start), bytes, MADV_HUGEPAGE);
  return reinterpret_cast<double*>(start);
#else
  void* p = std::malloc(bytes);
  if (p == nullptr) throw std::bad_alloc();
  return static_cast<double*>(p);
#endif
}

void unmap_large(double* data, std::size_t bytes) noexcept {
  if (data == nullptr) return;
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  munmap(data, bytes);
#else
  (void)bytes;
  std::free(data);
#endif
}

double* allocate(std::size_t need, std::size_t& bytes, bool& recycled) {
  recycled = false;
  if (need >= kRecycledBytes) {
    Kept& k = kept();
    double* stale = nullptr;
    std::size_t stale_bytes = 0;
    {
      std::lock_guard<std::mutex> lock(k.mutex);
      // At most twice the size asked for: a larger one would hold memory the factor never uses.
      if (k.data != nullptr && k.bytes >= need && k.bytes / 2 <= need) {
        bytes = std::exchange(k.bytes, 0);
        recycled = true;
        return std::exchange(k.data, nullptr);
      }
      stale = std::exchange(k.data, nullptr);
      stale_bytes = std::exchange(k.bytes, 0);
    }
    unmap_large(stale, stale_bytes);  // its memory back before the new storage takes some
    bytes = need;
    return map_large(bytes);
  }
  void* p = std::malloc(need);
  if (p == nullptr) throw std::bad_alloc();
  bytes = need;
  return static_cast<double*>(p);
}

void deallocate(double* data, std::size_t bytes) noexcept {
  if (data == nullptr) return;
  if (bytes >= kRecycledBytes) {
    bool keep = false;
    try {
      // Kept only while it is a small part of what the machine has left.
      keep = bytes <= available_memory() / 4;
    } catch (...) {
    }
    if (keep) {
      Kept& k = kept();
      double* stale = nullptr;
      std::size_t stale_bytes = 0;
      {
        std::lock_guard<std::mutex> lock(k.mutex);
        stale = std::exchange(k.data, data);
        stale_bytes = std::exchange(k.bytes, bytes);
      }
      unmap_large(stale, stale_bytes);
      return;
    }
    unmap_large(data, bytes);
    return;
  }
  std::free(data);
}

}  // namespace

FactorStorage::FactorStorage(Eigen::Index capacity) : cap_(capacity) {
  const std::size_t n = static_cast<std::size_t>(capacity);
  if (n > 0) data_ = allocate(8 * n * n, bytes_, recycled_);
}

FactorStorage::FactorStorage(const FactorStorage& other) : FactorStorage(other.cap_) {
  if (cap_ > 0) {
    std::memcpy(data_, other.data_, 8 * static_cast<std::size_t>(cap_) * std::size_t(cap_));
  }
}

FactorStorage& FactorStorage::operator=(const FactorStorage& other) {
  if (this != &other) {
    FactorStorage copy(other);
    swap(copy);
  }
  return *this;
}

FactorStorage::FactorStorage(FactorStorage&& other) noexcept
    : data_(std::exchange(other.data_, nullptr)),
      cap_(std::exchange(other.cap_, 0)),
      bytes_(std::exchange(other.bytes_, 0)),
      recycled_(std::exchange(other.recycled_, false)) {}

FactorStorage& FactorStorage::operator=(FactorStorage&& other) noexcept {
  if (this != &other) {
    FactorStorage gone(std::move(other));
    swap(gone);
  }
  return *this;
}

FactorStorage::~FactorStorage() { deallocate(data_, bytes_); }

void FactorStorage::swap(FactorStorage& other) noexcept {
  std::swap(data_, other.data_);
  std::swap(cap_, other.cap_);
  std::swap(bytes_, other.bytes_);
  std::swap(recycled_, other.recycled_);
}

std::size_t recycled_storage_bytes() {
  Kept& k = kept();
  std::lock_guard<std::mutex> lock(k.mutex);
  return k.bytes;
}

std::size_t release_recycled_storage() {
  Kept& k = kept();
  double* data = nullptr;
  std::size_t bytes = 0;
  {
    std::lock_guard<std::mutex> lock(k.mutex);
    data = std::exchange(k.data, nullptr);
    bytes = std::exchange(k.bytes, 0);
  }
  unmap_large(data, bytes);
  return bytes;
}

bool set_huge_page_storage(bool on) { return huge_pages().exchange(on); }

}  // namespace gpis_grasp::gpis
