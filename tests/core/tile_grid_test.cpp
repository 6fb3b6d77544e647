// TileGrid: partition, halos, edge tiles, validation.
#include <gtest/gtest.h>

#include "tessera/core/error.hpp"
#include "tessera/core/tile_grid.hpp"

namespace tessera {

TEST(TileGrid, CoresPartitionTheChip) {
  const TileGrid grid(1234, 567, 500, 16);
  EXPECT_EQ(grid.cols(), 3);
  EXPECT_EQ(grid.rows(), 2);
  i64 area = 0;
  for (i64 id = 0; id < grid.size(); ++id) {
    const Tile t = grid.tile(id);
    EXPECT_EQ(t.id, id);
    EXPECT_FALSE(t.core.empty());
    area += t.core.area();
    for (i64 other = id + 1; other < grid.size(); ++other) EXPECT_TRUE(t.core.intersect(grid.tile(other).core).empty());
    EXPECT_EQ(t.padded, t.core.expanded(16));
    EXPECT_EQ(t.read, t.padded.intersect(Rect{0, 0, 1234, 567}));
  }
  EXPECT_EQ(area, 1234 * 567);
  const Tile last = grid.tile(2, 1);
  EXPECT_EQ(last.core, (Rect{1000, 500, 234, 67}));
  EXPECT_EQ(last.read, (Rect{984, 484, 250, 83}));
}

TEST(TileGrid, TilesMeeting) {
  const TileGrid grid(1000, 1000, 100, 0);
  EXPECT_EQ(grid.tiles_meeting(Rect{150, 150, 100, 10}), (std::vector<i64>{11, 12}));
  EXPECT_TRUE(grid.tiles_meeting(Rect{2000, 0, 5, 5}).empty());
}

TEST(TileGrid, RejectsBadParameters) {
  EXPECT_THROW(TileGrid(0, 10, 5, 0), InputError);
  EXPECT_THROW(TileGrid(10, 10, 0, 0), InputError);
  EXPECT_THROW(TileGrid(10, 10, 5, -1), InputError);
  EXPECT_THROW(TileGrid(10, 10, 5, 0).tile(4), InputError);
  try {
    TileGrid(10, 10, 5, -3);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("overlap must be >= 0, got -3"), std::string::npos) << e.what();
  }
}

}  // namespace tessera
