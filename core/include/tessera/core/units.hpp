// Human-readable byte sizes for options such as --memory 512M.
//
// parse_byte_size accepts a non-negative number with an optional binary
// suffix: K, M, G, T (optionally followed by "iB" or "B"), case-insensitive;
// "512M" = 512 * 2^20 bytes, "1.5G" = 1.5 * 2^30 bytes, "4096" = 4096 bytes.
// Anything else throws InputError quoting the text and the accepted forms.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace tessera {

std::int64_t parse_byte_size(std::string_view text);
// "512 MiB", "1.50 GiB", "12 KiB", "100 B".
std::string format_byte_size(std::int64_t bytes);

inline constexpr std::int64_t KiB = 1024;
inline constexpr std::int64_t MiB = 1024 * KiB;
inline constexpr std::int64_t GiB = 1024 * MiB;

}  // namespace tessera
