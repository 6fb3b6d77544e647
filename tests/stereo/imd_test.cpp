// parse_imd() on hand-written IMD text (groups, nested groups, lists over
// several lines, comments, several bands) and on a synthetic AOI's own file
// format; its errors named with the line; missing keys; ISO 8601 days.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "input_error.hpp"
#include "tessera/core/error.hpp"
#include "tessera/stereo/imd.hpp"

namespace tessera::stereo {
namespace {

const char* kImd = R"(version = "28.3";
generationTime = 2015-01-20T16:03:51.695165Z;
# a comment line
numRows = 600;
BEGIN_GROUP = BAND_B
	absCalFactor = 0.01260825;
	effectiveBandwidth = 0.0543;
END_GROUP = BAND_B
BEGIN_GROUP = BAND_N
	absCalFactor = 0.009042234;
	effectiveBandwidth = 0.0989;
	TDILevel = 24;
END_GROUP = BAND_N
BEGIN_GROUP = BAND_Q
	TDILevel = 6;
END_GROUP = BAND_Q
BEGIN_GROUP = IMAGE_1
	satId = "WV03";
	firstLineTime = 2015-01-20T16:03:51.680605Z;
	meanSunAz = 153.1994828;
	meanSunEl = 34.68106317;
	meanSatEl = 63.5183711;
	BEGIN_GROUP = NESTED
		flag = "yes";
	END_GROUP = NESTED
END_GROUP = IMAGE_1
BEGIN_GROUP = MAP_PROJECTED_PRODUCT
	earliestAcqTime = 2015-01-20T16:03:51.6Z;
	cornerLons = (
		-81.66,
		-81.65 );
END_GROUP = MAP_PROJECTED_PRODUCT
END;
)";

TEST(Imd, ParsesGroupsListsCommentsAndBands) {
  const ImdMetadata m = parse_imd(kImd, "test.IMD");
  EXPECT_EQ(m.text("version").value(), "28.3");
  EXPECT_EQ(m.number("numRows").value(), 600);
  EXPECT_EQ(m.text("IMAGE_1.satId").value(), "WV03");
  EXPECT_EQ(m.text("IMAGE_1.NESTED.flag").value(), "yes");
  EXPECT_EQ(m.text("MAP_PROJECTED_PRODUCT.cornerLons").value(), "( -81.66, -81.65 )");
  EXPECT_NEAR(m.image_number("meanSunEl").value(), 34.68106317, 1e-12);
  EXPECT_NEAR(m.require_image_number("meanSatEl"), 63.5183711, 1e-12);
  EXPECT_FALSE(m.image_number("meanSatAz").has_value());
  EXPECT_EQ(m.acquisition_time().value(), "2015-01-20T16:03:51.680605Z");
  ASSERT_EQ(m.bands.size(), 2u);  // BAND_Q has no calibration
  EXPECT_EQ(m.bands[0].name, "B");
  EXPECT_NEAR(m.bands[0].abs_cal_factor, 0.01260825, 1e-15);
  EXPECT_EQ(m.bands[1].name, "N");
  EXPECT_NEAR(m.bands[1].effective_bandwidth, 0.0989, 1e-15);
  const std::string missing = testing::input_error([&] { m.require_image_number("meanSatAz"); });
  EXPECT_EQ(missing, "IMD 'test.IMD' has no meanSatAz in an IMAGE_ group");
}

TEST(Imd, ErrorsNameTheLine) {
  EXPECT_EQ(testing::input_error([] { parse_imd("a = 1;\nnonsense\n", "x.IMD"); }),
            "IMD 'x.IMD' line 2: expected 'key = value;', found 'nonsense'");
  EXPECT_EQ(testing::input_error([] { parse_imd("BEGIN_GROUP = A\nb = 1;\n", "x.IMD"); }),
            "IMD 'x.IMD': group A is not closed");
  EXPECT_EQ(testing::input_error([] { parse_imd("BEGIN_GROUP = A\nEND_GROUP = B\n", "x.IMD"); }),
            "IMD 'x.IMD' line 2: END_GROUP = B closes group A");
  EXPECT_EQ(testing::input_error([] { parse_imd("a = (1,\n2\n", "x.IMD"); }), "IMD 'x.IMD' line 1: the list of a is not closed");
  EXPECT_EQ(testing::input_error([] { parse_imd("a = 1\n", "x.IMD"); }),
            "IMD 'x.IMD' line 1: the value of a does not end with ';'");
  const ImdMetadata m = parse_imd("BEGIN_GROUP = IMAGE_1\nmeanSunEl = high;\nEND_GROUP = IMAGE_1\n", "x.IMD");
  EXPECT_EQ(testing::input_error([&] { m.image_number("meanSunEl"); }),
            "IMD 'x.IMD': IMAGE_*.meanSunEl = 'high' is not a number");
  EXPECT_THROW(read_imd("/nonexistent/a.IMD"), InputError);
}

TEST(Imd, Iso8601Days) {
  EXPECT_DOUBLE_EQ(iso8601_days("1970-01-01T00:00:00Z", "t"), 0.0);
  EXPECT_DOUBLE_EQ(iso8601_days("1970-01-02T12:00:00.0Z", "t"), 1.5);
  EXPECT_NEAR(iso8601_days("2015-01-20T16:03:51.680605Z", "t"), 16455.0 + (16 * 3600 + 3 * 60 + 51.680605) / 86400.0, 1e-9);
  EXPECT_DOUBLE_EQ(iso8601_days("2000-03-01T00:00:00Z", "t") - iso8601_days("2000-02-28T00:00:00Z", "t"), 2.0);  // leap year
  EXPECT_EQ(testing::input_error([] { iso8601_days("20150120", "the time"); }),
            "the time: '20150120' is not an ISO 8601 UTC time (YYYY-MM-DDThh:mm:ss[.s]Z)");
}

}  // namespace
}  // namespace tessera::stereo
