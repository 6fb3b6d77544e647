#include "tessera/core/units.hpp"

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>

#include "tessera/core/error.hpp"

namespace tessera {

std::int64_t parse_byte_size(std::string_view text) {
  const std::string original(text);
  auto bad = [&]() {
    fail_input("invalid byte size '", original,
               "': expected a number with an optional suffix K, M, G or T (powers of 1024), e.g. 512M");
  };
  std::string s;
  for (char c : text)
    if (!std::isspace(static_cast<unsigned char>(c))) s.push_back(c);
  if (s.empty()) bad();
  std::size_t digits = 0;
  while (digits < s.size() && (std::isdigit(static_cast<unsigned char>(s[digits])) || s[digits] == '.')) ++digits;
  if (digits == 0) bad();
  double value = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + digits, value);
  if (ec != std::errc() || ptr != s.data() + digits || !std::isfinite(value) || value < 0) bad();
  std::string suffix = s.substr(digits);
  for (char& c : suffix) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (suffix.size() >= 2 && suffix.substr(suffix.size() - 2) == "IB") suffix.resize(suffix.size() - 2);
  else if (suffix.size() >= 2 && suffix.back() == 'B') suffix.pop_back();
  else if (suffix == "B") suffix.clear();
  double scale = 1;
  if (suffix.empty()) scale = 1;
  else if (suffix == "K") scale = double(KiB);
  else if (suffix == "M") scale = double(MiB);
  else if (suffix == "G") scale = double(GiB);
  else if (suffix == "T") scale = double(GiB) * 1024.0;
  else bad();
  const double bytes = value * scale;
  if (bytes > 9.0e18) bad();
  return static_cast<std::int64_t>(std::llround(bytes));
}

std::string format_byte_size(std::int64_t bytes) {
  char buf[64];
  const double b = static_cast<double>(bytes);
  if (bytes >= GiB) std::snprintf(buf, sizeof buf, "%.2f GiB", b / double(GiB));
  else if (bytes >= MiB) std::snprintf(buf, sizeof buf, "%.1f MiB", b / double(MiB));
  else if (bytes >= KiB) std::snprintf(buf, sizeof buf, "%.1f KiB", b / double(KiB));
  else std::snprintf(buf, sizeof buf, "%lld B", static_cast<long long>(bytes));
  return buf;
}

}  // namespace tessera
