// The memory budget: what the process may still allocate, and the error for work beyond it.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include "gpis/memory.hpp"

namespace gpis_grasp::gpis {
namespace {

/// MemTotal of /proc/meminfo in bytes, 0 where it cannot be read.
std::uint64_t mem_total() {
  std::ifstream f("/proc/meminfo");
  std::string key;
  std::uint64_t kb = 0;
  while (f >> key >> kb) {
    if (key == "MemTotal:") return kb * 1024;
    f.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
  }
  return 0;
}

TEST(Memory, AvailableIsPositiveAndAtMostTheMachinesMemory) {
  const std::size_t avail = available_memory();
  EXPECT_GT(avail, 0u);
  const std::uint64_t total = mem_total();
  if (total == 0) GTEST_SKIP() << "no /proc/meminfo";
  EXPECT_LE(avail, total);
}

TEST(Memory, SmallWorkIsNotChecked) {
  EXPECT_EQ(memory_for(1e6), std::numeric_limits<std::size_t>::max());
  if (mem_total() > 0) {
    EXPECT_LE(memory_for(1e12), mem_total());
  }
}

TEST(Memory, BytesReadInGibAndMib) {
  EXPECT_EQ(readable_bytes(8.0 * 120000.0 * 120000.0), "107.3 GiB");
  EXPECT_EQ(readable_bytes(512.0 * 1024 * 1024), "512.0 MiB");
  EXPECT_EQ(readable_bytes(1024.0 * 1024 * 1024), "1.0 GiB");
}

TEST(Memory, RequireMemoryRefusesWithABadAllocThatSaysWhatAndHowMuch) {
  EXPECT_NO_THROW(require_memory(1e9, std::size_t(2) << 30, "the factor", "use fewer points"));
  // Unknown (unreadable) memory refuses nothing.
  EXPECT_NO_THROW(
      require_memory(1e30, std::numeric_limits<std::size_t>::max(), "the factor", "fewer"));
  try {
    require_memory(8.0 * 120000.0 * 120000.0, std::size_t(22) << 30,
                   "30000 observations with normals need 120000 unknowns: the Gram factor",
                   "use fewer points or a sparse GPIS");
    FAIL() << "no exception";
  } catch (const std::bad_alloc& e) {
    EXPECT_STREQ(e.what(),
                 "30000 observations with normals need 120000 unknowns: the Gram factor needs "
                 "107.3 GiB, more than the 22.0 GiB available; use fewer points or a sparse GPIS");
    EXPECT_NE(dynamic_cast<const InsufficientMemory*>(&e), nullptr);
  }
}

}  // namespace
}  // namespace gpis_grasp::gpis
