// ChipFile: round trips of every pixel type and several bands, metadata,
// windows across block borders, atomic publication, and the errors for
// corrupt and truncated files.
#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "temp_dir.hpp"
#include "tessera/core/chip_file.hpp"

namespace tessera {
namespace {

using testing::TempDir;

template <class T>
void round_trip(PixelType type) {
  TempDir dir("chip");
  ChipInfo info;
  info.width = 301;
  info.height = 177;
  info.bands = 3;
  info.type = type;
  info.block_width = 64;
  info.block_height = 32;
  info.nodata = 7;
  info.metadata = {{"geotransform", "1 0.5 0 2 0 -0.5"}, {"rpc.LINE_OFF", "512.5"}};
  const auto path = dir / "a.chip";
  {
    auto chip = ChipFile::create(path, info);
    for (int b = 0; b < 3; ++b) {
      Image<T> img(info.extent());
      for (i64 y = 0; y < info.height; ++y)
        for (i64 x = 0; x < info.width; ++x) img(x, y) = static_cast<T>((x * 3 + y * 7 + b * 11) % 120);
      // Write in odd windows that straddle block borders.
      for (i64 y0 = 0; y0 < info.height; y0 += 50)
        for (i64 x0 = 0; x0 < info.width; x0 += 70) {
          const Rect w = Rect{x0, y0, 70, 50}.intersect(info.extent());
          chip->write<T>(b, View<const T>(img.view().sub(w)));
        }
    }
    EXPECT_FALSE(std::filesystem::exists(path)) << "published before commit";
    chip->commit();
  }
  ASSERT_TRUE(std::filesystem::exists(path));
  auto chip = ChipFile::open(path);
  EXPECT_EQ(chip->chip_info().width, 301);
  EXPECT_EQ(chip->chip_info().bands, 3);
  EXPECT_EQ(chip->chip_info().type, type);
  EXPECT_EQ(chip->chip_info().nodata, std::optional<double>(7));
  EXPECT_EQ(chip->chip_info().metadata, info.metadata);
  for (auto method : {ChipFile::ReadMethod::Pread, ChipFile::ReadMethod::Mapped}) {
    chip->set_read_method(method);
    for (int b = 0; b < 3; ++b) {
      for (const Rect w : {Rect{33, 29, 200, 101}, Rect{64, 32, 128, 64}, Rect{0, 0, 301, 177}, Rect{300, 176, 1, 1}}) {
        Image<T> got = chip->read_image<T>(b, w);
        for (i64 y = w.y; y < w.bottom(); ++y)
          for (i64 x = w.x; x < w.right(); ++x)
            ASSERT_EQ(got(x, y), static_cast<T>((x * 3 + y * 7 + b * 11) % 120))
                << x << "," << y << " band " << b << " window " << w << " mapped " << (method == ChipFile::ReadMethod::Mapped);
      }
    }
  }
}

}  // namespace

TEST(ChipFile, RoundTripU8) { round_trip<std::uint8_t>(PixelType::U8); }
TEST(ChipFile, RoundTripU16) { round_trip<std::uint16_t>(PixelType::U16); }
TEST(ChipFile, RoundTripI16) { round_trip<std::int16_t>(PixelType::I16); }
TEST(ChipFile, RoundTripF32) { round_trip<float>(PixelType::F32); }
TEST(ChipFile, RoundTripF64) { round_trip<double>(PixelType::F64); }

TEST(ChipFile, UncommittedChipLeavesNothing) {
  TempDir dir("chip");
  {
    ChipInfo info;
    info.width = info.height = 10;
    auto chip = ChipFile::create(dir / "x.chip", info);
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(ChipFile, WindowOutsideIsAnInputError) {
  TempDir dir("chip");
  ChipInfo info;
  info.width = info.height = 10;
  auto chip = ChipFile::create(dir / "x.chip", info);
  Image<float> img(Rect{5, 5, 10, 10});
  EXPECT_THROW(chip->read(0, img.view()), InputError);
}

class ChipCorruption : public ::testing::Test {
 protected:
  void SetUp() override {
    ChipInfo info;
    info.width = 100;
    info.height = 80;
    info.bands = 2;
    info.type = PixelType::U16;
    info.metadata = {{"k", "v"}};
    auto chip = ChipFile::create(path, info);
    chip->commit();
  }
  void patch(std::streamoff offset, const std::string& bytes) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(offset);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  std::string open_error() {
    try {
      ChipFile::open(path);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  TempDir dir{"chip"};
  std::filesystem::path path = dir / "c.chip";
};

TEST_F(ChipCorruption, BadMagic) {
  patch(0, "NOTACHIP");
  const std::string err = open_error();
  EXPECT_NE(err.find("bad magic"), std::string::npos) << err;
  EXPECT_NE(err.find(path.string()), std::string::npos) << err;
}

TEST_F(ChipCorruption, HeaderFieldChanged) {
  patch(24, std::string("\x01\x02", 2));  // width
  EXPECT_NE(open_error().find("checksum"), std::string::npos);
}

TEST_F(ChipCorruption, Truncated) {
  std::filesystem::resize_file(path, std::filesystem::file_size(path) - 1000);
  EXPECT_NE(open_error().find("truncated"), std::string::npos);
  std::filesystem::resize_file(path, 50);
  EXPECT_NE(open_error().find("truncated"), std::string::npos);
}

TEST_F(ChipCorruption, Missing) {
  std::filesystem::remove(path);
  EXPECT_NE(open_error().find("no such chip file"), std::string::npos);
}

TEST(ChipFile, RejectsInvalidInfo) {
  TempDir dir("chip");
  ChipInfo info;
  info.width = 0;
  info.height = 10;
  EXPECT_THROW(ChipFile::create(dir / "a.chip", info), InputError);
  info.width = 10;
  info.bands = 0;
  EXPECT_THROW(ChipFile::create(dir / "a.chip", info), InputError);
  info.bands = 1;
  info.block_width = 0;
  EXPECT_THROW(ChipFile::create(dir / "a.chip", info), InputError);
  EXPECT_THROW(ChipFile::create(dir / "missing-folder" / "a.chip", ChipInfo{10, 10}), InputError);
}

}  // namespace tessera
