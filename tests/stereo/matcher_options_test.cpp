// The Options convention of the matchers (DESIGN.md section 3, matcher.hpp,
// matcher_opencv.hpp):
//  * validate() throws InputError whose message names the option, its value
//    and what is allowed; MatcherOptions::validate() also validates the
//    options of its algorithm;
//  * the matcher's disparity range has one place, MatcherOptions::dmin/dmax
//    (and ranges): a range set in the nested SGM or OpenCV options is
//    rejected instead of being ignored, one equal to the matcher's is
//    accepted, and each call of the algorithm gets the matcher's range;
//  * aggregate and designated initialization work on every options struct.
// Synthetic data only; each test runs in well under a second.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include "tessera/stereo/matcher.hpp"

namespace tessera::stereo {
namespace {

// The message of the InputError options.validate() throws ("no error" if none).
template <class Options>
std::string validation_message(const Options& options) {
  try {
    options.validate();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST(OpenCvSgbmOptions, MessagesNameTheOption) {
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{}), "no error");
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{.mode = OpenCvSgbmMode::SGBM, .block_size = 3}), "no error");
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{.block_size = 4}),
            "opencv-sgbm option block_size = 4: must be odd, 1..11");
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{.dmin = 5, .dmax = 4}),
            "opencv-sgbm option dmin = 5: must be <= dmax = 4");
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{.dmax = 2001}), "opencv-sgbm option dmax = 2001: must be <= 2000");
  EXPECT_EQ(validation_message(OpenCvSgbmOptions{.p1 = 50, .p2 = 20}),
            "opencv-sgbm option p2 = 20: must be 0 (= 32 * block_size^2) or > p1 = 50");
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.p1 = -1}), "option p1 = -1"));
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.pre_filter_cap = 64}), "pre_filter_cap = 64"));
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.uniqueness_ratio = 101}), "uniqueness_ratio = 101"));
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.speckle_window = -1}), "speckle_window = -1"));
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.speckle_range = -2}), "speckle_range = -2"));
  EXPECT_TRUE(contains(validation_message(OpenCvSgbmOptions{.intensity_min = 0}), "intensity_min, intensity_max"));
  // The functions that take the options validate them before any pixel.
  EXPECT_THROW(opencv_sgbm_bytes(100, 100, OpenCvSgbmOptions{.block_size = 4}), InputError);
}

TEST(MatcherOptions, MessagesNameTheOption) {
  EXPECT_EQ(validation_message(MatcherOptions{}), "no error");
  EXPECT_EQ(validation_message(MatcherOptions{.dmin = 1, .dmax = 0}), "matcher option dmin = 1: must be <= dmax = 0");
  EXPECT_EQ(validation_message(MatcherOptions{.dmin = -2001}), "matcher option dmin = -2001: must be >= -2000");
  EXPECT_EQ(validation_message(MatcherOptions{.dmax = 2001}), "matcher option dmax = 2001: must be <= 2000");
  EXPECT_EQ(validation_message(MatcherOptions{.range_margin = -1}),
            "matcher option range_margin = -1: must lie in 0..500");
  EXPECT_EQ(validation_message(MatcherOptions{.path_margin = 5000}),
            "matcher option path_margin = 5000: must lie in 0..4096");
  EXPECT_EQ(validation_message(MatcherOptions{.algo = MatcherAlgo::OpenCvSgbm, .right_disparity = true}),
            "matcher option right_disparity = true: needs algo = sgm or mgm (algo = opencv-sgbm)");
}

// MGM runs sgm_match with MatcherOptions::mgm (MGM's aggregation and
// penalties), validated as the algorithm in use; its range is the matcher's.
TEST(MatcherOptions, MgmUsesItsOwnNestedOptions) {
  MatcherOptions o{.algo = MatcherAlgo::Mgm, .dmin = -20, .dmax = 9};
  EXPECT_EQ(parse_matcher_algo("mgm"), MatcherAlgo::Mgm);
  EXPECT_EQ(matcher_algo_name(MatcherAlgo::Mgm), "mgm");
  EXPECT_TRUE(runs_sgm_match(MatcherAlgo::Mgm));
  EXPECT_FALSE(runs_sgm_match(MatcherAlgo::OpenCvSgbm));
  const SgmOptions s = o.sgm_options();
  EXPECT_EQ(s.aggregation, SgmAggregation::Mgm);
  EXPECT_EQ(s.p1, mgm_default_options().p1);
  EXPECT_EQ(s.p2, mgm_default_options().p2);
  EXPECT_EQ(s.dmin, -20);
  EXPECT_EQ(s.dmax, 9);
  o.right_disparity = true;
  EXPECT_EQ(validation_message(o), "no error");
  o.mgm.paths = 4;
  EXPECT_EQ(validation_message(o), "sgm option paths = 4: must be 8 with aggregation = mgm");
  o.algo = MatcherAlgo::Sgm;  // the SGM options are the ones in use now
  EXPECT_EQ(validation_message(o), "no error");
  EXPECT_EQ(o.sgm_options().aggregation, SgmAggregation::Sgm);
  o.mgm.paths = 8;
  o.mgm.dmin = -5;
  o.algo = MatcherAlgo::Mgm;
  EXPECT_NE(validation_message(o).find("mgm.dmin, mgm.dmax = [-5, 63]"), std::string::npos) << validation_message(o);
  EXPECT_THROW(parse_matcher_algo("msmw"), InputError);
}

TEST(MatcherOptions, ValidatesTheOptionsOfItsAlgorithm) {
  MatcherOptions o;
  o.sgm.p2 = 3;
  EXPECT_EQ(validation_message(o), "sgm option p2 = 3: must be > p1 = 7 and <= 1000");
  // The other algorithm's options are not used, so not validated.
  o.algo = MatcherAlgo::OpenCvSgbm;
  EXPECT_EQ(validation_message(o), "no error");
  o.opencv.block_size = 4;
  EXPECT_EQ(validation_message(o), "opencv-sgbm option block_size = 4: must be odd, 1..11");
  EXPECT_THROW(matcher_kernel(o), InputError);
}

TEST(MatcherOptions, TheRangeHasOnePlace) {
  // The matcher's range, with the nested ranges left alone: each call of the
  // algorithm gets the matcher's range (or the tile's), the other nested
  // fields as they are.
  const MatcherOptions o{.dmin = -64, .dmax = 0, .sgm = {.p1 = 10, .p2 = 40}, .opencv = {.block_size = 3}};
  EXPECT_EQ(validation_message(o), "no error");
  const SgmOptions s = o.sgm_options();
  EXPECT_EQ(s.dmin, -64);
  EXPECT_EQ(s.dmax, 0);
  EXPECT_EQ(s.p1, 10);
  EXPECT_EQ(s.p2, 40);
  EXPECT_EQ(o.sgm_options(DisparityRange{-5, 7}).dmin, -5);
  EXPECT_EQ(o.sgm_options(DisparityRange{-5, 7}).dmax, 7);
  const OpenCvSgbmOptions c = o.opencv_options();
  EXPECT_EQ(c.dmin, -64);
  EXPECT_EQ(c.dmax, 0);
  EXPECT_EQ(c.block_size, 3);
  EXPECT_EQ(o.tile_range(Rect{0, 0, 100, 100}), (DisparityRange{-64, 0}));

  // A range set in the nested options would not be read: rejected, naming it.
  MatcherOptions bad = o;
  bad.sgm.dmin = -32;
  EXPECT_EQ(validation_message(bad),
            "matcher options sgm.dmin, sgm.dmax = [-32, 63]: not read by the matcher, whose range is dmin, dmax = "
            "[-64, 0] (or ranges); leave them at their default [0, 63] or equal to [dmin, dmax]");
  bad = MatcherOptions{.algo = MatcherAlgo::OpenCvSgbm};
  bad.opencv.dmax = 100;
  EXPECT_TRUE(contains(validation_message(bad), "matcher options opencv.dmin, opencv.dmax = [0, 100]"))
      << validation_message(bad);
  // ... whichever algorithm runs.
  bad.algo = MatcherAlgo::Sgm;
  EXPECT_TRUE(contains(validation_message(bad), "opencv.dmax")) << validation_message(bad);

  // A nested range equal to the matcher's is no conflict (e.g. SGM options
  // tuned for sgm_match, copied whole).
  MatcherOptions copied = o;
  copied.sgm = SgmOptions{.dmin = -64, .dmax = 0, .paths = 16};
  EXPECT_EQ(validation_message(copied), "no error");
  EXPECT_EQ(copied.sgm_options().paths, 16);
}

// Box-filtered noise, w x h.
Image<float> texture(i64 w, i64 h, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 255);
  Image<float> noise(w, h), out(w, h);
  for (i64 i = 0; i < w * h; ++i) noise.data()[i] = u(rng);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) {
      float s = 0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) s += noise(std::clamp<i64>(x + dx, 0, w - 1), std::clamp<i64>(y + dy, 0, h - 1));
      out(x, y) = s / 9;
    }
  return out;
}

TEST(MatcherOptions, TheMatcherMatchesOverItsRange) {
  // D = -5 everywhere: the right view is the left one shifted left by 5
  // columns. The nested ranges keep their default [0, 63], which does not
  // hold -5: the matcher finds -5 because it matches over its own range.
  constexpr i64 w = 160, h = 64, shift = 5;
  const Image<float> t = texture(w + shift, h, 3);
  Image<float> l(w, h), r(w, h);
  for (i64 y = 0; y < h; ++y)
    for (i64 x = 0; x < w; ++x) l(x, y) = t(x, y), r(x, y) = t(x + shift, y);
  std::vector<Image<float>> lb, rb;
  lb.push_back(std::move(l));
  rb.push_back(std::move(r));
  ImageRaster<float> left(std::move(lb)), right(std::move(rb)), disp(w, h, 1, 0.0f);
  StreamOptions so;
  so.tile_width = so.tile_height = 80;
  so.threads = 1;
  for (const MatcherAlgo algo : {MatcherAlgo::Sgm, MatcherAlgo::OpenCvSgbm}) {
    const MatcherOptions o{.algo = algo, .dmin = -8, .dmax = 0};
    const MatchSummary s = match_rasters(left, right, disp, nullptr, o, so);
    EXPECT_EQ(s.ranges.envelope, (DisparityRange{-8, 0}));
    i64 exact = 0;
    for (i64 y = 0; y < h; ++y)
      for (i64 x = shift; x < w; ++x) exact += std::abs(disp.band(0)(x, y) + float(shift)) <= 0.5f;
    EXPECT_GT(double(exact) / double((w - shift) * h), 0.9) << matcher_algo_name(algo) << ": " << s.brief();
    // A conflicting nested range stops the job before any pixel.
    MatcherOptions bad = o;
    bad.sgm.dmax = 8;
    EXPECT_THROW(match_rasters(left, right, disp, nullptr, bad, so), InputError);
  }
}

TEST(PlanRangeOptions, MessagesNameTheOption) {
  EXPECT_EQ(validation_message(PlanRangeOptions{}), "no error");
  EXPECT_EQ(validation_message(PlanRangeOptions{.cell = 4}), "plan range option cell = 4: must be >= 8 pixels");
  EXPECT_EQ(validation_message(PlanRangeOptions{.footprint_margin_px = -1}),
            "plan range option footprint_margin_px = -1: must lie in [0, 1000] pixels");
  // Validated before the file is read.
  try {
    read_plan_disparity_ranges("/nonexistent/tiles.json", PlanRangeOptions{.cell = 4});
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), "cell = 4")) << e.what();
  }
}

}  // namespace
}  // namespace tessera::stereo
