// One image's SIFT keypoints, detected once window by window and reused by
// every pair the image is in: the tie points of the bundle adjustment
// (stereo/prepare/bundle_adjust.hpp) and the per-tile matches of the
// rectification (stereo/rectify/rectify.hpp) read them instead of detecting
// again per pair. An AOI of n images has up to n (n - 1) / 2 pairs, and
// detection is most of the matching work.
//
// Method: the image is cut into square windows (cores of `window` pixels,
// the engine's tile grid from the top-left corner); SIFT (features.hpp,
// detect_sift) runs on each core plus `margin` pixels around it (NaN outside
// the image), so that keypoints near a core's edge see the same image as
// inside it; a window keeps the keypoints whose pixel lies in its core. Each
// window's keypoints are stored strongest first (detect_sift's total order),
// so the strongest N of a window are its first N. The windows are detected
// in parallel through the engine under the memory budget (about 260 bytes
// per window pixel, geometry::sift_detect_bytes); a budget that cannot hold
// one window makes the engine use smaller windows (down to 64 px), and the
// grid records the windows it ran with.
//
// File (write_keypoint_grid / read_keypoint_grid), little-endian:
//   "TESSKPGR", u32 version (1), u32 0, i64 width, height, window, margin,
//   i32 max_keypoints, octave_layers, f64 contrast_threshold,
//   edge_threshold, sigma, stretch_low_percentile, stretch_high_percentile,
//   u64 window count W, u64 keypoint count K;
//   W x (i64 x, y, width, height, u64 first keypoint);
//   K x (f64 x, f64 y, f32 size, f32 angle, f32 response, i32 octave);
//   K x 128 descriptor bytes; u64 hash_bytes of everything before it.
// Written atomically (a temporary name, renamed when complete).
//
// Conventions: keypoints in the image's pixel coordinates (features.hpp);
// band 0 of the image is detected.
// Failure modes: invalid options throw InputError naming the option; a file
// that is missing, truncated, corrupt or not a keypoint file throws
// InputError naming the file and what is wrong. A window without valid
// pixels has no keypoints (not an error).
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/rect.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/geometry/features.hpp"

namespace tessera::geometry {

struct KeypointGridOptions {
  i64 window = 500;  // core side (>= 64 px)
  i64 margin = 32;   // pixels detected around every core (>= 0)
  SiftOptions sift{.max_keypoints = 2000};  // max_keypoints: per window
  void validate() const;  // throws InputError naming the option
};

struct KeypointGrid {
  i64 width = 0, height = 0;      // the image's size
  KeypointGridOptions options;    // as detected (window: the side the engine ran with)
  std::vector<Rect> windows;      // cores, row-major
  std::vector<std::size_t> first; // window w's keypoints: [first[w], first[w + 1]) of set, strongest first
  KeypointSet set;

  // Window w's keypoints, at most max_keypoints of them (<= 0: all).
  KeypointSet window_keypoints(std::size_t w, int max_keypoints = 0) const;
  // The strongest max_keypoints keypoints whose pixel lies in r (<= 0: all).
  KeypointSet inside(const Rect& r, int max_keypoints) const;
  // Keeps the strongest per_window keypoints of every window.
  void keep_strongest(int per_window);
  std::int64_t bytes() const;     // held in memory
  // Throws InputError naming both files unless the grid is of an image of
  // this size (a keypoint file left from another image).
  void check_image(const RasterInfo& image, const std::string& grid_file, const std::string& image_file) const;
};

// Bytes a keypoint holds in a grid (position, size, angle, ... and its descriptor).
constexpr std::int64_t kGridKeypointBytes = 128 + sizeof(Keypoint);

// Detects the grid of band 0 of `image` (streamed: stream.threads and
// stream.memory_budget; its tile size is options.window).
KeypointGrid detect_keypoint_grid(const RasterSource& image, const KeypointGridOptions& options,
                                  StreamOptions stream = {});

void write_keypoint_grid(const KeypointGrid& grid, const std::filesystem::path& path);
// Reads a grid; max_per_window > 0 keeps that many of each window (the strongest).
KeypointGrid read_keypoint_grid(const std::filesystem::path& path, int max_per_window = 0);
// The same from bytes already in memory; `name` is what messages call them.
KeypointGrid parse_keypoint_grid(const std::string& bytes, const std::string& name, int max_per_window = 0);

}  // namespace tessera::geometry
