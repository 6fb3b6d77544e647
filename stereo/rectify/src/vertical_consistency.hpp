// The pair-level check of the tiles' vertical corrections V (rectify.cpp).
//
// Each tile fits its own V (a row shear and translation after its rectifying
// similarity S2, geometry::refine_vertical_alignment) from its SIFT matches:
// it absorbs what the RPCs get wrong, a relative bias that varies slowly
// over the chip. A tile whose matches are wrong in a consistent way (a
// repeated pattern matched one period off, all on the same few buildings)
// fits a V that agrees with them and with nothing else: its rows are then
// off by pixels although every fit statistic of its own looks good. So each
// tile's correction is compared with its neighbours' at the tile's own
// corners: the row shift a tile applies to a secondary pixel q is
//   row_shift(q) = (V S2 q).y - (S2 q).y,
// a function of the unrectified secondary pixel, so tiles with different
// S2 can be compared at the same q. A tile departs when, at one of its
// probes, its shift differs from the median of its fitted 8-neighbours'
// shifts there by more than max_departure_px; it then takes the
// neighbours' median shift at its probes' centroid as a translation-only V.
// Tiles with fewer than three fitted neighbours are not judged: the median
// of two is their mean, which one wrong neighbour moves as far as it likes. Every tile is judged against the fitted V's, not against
// replacements made in the same call.
// Tests: tests/stereo/rectify_test.cpp (VerticalConsistency.*).
#pragma once

#include <Eigen/Core>

#include <vector>

#include "tessera/core/image.hpp"

namespace tessera::stereo::detail {

struct TileRowCorrection {
  i64 col = 0, row = 0;           // the tile's place in the plan's grid
  bool fitted = false;            // V comes from matches (not an RPC-only tile)
  Eigen::Matrix3d S2 = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d V = Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector2d> probes;  // unrectified secondary pixels the tile covers (its core's corners)
};

// The row shift of a tile's correction at the secondary pixel q.
double row_shift(const TileRowCorrection& t, const Eigen::Vector2d& q);

struct VerticalDeparture {
  std::size_t tile = 0;           // index into the input
  double departure_px = 0;        // the largest |shift - neighbours' median| over the probes
  double translation_px = 0;      // the replacement V's translation
};

// The tiles (indices into `tiles`, in order) whose correction departs from
// their neighbours' by more than max_departure_px (> 0), with the
// replacement translation. Probes that are not finite are skipped.
std::vector<VerticalDeparture> find_vertical_departures(const std::vector<TileRowCorrection>& tiles,
                                                        double max_departure_px);

}  // namespace tessera::stereo::detail
