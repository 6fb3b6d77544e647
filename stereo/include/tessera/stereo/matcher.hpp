// Stereo matchers as streaming tile kernels: our SGM (sgm.hpp) or OpenCV's
// StereoSGBM (matcher_opencv.hpp), behind one set of options, so that the
// CLI, the benchmarks and the dataset evaluation run either on any raster
// pair with bounded memory.
//
// Conventions as in sgm.hpp: the left raster is the reference, D(p) = q_x -
// p_x in [dmin, dmax], float32 output with NaN = invalid; the right-view
// disparity (optional) is D_R(q) = p_x - q_x.
//
// Tiling: the left input of a tile is its core grown by `path_margin` on
// every side (plus max(|dmin|, |dmax|) when the right-view disparity is
// wanted, since a right pixel's matches lie that far away), replicated at
// the raster's edges; the right input is the left window widened by the
// disparity range [dmin, dmax] (NaN outside the raster, i.e. no match).
// Paths are truncated at the window's border, so tiled output differs from
// a whole-image run on a small fraction of pixels: tests/stereo/
// matcher_tile_test.cpp measures it (the target is < 0.5 % of pixels
// differing by more than 1 px). Results do not depend on the thread count.
// Memory: SGM's summed cost volume (W x H x D x 2 bytes of the padded tile)
// and path buffers are per-worker scratch (allocated once per worker);
// OpenCV's buffers are declared as per-tile bytes.
//
// The intensity normalization must be the same for every tile: the
// kernel requires an explicit range, and match_rasters() computes the left
// raster's min and max when the options leave it unset.
// Failure modes: invalid options, mismatched rasters or a budget too small
// for one tile throw InputError before any pixel moves.
#pragma once

#include <memory>
#include <string>

#include "tessera/core/kernel.hpp"
#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/stereo/matcher_opencv.hpp"
#include "tessera/stereo/sgm.hpp"

namespace tessera::stereo {

enum class MatcherAlgo { Sgm, OpenCvSgbm };
// "sgm", "opencv-sgbm"; parse throws InputError naming the choices.
std::string matcher_algo_name(MatcherAlgo a);
MatcherAlgo parse_matcher_algo(const std::string& name);

struct MatcherOptions {
  MatcherAlgo algo = MatcherAlgo::Sgm;
  // The disparity range; copied into sgm and opencv (their own dmin/dmax
  // are ignored).
  int dmin = 0;
  int dmax = 63;
  SgmOptions sgm;
  OpenCvSgbmOptions opencv;
  // Halo on every side of a tile, for path truncation and the census
  // window; 0..4096.
  i64 path_margin = 48;
  bool right_disparity = false;  // SGM only

  // The per-algorithm options with the common fields applied.
  SgmOptions sgm_options() const;
  OpenCvSgbmOptions opencv_options() const;
  std::string validate() const;  // empty when valid
  void check() const;
};

// A tile kernel for tiles of at most tile_width x tile_height pixels.
// Inputs: 0 = left, 1 = right (f32, converted by the engine); outputs: 0 =
// disparity (f32), and 1 = right-view disparity when requested. The
// intensity range of the options must be set.
std::unique_ptr<TileKernel> make_matcher_kernel(const MatcherOptions& options, i64 tile_width, i64 tile_height);

struct MatchSummary {
  StreamSummary stream;
  MatcherAlgo algo = MatcherAlgo::Sgm;
  i64 width = 0, height = 0;
  int disparities = 0;
  double intensity_min = 0, intensity_max = 0;  // the normalization used
  i64 valid = 0;                                // pixels with a disparity
  double seconds = 0;                           // including the intensity scan
  // Million disparity evaluations per second: width * height * D / seconds.
  double mde_per_s() const;
  std::string brief() const;
};

// The finite min and max of band 0 of a raster, read in strips of rows.
std::pair<double, double> raster_intensity_range(const RasterSource& source);

// Streams the matcher over the left raster's extent. The sinks must have
// the left (disparity) and right (right_disparity, may be null) raster sizes,
// one band, f32; a right-view disparity needs rasters of the same size.
MatchSummary match_rasters(const RasterSource& left, const RasterSource& right, RasterSink& disparity,
                           RasterSink* right_disparity, MatcherOptions options, const StreamOptions& stream_options);

}  // namespace tessera::stereo
