// Pixel types a chip file, a tile port or a raster can hold.
//
// PixelType is the runtime tag; pixel_type_of<T> maps a C++ type to it.
// Supported: u8, u16, i16, u32, i32, f32, f64. Invalid pixels of float rasters
// are NaN (DESIGN.md section 3); integer rasters may declare a nodata value.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <type_traits>

namespace tessera {

enum class PixelType : std::uint8_t { U8 = 1, U16 = 2, I16 = 3, U32 = 4, I32 = 5, F32 = 6, F64 = 7 };

// Bytes per sample.
std::size_t pixel_size(PixelType t);
// "u8", "u16", "i16", "u32", "i32", "f32", "f64".
std::string_view pixel_type_name(PixelType t);
// Inverse of pixel_type_name (also accepts "uint8", "float32", "Float32", ...);
// throws InputError naming the accepted spellings.
PixelType parse_pixel_type(std::string_view name);
// True when the numeric tag is one of the enumerators (for validating headers).
bool is_valid_pixel_type(std::uint8_t tag);
bool is_floating(PixelType t);

template <class T>
struct PixelTypeOf;
template <> struct PixelTypeOf<std::uint8_t> { static constexpr PixelType value = PixelType::U8; };
template <> struct PixelTypeOf<std::uint16_t> { static constexpr PixelType value = PixelType::U16; };
template <> struct PixelTypeOf<std::int16_t> { static constexpr PixelType value = PixelType::I16; };
template <> struct PixelTypeOf<std::uint32_t> { static constexpr PixelType value = PixelType::U32; };
template <> struct PixelTypeOf<std::int32_t> { static constexpr PixelType value = PixelType::I32; };
template <> struct PixelTypeOf<float> { static constexpr PixelType value = PixelType::F32; };
template <> struct PixelTypeOf<double> { static constexpr PixelType value = PixelType::F64; };

template <class T>
inline constexpr PixelType pixel_type_of = PixelTypeOf<std::remove_const_t<T>>::value;

// Calls f(T{}) with T the C++ type of t: dispatch from a runtime tag to a template.
template <class F>
decltype(auto) visit_pixel_type(PixelType t, F&& f) {
  switch (t) {
    case PixelType::U8: return f(std::uint8_t{});
    case PixelType::U16: return f(std::uint16_t{});
    case PixelType::I16: return f(std::int16_t{});
    case PixelType::U32: return f(std::uint32_t{});
    case PixelType::I32: return f(std::int32_t{});
    case PixelType::F32: return f(float{});
    case PixelType::F64: break;
  }
  return f(double{});
}

}  // namespace tessera
