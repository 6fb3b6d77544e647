// Median fusion of many DSMs (DESIGN.md section 5, step 8): per cell of an
// output grid, the median of the valid heights the input DSMs give it, with
// the count of those heights and their NMAD (1.4826 x the median absolute
// deviation from the median; 0 for one height).
//
// Grids: an input on the output grid's cells (same zone and cell size, cell
// edges on the same lines, any extent) is read as it is; any other input is
// resampled at the output cells' centres: bilinear between its four cell
// centres around the point (NaN when one of them is), through the analytic
// UTM when its zone differs. The default output grid covers every input's
// extent with the first input's cells (its lattice, extended).
//
// Streaming: one tile kernel over the output grid whose input ports are the
// DSMs, each read over the window the tile needs of it (empty, and not read,
// when the input does not reach the tile). Memory is the tiles in flight
// times the inputs' windows: for many inputs the engine takes smaller tiles
// (down to 16 cells), so the budget holds whatever the number of inputs, and
// the time grows linearly with it. Results do not depend on the tile size or
// thread count.
//
// Conventions: heights in metres, NaN = no data (an input's nodata value is
// read as NaN); the grid as geometry/dsm_grid.hpp.
// Failure modes: no inputs, an input that is not a single-band north-up UTM
// raster (read_dsm_grid's errors, naming the file), or invalid options are
// InputErrors.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/dsm_grid.hpp"

namespace tessera::stereo {

struct FuseOptions {
  std::optional<geometry::DsmGrid> grid;  // empty: the inputs' union on the first input's cells
  int min_count = 1;                      // cells with fewer valid heights stay NaN (>= 1)
  bool cog = false;                       // write_fused_dsm(): Cloud Optimized GeoTIFFs
  StreamOptions stream;
  void validate() const;
};

// One input DSM: its pixels and its grid.
struct FuseInput {
  const RasterSource* heights = nullptr;
  geometry::DsmGrid grid;
  double height_offset_m = 0;  // added to every height it gives (align.hpp moves a LiDAR with it)
};

struct FuseSummary {
  geometry::DsmGrid grid;
  int inputs = 0, resampled_inputs = 0;
  i64 cells = 0, valid_cells = 0;
  double completeness = 0;
  double mean_count = 0;                  // valid heights per valid cell
  double median_nmad_m = 0;               // over valid cells with two heights or more
  StreamSummary stream;
  double seconds = 0;
  std::string brief() const;
  nlohmann::json to_json() const;
};

// The default output grid of `inputs` (see the header comment).
geometry::DsmGrid union_grid(const std::vector<FuseInput>& inputs);

// Streams the fusion into heights (float32), counts (uint16) and nmad
// (float32), each of the grid's size; counts and nmad may be null. The
// caller commits the chips.
FuseSummary fuse_dsms(const std::vector<FuseInput>& inputs, ChipFile& heights, ChipFile* counts, ChipFile* nmad,
                      const FuseOptions& options);

// fuse_dsms() with files: opens the inputs, writes OUT.tif (float32 GeoTIFF,
// NaN nodata), with count_out / nmad_out those rasters, and OUT.json (the
// summary); every file published atomically.
FuseSummary write_fused_dsm(const std::vector<std::filesystem::path>& inputs, const std::filesystem::path& out,
                            const std::filesystem::path& count_out, const std::filesystem::path& nmad_out,
                            const FuseOptions& options);

}  // namespace tessera::stereo
