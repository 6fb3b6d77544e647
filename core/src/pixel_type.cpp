#include "tessera/core/pixel_type.hpp"

#include <algorithm>
#include <cctype>

#include "tessera/core/error.hpp"

namespace tessera {

std::size_t pixel_size(PixelType t) {
  switch (t) {
    case PixelType::U8: return 1;
    case PixelType::U16:
    case PixelType::I16: return 2;
    case PixelType::U32:
    case PixelType::I32:
    case PixelType::F32: return 4;
    case PixelType::F64: return 8;
  }
  TESSERA_ASSERT(false, "unknown pixel type tag ", static_cast<int>(t));
  return 0;
}

std::string_view pixel_type_name(PixelType t) {
  switch (t) {
    case PixelType::U8: return "u8";
    case PixelType::U16: return "u16";
    case PixelType::I16: return "i16";
    case PixelType::U32: return "u32";
    case PixelType::I32: return "i32";
    case PixelType::F32: return "f32";
    case PixelType::F64: return "f64";
  }
  return "invalid";
}

PixelType parse_pixel_type(std::string_view name) {
  std::string n(name);
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
  if (n == "u8" || n == "uint8" || n == "byte") return PixelType::U8;
  if (n == "u16" || n == "uint16") return PixelType::U16;
  if (n == "i16" || n == "int16") return PixelType::I16;
  if (n == "u32" || n == "uint32") return PixelType::U32;
  if (n == "i32" || n == "int32") return PixelType::I32;
  if (n == "f32" || n == "float32" || n == "float") return PixelType::F32;
  if (n == "f64" || n == "float64" || n == "double") return PixelType::F64;
  fail_input("unknown pixel type '", name, "': expected one of u8, u16, i16, u32, i32, f32, f64");
}

bool is_valid_pixel_type(std::uint8_t tag) { return tag >= 1 && tag <= 7; }

bool is_floating(PixelType t) { return t == PixelType::F32 || t == PixelType::F64; }

}  // namespace tessera
