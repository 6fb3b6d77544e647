// TileGrid: how a chip is cut into tiles.
//
// The chip extent (usually {0, 0, width, height}) is partitioned into core
// rectangles of tile_width x tile_height pixels, row-major from the top-left;
// the last column and row hold the remainder (edge tiles are smaller, never
// empty). Each tile also has
//   * padded: core grown by `overlap` pixels on every side, not clipped: the
//     rectangle a kernel with that halo reads (the engine fills what lies
//     outside the chip according to the input's EdgePolicy);
//   * read: padded clipped to the extent: what actually exists in the chip.
// Tile ids run 0 .. size()-1, id = row * cols() + col.
//
// Every parameter is validated on construction; a bad one throws InputError
// saying which parameter, its value and what is allowed.
#pragma once

#include <vector>

#include "tessera/core/rect.hpp"

namespace tessera {

struct Tile {
  i64 id = 0;
  i64 col = 0;
  i64 row = 0;
  Rect core;    // the pixels this tile owns (disjoint across tiles)
  Rect padded;  // core grown by the overlap, may extend outside the chip
  Rect read;    // padded clipped to the chip
};

class TileGrid {
 public:
  // Square tiles over {0, 0, width, height}.
  TileGrid(i64 width, i64 height, i64 tile_size = 500, i64 overlap = 0);
  TileGrid(Rect extent, i64 tile_width, i64 tile_height, i64 overlap);

  const Rect& extent() const { return extent_; }
  i64 tile_width() const { return tile_width_; }
  i64 tile_height() const { return tile_height_; }
  i64 overlap() const { return overlap_; }
  i64 cols() const { return cols_; }
  i64 rows() const { return rows_; }
  i64 size() const { return cols_ * rows_; }

  Tile tile(i64 id) const;              // 0 <= id < size(), else InputError
  Tile tile(i64 col, i64 row) const;
  // Ids of the tiles whose core meets r, in increasing order.
  std::vector<i64> tiles_meeting(const Rect& r) const;

 private:
  Rect extent_;
  i64 tile_width_, tile_height_, overlap_;
  i64 cols_, rows_;
};

}  // namespace tessera
