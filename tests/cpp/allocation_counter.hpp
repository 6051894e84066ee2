#pragma once
// Heap allocations of the whole process, for tests that check a hot path allocates nothing.
// Link tests/cpp/allocation_counter.cpp (the CMake object library allocation_counter): it
// interposes malloc and its relatives, because Eigen's aligned allocations call malloc, not
// operator new (which in turn calls malloc, so both are seen). Under AddressSanitizer it counts
// through the sanitizer's allocation hooks, which see the same calls.

namespace gpis_grasp::testing {

/// The number of heap allocations (malloc, calloc, realloc, memalign and friends) so far.
long allocation_count();

}  // namespace gpis_grasp::testing
