// AOI chips (DESIGN.md section 5, step 1): the window of each full scene
// that covers an AOI polygon, cut out by windowed reads (a scene is never
// read whole: the engine streams the window through the memory budget), with
// the RPC shifted to the chip's origin.
//
// The window: the polygon's vertices (and 8 points along every edge)
// projected into the image by its RPC at the lowest and highest height of the
// scene, their bounding box grown by `margin_px` and rounded out to whole
// pixels. An image the window misses entirely does not cover the AOI (it is
// skipped, with the reason); one that covers it in part is clipped to the
// image (PartialCover::Clip) or skipped (PartialCover::Skip).
//
// Per chip in `out_dir`: <id>.tif (the window's pixels, every band, the
// scene's type; the RPC cropped, rpc.hpp's crop(), in the GeoTIFF RPC tags;
// the scene's geotransform moved to the window, when it has one),
// <id>_RPC.TXT (the same RPC as a sidecar) and <id>.IMD (the scene's, copied
// as is, when it has one); chips.json lists every image with its window or
// why it was skipped. Every file is published atomically.
//
// Conventions: pixel-centre coordinates (rpc.hpp); a chip's pixel (0, 0) is
// the scene's pixel (window.x, window.y), so chip RPC(X) = scene RPC(X) -
// (window.x, window.y) exactly.
// Failure modes (InputError naming the file): an image without a readable
// RPC, a polygon vertex the RPC cannot project, invalid options, an output
// folder that holds an input.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "tessera/core/rect.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/stereo/pair_selection.hpp"

namespace tessera::stereo {

enum class PartialCover { Clip, Skip };
// "clip", "skip"; InputError otherwise.
PartialCover parse_partial_cover(const std::string& name);

struct ChipOptions {
  double height_min = 0, height_max = 0;  // the scene's heights above the ellipsoid (min <= max)
  i64 margin_px = 32;                     // around the projected polygon (>= 0)
  PartialCover partial = PartialCover::Clip;
  StreamOptions stream;                   // the windowed copy's budget and threads
  void validate() const;
};

// The window of `rpc`'s image (extent `image`) that covers the polygon, and
// whether it had to be clipped; an empty window when it misses the image.
struct ChipWindow {
  Rect window;
  bool clipped = false;
};
ChipWindow aoi_window(const geometry::RpcModel& rpc, const Rect& image,
                      const std::vector<std::array<double, 2>>& polygon_lonlat, const ChipOptions& options);

struct ChipResult {
  std::string id;
  std::filesystem::path image, chip;  // chip empty when skipped
  Rect window;
  bool clipped = false;
  std::string skipped;  // why, when skipped
  nlohmann::json to_json() const;
};

std::vector<ChipResult> cut_chips(const std::vector<AoiImage>& images,
                                  const std::vector<std::array<double, 2>>& polygon_lonlat,
                                  const std::filesystem::path& out_dir, const ChipOptions& options);

}  // namespace tessera::stereo
