// The factor storage: large ones kept after they are freed and handed to the next factor that
// they hold; small ones never kept; the kept one given back when work needs its memory.
#include <gtest/gtest.h>

#include <cstring>

#include "gpis/factor_storage.hpp"
#include "gpis/memory.hpp"

namespace gpis_grasp::gpis {
namespace {

/// Capacity whose storage is just above the recycling threshold.
constexpr Eigen::Index kLarge = 2100;  // 35.3 MB
static_assert(8 * kLarge * kLarge >= Eigen::Index(kRecycledBytes));

TEST(FactorStorage, ALargeFreedStorageIsKeptAndHandedToTheNextOfItsSize) {
  release_recycled_storage();
  const double* first = nullptr;
  {
    FactorStorage a(kLarge);
    first = a.data();
    EXPECT_EQ(a.rows(), kLarge);
  }
  EXPECT_EQ(recycled_storage_bytes(), std::size_t(8 * kLarge * kLarge));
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
  EXPECT_EQ(recycled_storage_bytes(), std::size_t(8 * kLarge * kLarge));
  {
    FactorStorage larger(kLarge + 10);  // does not fit in the kept one: freed first
    EXPECT_EQ(recycled_storage_bytes(), 0u);
  }
  release_recycled_storage();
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
