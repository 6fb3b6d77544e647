// The Options convention of the matchers (DESIGN.md section 3, matcher.hpp,
// matcher_opencv.hpp):
//  * validate() throws InputError whose message names the option, its value
//    and what is allowed; MatcherOptions::validate() also validates the
//    options of its algorithm;
//  * aggregate and designated initialization work on every options struct.
// Each test runs in well under a second.
#include <gtest/gtest.h>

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
            "matcher option right_disparity = true: needs algo = sgm (algo = opencv-sgbm)");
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
