// The factor storage: large ones kept after they are freed and handed to the next factor that
// they hold; small ones never kept; the kept one given back when work needs its memory.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include "gpis/factor_storage.hpp"
#include "gpis/memory.hpp"

namespace gpis_grasp::gpis {
namespace {

/// Capacity whose storage is just above the recycling threshold.
constexpr Eigen::Index kLarge = 2100;  // 35.3 MB
static_assert(8 * kLarge * kLarge >= Eigen::Index(kRecycledBytes));

/// A large storage's bytes: its own mapping, whole 2 MiB pages.
constexpr std::size_t mapped_bytes(Eigen::Index cap) {
  const std::size_t huge = std::size_t(2) << 20;
  return (8 * std::size_t(cap) * std::size_t(cap) + huge - 1) / huge * huge;
}

/// The VmFlags of the mapping of /proc/self/smaps that holds p ("" when none does).
std::string vm_flags(const void* p) {
  std::ifstream smaps("/proc/self/smaps");
  const auto at = reinterpret_cast<std::uintptr_t>(p);
  bool inside = false;
  for (std::string line; std::getline(smaps, line);) {
    std::uintptr_t lo = 0, hi = 0;
    char dash = 0;
    std::istringstream head(line);
    if (head >> std::hex >> lo >> dash >> hi && dash == '-') {
      inside = lo <= at && at < hi;
    } else if (inside && line.rfind("VmFlags:", 0) == 0) {
      return line.substr(8) + " ";
    }
  }
  return "";
}

TEST(FactorStorage, ALargeFreedStorageIsKeptAndHandedToTheNextOfItsSize) {
  release_recycled_storage();
  const double* first = nullptr;
  {
    FactorStorage a(kLarge);
    first = a.data();
    EXPECT_EQ(a.rows(), kLarge);
  }
  EXPECT_EQ(recycled_storage_bytes(), mapped_bytes(kLarge));
  FactorStorage b(kLarge);
  EXPECT_EQ(b.data(), first);
  EXPECT_EQ(recycled_storage_bytes(), 0u);
}

TEST(FactorStorage, SmallStoragesAreNotKeptNorTakeTheKeptOne) {
  release_recycled_storage();
  { FactorStorage small(100); }
  EXPECT_EQ(recycled_storage_bytes(), 0u);
  { FactorStorage a(kLarge); }
  const std::size_t kept = recycled_storage_bytes();
  EXPECT_GT(kept, 0u);
  { FactorStorage small(1000); }  // 8 MB: below the threshold, from the allocator
  EXPECT_EQ(recycled_storage_bytes(), kept);
  release_recycled_storage();
}

TEST(FactorStorage, TheKeptOneServesUpToTwiceItsNeedAndIsFreedForALargerOne) {
  release_recycled_storage();
  { FactorStorage a(kLarge); }
  {
    FactorStorage slightly_smaller(kLarge - 50);  // 33.6 MB: within half of the kept one
    EXPECT_EQ(recycled_storage_bytes(), 0u);
  }
  // slightly_smaller kept its allocation's full size.
  EXPECT_EQ(recycled_storage_bytes(), mapped_bytes(kLarge));
  {
    FactorStorage larger(kLarge + 10);  // does not fit in the kept one: freed first
    EXPECT_EQ(recycled_storage_bytes(), 0u);
  }
  release_recycled_storage();
}

TEST(FactorStorage, ALargeStorageIsItsOwnMappingOnHugePages) {
  release_recycled_storage();
  {
    FactorStorage a(kLarge);
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(a.data()) % (std::size_t(2) << 20), 0u);
#if defined(__linux__)
    EXPECT_NE(vm_flags(a.data()).find(" hg "), std::string::npos) << vm_flags(a.data());
    a.data()[8 * kLarge * kLarge / 8 - 1] = 1.0;  // its last byte is its own
#endif
  }
  release_recycled_storage();
#if defined(__linux__)
  const bool was = set_huge_page_storage(false);
  EXPECT_TRUE(was);
  {
    FactorStorage b(kLarge);
    EXPECT_EQ(vm_flags(b.data()).find(" hg "), std::string::npos) << vm_flags(b.data());
    EXPECT_NE(vm_flags(b.data()), "");  // the mapping was found
  }
  release_recycled_storage();
  EXPECT_FALSE(set_huge_page_storage(true));
#endif
}

TEST(FactorStorage, CopiesAndMovesKeepTheContents) {
  FactorStorage a(40);
  for (Eigen::Index i = 0; i < 40 * 40; ++i) a.data()[i] = double(i);
  const FactorStorage copy(a);
  EXPECT_NE(copy.data(), a.data());
  EXPECT_EQ(std::memcmp(copy.data(), a.data(), 8 * 40 * 40), 0);
  const double* p = a.data();
  FactorStorage moved(std::move(a));
  EXPECT_EQ(moved.data(), p);
  EXPECT_EQ(moved.rows(), 40);
  EXPECT_EQ(moved.matrix()(3, 2), 83.0);
  FactorStorage assigned;
  assigned = copy;
  EXPECT_EQ(assigned.matrix()(39, 39), double(40 * 40 - 1));
  FactorStorage empty(0);
  EXPECT_EQ(empty.data(), nullptr);
}

TEST(FactorStorage, WorkThatDoesNotFitBesideTheKeptOneFreesIt) {
  release_recycled_storage();
  { FactorStorage a(kLarge); }
  ASSERT_GT(recycled_storage_bytes(), 0u);
  memory_for(1e18);  // more than any machine has
  EXPECT_EQ(recycled_storage_bytes(), 0u);
}

}  // namespace
}  // namespace gpis_grasp::gpis
