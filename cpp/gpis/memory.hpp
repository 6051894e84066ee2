#pragma once
/// @file How much memory the process may still use, and the error for work that needs more.
///
/// The dense GP's factor grows as 8 n_u^2 bytes: past the machine's memory an allocation either
/// fails with a bare std::bad_alloc or, with overcommit, succeeds and the kernel's OOM killer ends
/// the process later. The GP counts what an operation needs and refuses it beforehand instead.

#include <cstddef>
#include <new>
#include <string>
#include <utility>

namespace gpis_grasp::gpis {

/// Work refused before allocating because it needs more memory than available_memory(). A
/// std::bad_alloc, so that callers catching allocation failures catch it (and Python sees a
/// MemoryError), carrying a message that says what needed how much.
class InsufficientMemory : public std::bad_alloc {
 public:
  explicit InsufficientMemory(std::string message) : message_(std::move(message)) {}
  const char* what() const noexcept override { return message_.c_str(); }

 private:
  std::string message_;
};

/// Bytes the process can still allocate without swapping or being killed: MemAvailable of
/// /proc/meminfo (RAM, not swap), capped by the memory cgroup's limit less its usage (cgroup v2
/// memory.max and memory.current, or v1 memory.limit_in_bytes and memory.usage_in_bytes, both
/// less the reclaimable inactive file cache). SIZE_MAX where none of these can be read.
std::size_t available_memory();

/// Work needing less than this many bytes is not checked (memory_for() gives "unknown"): reading
/// the limits costs tens of microseconds, much more than a small prediction or update, and an
/// allocation this small either succeeds or fails in the allocator anyway.
constexpr double kCheckedBytes = 64.0 * 1024 * 1024;

/// available_memory() for work that needs `bytes`, SIZE_MAX (unknown) below kCheckedBytes. When
/// the work does not fit, the factor storage kept for reuse (factor_storage.hpp) is freed first.
std::size_t memory_for(double bytes);

/// A byte count for messages, in GiB with one decimal ("107.3 GiB"), MiB below 1 GiB.
std::string readable_bytes(double bytes);

/// Throws InsufficientMemory("<what> needs <bytes>, more than the <available> available; <advice>")
/// when bytes > available.
void require_memory(double bytes, std::size_t available, const std::string& what,
                    const std::string& advice);

}  // namespace gpis_grasp::gpis
