#include "tessera/core/tile_grid.hpp"

#include "tessera/core/error.hpp"

namespace tessera {

TileGrid::TileGrid(i64 width, i64 height, i64 tile_size, i64 overlap)
    : TileGrid(Rect{0, 0, width, height}, tile_size, tile_size, overlap) {}

TileGrid::TileGrid(Rect extent, i64 tile_width, i64 tile_height, i64 overlap)
    : extent_(extent), tile_width_(tile_width), tile_height_(tile_height), overlap_(overlap) {
  if (extent.width <= 0 || extent.height <= 0)
    fail_input("tile grid: the raster must have a positive size, got ", extent.width, " x ", extent.height);
  if (tile_width <= 0 || tile_height <= 0)
    fail_input("tile grid: tile size must be positive, got ", tile_width, " x ", tile_height);
  if (overlap < 0) fail_input("tile grid: overlap must be >= 0, got ", overlap);
  constexpr i64 max_side = i64{1} << 40;
  if (extent.width > max_side || extent.height > max_side || tile_width > max_side || tile_height > max_side ||
      overlap > max_side)
    fail_input("tile grid: sizes above 2^40 pixels are not supported (raster ", extent.width, " x ",
               extent.height, ", tile ", tile_width, " x ", tile_height, ", overlap ", overlap, ")");
  cols_ = (extent.width + tile_width - 1) / tile_width;
  rows_ = (extent.height + tile_height - 1) / tile_height;
}

Tile TileGrid::tile(i64 col, i64 row) const {
  if (col < 0 || col >= cols_ || row < 0 || row >= rows_)
    fail_input("tile grid: tile (col ", col, ", row ", row, ") outside the grid of ", cols_, " x ", rows_, " tiles");
  Tile t;
  t.id = row * cols_ + col;
  t.col = col;
  t.row = row;
  t.core = Rect{extent_.x + col * tile_width_, extent_.y + row * tile_height_, tile_width_, tile_height_}
               .intersect(extent_);
  t.padded = t.core.expanded(overlap_);
  t.read = t.padded.intersect(extent_);
  return t;
}

Tile TileGrid::tile(i64 id) const {
  if (id < 0 || id >= size())
    fail_input("tile grid: tile id ", id, " outside 0..", size() - 1);
  return tile(id % cols_, id / cols_);
}

std::vector<i64> TileGrid::tiles_meeting(const Rect& r) const {
  std::vector<i64> ids;
  const Rect clipped = r.intersect(extent_);
  if (clipped.empty()) return ids;
  const i64 c0 = (clipped.x - extent_.x) / tile_width_, c1 = (clipped.right() - 1 - extent_.x) / tile_width_;
  const i64 r0 = (clipped.y - extent_.y) / tile_height_, r1 = (clipped.bottom() - 1 - extent_.y) / tile_height_;
  for (i64 row = r0; row <= r1; ++row)
    for (i64 col = c0; col <= c1; ++col) ids.push_back(row * cols_ + col);
  return ids;
}

}  // namespace tessera
