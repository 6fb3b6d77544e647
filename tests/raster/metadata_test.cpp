// Dataset metadata through GDAL (metadata.hpp): the RPC domain of the real
// Pleiades image, a DigitalGlobe .IMD sidecar, absent domains, XML elements,
// the .RPB writer read back by GDAL, and the errors, which name the file.
#include "tessera/raster/metadata.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "tessera/core/error.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "temp_dir.hpp"
#include "test_data.hpp"
#include "input_error.hpp"

namespace fs = std::filesystem;
using namespace tessera;
using namespace tessera::raster;

namespace {

fs::path pleiades(const char* name) { return tessera::testing::test_data(std::string("pleiades-reunion-pair/") + name); }

using tessera::testing::input_error;

std::vector<double> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> out;
  for (double v; in >> v;) out.push_back(v);
  return out;
}

// A 4 x 4 byte GeoTIFF with nothing but pixels.
fs::path plain_tif(const fs::path& dir, const std::string& name) {
  const fs::path tif = dir / name;
  export_geotiff(Image<std::uint8_t>(4, 4, std::uint8_t{1}), tif);
  return tif;
}

TEST(Metadata, RpcDomainOfPleiadesMatchesGdalSource) {
  const fs::path img = pleiades("img_01.tif");
  const Metadata rpc = read_metadata_domain(img, "RPC");
  ASSERT_FALSE(rpc.empty());
  EXPECT_EQ(rpc, GdalSource::open(img)->rpc());
  ASSERT_TRUE(find_metadata(rpc, "LINE_OFF"));
  EXPECT_EQ(numbers(*find_metadata(rpc, "LINE_NUM_COEFF")).size(), 20u);
  EXPECT_EQ(numbers(*find_metadata(rpc, "SAMP_DEN_COEFF")).size(), 20u);
}

TEST(Metadata, ImdSidecarAndAbsentDomains) {
  const tessera::testing::TempDir dir("metadata-imd");
  const fs::path tif = plain_tif(dir.path(), "chip.tif");
  EXPECT_TRUE(read_metadata_domain(tif, "RPC").empty());
  EXPECT_TRUE(read_metadata_domain(tif, "IMD").empty());
  {
    std::ofstream out(dir / "chip.IMD");
    out << "version = \"28.3\";\nnumRows = 4;\nBEGIN_GROUP = IMAGE_1\n\tsatId = \"WV03\";\n"
        << "\tfirstLineTime = 2020-01-01T10:00:00.000000Z;\nEND_GROUP = IMAGE_1\nEND;\n";
  }
  const Metadata imd = read_metadata_domain(tif, "IMD");
  EXPECT_EQ(find_metadata(imd, "IMAGE_1.satId"), std::optional<std::string>("\"WV03\""));
  EXPECT_EQ(find_metadata(imd, "numRows"), std::optional<std::string>("4"));
  EXPECT_EQ(find_metadata(imd, "IMAGE_1.firstLineTime"), std::optional<std::string>("2020-01-01T10:00:00.000000Z"));
}

TEST(Metadata, MissingOrUnreadableFilesNameTheFile) {
  const tessera::testing::TempDir dir("metadata-missing");
  EXPECT_NE(input_error([&] { read_metadata_domain(dir / "nope.tif", "RPC"); }).find("nope.tif"),
            std::string::npos);
  {
    std::ofstream out(dir / "text.tif");
    out << "not a raster";
  }
  EXPECT_NE(input_error([&] { read_metadata_domain(dir / "text.tif", "RPC"); }).find("text.tif"),
            std::string::npos);
}

TEST(Metadata, XmlElementsAreFlattenedInDocumentOrder) {
  const tessera::testing::TempDir dir("metadata-xml");
  {
    std::ofstream out(dir / "image.XML");
    out << "<?xml version=\"1.0\"?>\n<isd><IMD><NUMROWS>7</NUMROWS></IMD>"
        << "<RPB><SATID>WV03</SATID><IMAGE><LINEOFFSET>12.5</LINEOFFSET>"
        << "<LINENUMCOEFList><LINENUMCOEF>1 2 3</LINENUMCOEF></LINENUMCOEFList>"
        << "<TAG a=\"x\">first</TAG><TAG>second</TAG></IMAGE></RPB></isd>\n";
  }
  const std::optional<Metadata> rpb = read_xml_elements(dir / "image.XML", "RPB");
  ASSERT_TRUE(rpb);
  const Metadata expected = {{"SATID", "WV03"},
                             {"IMAGE.LINEOFFSET", "12.5"},
                             {"IMAGE.LINENUMCOEFList.LINENUMCOEF", "1 2 3"},
                             {"IMAGE.TAG", "first"},
                             {"IMAGE.TAG", "second"}};
  EXPECT_EQ(*rpb, expected);
  EXPECT_EQ(read_xml_elements(dir / "image.XML", "IMD"), std::optional<Metadata>(Metadata{{"NUMROWS", "7"}}));
  EXPECT_FALSE(read_xml_elements(dir / "image.XML", "RPC"));
  {
    std::ofstream out(dir / "broken.XML");
    out << "<isd><RPB><IMAGE></RPB>";
  }
  EXPECT_NE(input_error([&] { read_xml_elements(dir / "broken.XML", "RPB"); }).find("broken.XML"),
            std::string::npos);
  EXPECT_NE(input_error([&] { read_xml_elements(dir / "none.XML", "RPB"); }).find("none.XML"), std::string::npos);
}

TEST(Metadata, RpbWrittenFromTheRpcDomainIsReadBackByGdal) {
  const tessera::testing::TempDir dir("metadata-rpb");
  const Metadata rpc = read_metadata_domain(pleiades("img_02.tif"), "RPC");
  const fs::path tif = plain_tif(dir.path(), "chip.tif");
  write_rpb(rpc, dir / "chip.RPB");
  EXPECT_FALSE(fs::exists(dir / ("chip.RPB.partial-" + std::to_string(::getpid()))));
  const Metadata back = read_metadata_domain(tif, "RPC");
  ASSERT_FALSE(back.empty());
  for (const char* key : {"LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF", "LINE_SCALE", "SAMP_SCALE",
                          "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE", "LINE_NUM_COEFF", "LINE_DEN_COEFF",
                          "SAMP_NUM_COEFF", "SAMP_DEN_COEFF"}) {
    ASSERT_TRUE(find_metadata(back, key)) << key;
    EXPECT_EQ(numbers(*find_metadata(back, key)), numbers(*find_metadata(rpc, key))) << key;
  }
}

TEST(Metadata, RpbWriterRejectsIncompleteRpcsAndLeavesNoFile) {
  const tessera::testing::TempDir dir("metadata-rpb-bad");
  const Metadata good = read_metadata_domain(pleiades("img_01.tif"), "RPC");
  auto with = [&](const std::string& key, const std::string& value) {
    Metadata md;
    for (const auto& kv : good)
      if (kv.first != key) md.push_back(kv);
    if (!value.empty()) md.emplace_back(key, value);
    return md;
  };
  auto expect_error = [&](const Metadata& md, const std::string& key) {
    const std::string msg = input_error([&] { write_rpb(md, dir / "bad.RPB"); });
    EXPECT_NE(msg.find("bad.RPB"), std::string::npos) << msg;
    EXPECT_NE(msg.find(key), std::string::npos) << msg;
    EXPECT_FALSE(fs::exists(dir / "bad.RPB"));
  };
  expect_error(with("LAT_SCALE", ""), "LAT_SCALE");
  expect_error(with("LINE_OFF", "12 pixels"), "LINE_OFF");
  expect_error(with("SAMP_DEN_COEFF", "1 0 0"), "SAMP_DEN_COEFF");
  // ERR_BIAS and ERR_RAND are optional: written as -1 (unknown).
  Metadata no_errors;
  for (const auto& kv : good)
    if (kv.first.rfind("ERR_", 0) != 0) no_errors.push_back(kv);
  write_rpb(no_errors, dir / "ok.RPB");
  std::ifstream in(dir / "ok.RPB");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\terrBias = -1;\n"), std::string::npos) << text;
  EXPECT_NE(text.find("\terrRand = -1;\n"), std::string::npos) << text;
}

}  // namespace
