// Building masks from a DSM (DESIGN.md section 5 step 11): the cells of a
// LiDAR (or stereo) DSM that are building, told from the ground and from
// vegetation by their height above a ground model and by their shape.
//
// Method, per cell:
//  1. Ground model: the grey opening of the DSM (minimum, then maximum, over
//     a square of side max_building_m): it removes every object narrower than
//     that and follows the terrain under it.
//  2. Elevated: DSM - ground > min_height_m.
//  3. Roof-like: a quadratic surface fitted by least squares to the
//     fit_window_m square around the cell (every cell valid) has a Hessian
//     whose smaller principal curvature (in absolute value) is below
//     max_curvature (1/m). Planes (flat roofs, each side of a gable, and
//     the ridge between them, curved in one direction only) pass; tree
//     crowns, curved in every direction (domes, or rough), do not.
//  4. Roof cores: roof-like elevated cells, eroded by one cell (specks on
//     crowns go); then grown back over the elevated cells by the fit
//     window's half width plus one, which restores the roof cells beside
//     walls and corners that the fitting window straddled.
//
// Limits (stated, not hidden): on terrain sloping by s the opening lies up
// to s x max_building_m / 2 below the ground, so steep slopes read as
// elevated: lower max_building_m or raise min_height_m there. Buildings wider
// than max_building_m are partly taken as ground. Trees that touch a
// building may be grown into by step 4 (by at most its growth width).
//
// Conventions: mask 1 = building, 0 = anything else (also no data); the DSM
// is float32 heights with NaN for no data, cells cell_m wide.
// Streaming: a tile needs its core grown by building_mask_halo() cells, so
// the result is the same for every tile size and thread count
// (tests/stereo/building_mask_test.cpp).
// Failure modes: invalid options are InputError naming the option.
#pragma once

#include <cstdint>

#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"

namespace tessera::stereo {

struct BuildingMaskOptions {
  double min_height_m = 2.5;     // above the ground model (> 0)
  double max_building_m = 60;    // widest footprint the ground model removes (> 0)
  double fit_window_m = 2.0;     // side of the quadratic fit's window (>= 3 cells of the DSM)
  double max_curvature = 0.3;    // 1/m: the smaller principal curvature of a roof is below this
  void validate(double cell_m) const;
};

// Cells around a tile its mask depends on.
i64 building_mask_halo(double cell_m, const BuildingMaskOptions& options);

// The mask of mask.rect() from the heights in dsm (a rect holding mask.rect();
// cells within building_mask_halo() of dsm's edge see clipped windows).
struct BuildingMaskCounts {
  i64 cells = 0, valid = 0, elevated = 0, buildings = 0;
  void operator+=(const BuildingMaskCounts& o) {
    cells += o.cells, valid += o.valid, elevated += o.elevated, buildings += o.buildings;
  }
};
BuildingMaskCounts classify_buildings(View<const float> dsm, double cell_m, const BuildingMaskOptions& options,
                                      View<std::uint8_t> mask);

struct BuildingMaskSummary {
  BuildingMaskCounts counts;
  StreamSummary stream;
};

// Streamed: the mask (U8, the DSM's size) of a float32 DSM.
BuildingMaskSummary write_building_mask(const RasterSource& dsm, double cell_m, RasterSink& out,
                                        const BuildingMaskOptions& options, const StreamOptions& stream_options);

}  // namespace tessera::stereo
