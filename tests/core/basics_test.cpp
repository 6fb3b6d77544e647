// Rect arithmetic, views in global coordinates, pixel types, byte sizes.
#include <gtest/gtest.h>

#include "tessera/core/error.hpp"
#include "tessera/core/image.hpp"
#include "tessera/core/rect.hpp"
#include "tessera/core/units.hpp"

namespace tessera {

TEST(Rect, IntersectUniteExpand) {
  const Rect a{0, 0, 10, 10}, b{5, 7, 10, 10};
  EXPECT_EQ(a.intersect(b), (Rect{5, 7, 5, 3}));
  EXPECT_EQ(a.unite(b), (Rect{0, 0, 15, 17}));
  EXPECT_TRUE(a.intersect(Rect{20, 20, 5, 5}).empty());
  EXPECT_EQ(a.intersect(Rect{20, 20, 5, 5}).area(), 0);
  EXPECT_EQ(a.expanded(2), (Rect{-2, -2, 14, 14}));
  EXPECT_TRUE(a.contains(9, 9));
  EXPECT_FALSE(a.contains(10, 9));
  EXPECT_TRUE(a.contains(Rect{2, 2, 8, 8}));
  EXPECT_FALSE(a.contains(Rect{2, 2, 9, 8}));
  // 64-bit: areas beyond 2^31 do not overflow.
  EXPECT_EQ((Rect{0, 0, 100000, 100000}).area(), 10000000000LL);
}

TEST(View, GlobalCoordinatesAndSubViews) {
  Image<int> img(Rect{100, 200, 4, 3});
  for (i64 y = 200; y < 203; ++y)
    for (i64 x = 100; x < 104; ++x) img(x, y) = static_cast<int>(x * 10 + y);
  View<int> v = img.view();
  EXPECT_EQ(v(101, 202), 1010 + 202);
  View<const int> sub = View<const int>(v).sub(Rect{102, 201, 2, 2});
  EXPECT_EQ(sub(102, 201), 1020 + 201);
  EXPECT_EQ(sub.row(202)[1], 1030 + 202);
  EXPECT_THROW(sub.at(101, 201), InternalError);
  EXPECT_THROW(v.sub(Rect{99, 200, 2, 2}), InternalError);
}

TEST(AnyView, TypeChecked) {
  Image<float> img(2, 2, 1.5f);
  AnyView any = AnyView::of(img.view());
  EXPECT_EQ(any.type, PixelType::F32);
  EXPECT_EQ(any.as<float>()(1, 1), 1.5f);
  EXPECT_THROW(any.as<double>(), InternalError);
}

TEST(PixelType, NamesAndSizes) {
  EXPECT_EQ(pixel_size(PixelType::U16), 2u);
  EXPECT_EQ(pixel_size(PixelType::F64), 8u);
  EXPECT_EQ(parse_pixel_type("Float32"), PixelType::F32);
  EXPECT_EQ(parse_pixel_type("u8"), PixelType::U8);
  EXPECT_THROW(parse_pixel_type("complex64"), InputError);
}

TEST(Error, PrintableQuotesRawBytesAndCutsLongValues) {
  EXPECT_EQ(printable("1.25e-3"), "1.25e-3");
  EXPECT_EQ(printable(std::string_view("-5.8\xff\x01x", 7)), "-5.8\\xff\\x01x");
  EXPECT_EQ(printable(std::string(100, '7'), 10), "7777777777...");
  EXPECT_EQ(printable(std::string(10, '7'), 10), "7777777777");
  EXPECT_EQ(printable(""), "");
}

TEST(Units, ParseByteSize) {
  EXPECT_EQ(parse_byte_size("512M"), 512 * MiB);
  EXPECT_EQ(parse_byte_size("1.5G"), 3 * GiB / 2);
  EXPECT_EQ(parse_byte_size("64MiB"), 64 * MiB);
  EXPECT_EQ(parse_byte_size("4096"), 4096);
  EXPECT_EQ(parse_byte_size("2k"), 2048);
  for (const char* bad : {"", "M", "-5M", "12Q", "1e3", "abc"}) {
    EXPECT_THROW(parse_byte_size(bad), InputError) << bad;
  }
  try {
    parse_byte_size("12Q");
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("12Q"), std::string::npos);
  }
}

}  // namespace tessera
