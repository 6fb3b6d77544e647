#include "tessera/stereo/imd.hpp"

#include <cctype>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "tessera/core/error.hpp"

namespace tessera::stereo {
namespace {

std::string trim(std::string_view s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return std::string(s.substr(a, b - a));
}

std::string unquote(std::string v) {
  if (v.size() >= 2 && v.front() == '"' && v.back() == '"') return v.substr(1, v.size() - 2);
  return v;
}

bool parse_double(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

}  // namespace

std::optional<std::string> ImdMetadata::text(const std::string& key) const {
  const auto it = values.find(key);
  if (it == values.end()) return std::nullopt;
  return it->second;
}

std::optional<double> ImdMetadata::number(const std::string& key) const {
  const auto t = text(key);
  if (!t) return std::nullopt;
  double v = 0;
  if (!parse_double(*t, v)) fail_input("IMD '", source, "': ", key, " = '", printable(*t), "' is not a number");
  return v;
}

std::optional<std::string> ImdMetadata::image_text(const std::string& key) const {
  for (const auto& [k, v] : values)
    if (k.rfind("IMAGE_", 0) == 0 && k.size() > key.size() + 1 && k.compare(k.size() - key.size(), key.size(), key) == 0 &&
        k[k.size() - key.size() - 1] == '.')
      return v;
  return std::nullopt;
}

std::optional<double> ImdMetadata::image_number(const std::string& key) const {
  const auto t = image_text(key);
  if (!t) return std::nullopt;
  double v = 0;
  if (!parse_double(*t, v)) fail_input("IMD '", source, "': IMAGE_*.", key, " = '", printable(*t), "' is not a number");
  return v;
}

double ImdMetadata::require_image_number(const std::string& key) const {
  const auto v = image_number(key);
  if (!v) fail_input("IMD '", source, "' has no ", key, " in an IMAGE_ group");
  return *v;
}

std::optional<std::string> ImdMetadata::acquisition_time() const {
  if (auto t = image_text("firstLineTime")) return t;
  return image_text("earliestAcqTime");
}

ImdMetadata parse_imd(std::string_view text, const std::string& source) {
  ImdMetadata m;
  m.source = source;
  std::vector<std::string> groups;
  std::istringstream in{std::string(text)};
  std::string line;
  int number = 0;
  std::vector<std::string> band_order;  // the BAND_* groups as the file gives them: the image's band order
  auto where = [&] { return "IMD '" + source + "' line " + std::to_string(number) + ": "; };
  while (std::getline(in, line)) {
    ++number;
    std::string t = trim(line);
    if (t.empty() || t[0] == '#' || t.rfind("//", 0) == 0) continue;
    if (t == "END;" || t == "END") break;
    const std::size_t eq = t.find('=');
    if (eq == std::string::npos) fail_input(where(), "expected 'key = value;', found '", t, "'");
    const std::string key = trim(std::string_view(t).substr(0, eq));
    std::string value = trim(std::string_view(t).substr(eq + 1));
    if (key == "BEGIN_GROUP") {
      groups.push_back(value);
      if (groups.size() == 1 && value.rfind("BAND_", 0) == 0) band_order.push_back(value.substr(5));
      continue;
    }
    if (key == "END_GROUP") {
      if (groups.empty() || groups.back() != value)
        fail_input(where(), "END_GROUP = ", value, " closes ", groups.empty() ? "no open group" : "group " + groups.back());
      groups.pop_back();
      continue;
    }
    // A list value runs to its closing parenthesis, over lines if need be.
    if (!value.empty() && value[0] == '(') {
      const std::string opened = where();
      while (value.find(')') == std::string::npos) {
        std::string more;
        if (!std::getline(in, more)) fail_input(opened, "the list of ", key, " is not closed");
        ++number;
        value.push_back(' ');
        value.append(trim(more));
      }
    }
    if (value.empty() || value.back() != ';') fail_input(where(), "the value of ", key, " does not end with ';'");
    value = unquote(trim(std::string_view(value).substr(0, value.size() - 1)));
    std::string full;
    for (const std::string& g : groups) full += g + ".";
    m.values[full + key] = value;
  }
  if (!groups.empty()) fail_input("IMD '", source, "': group ", groups.back(), " is not closed");
  // The calibration of every band group.
  std::map<std::string, ImdBand> bands;
  for (const auto& [k, v] : m.values) {
    if (k.rfind("BAND_", 0) != 0) continue;
    const std::size_t dot = k.find('.');
    if (dot == std::string::npos) continue;
    const std::string name = k.substr(5, dot - 5), field = k.substr(dot + 1);
    double x = 0;
    if (field == "absCalFactor" || field == "effectiveBandwidth") {
      if (!parse_double(v, x)) fail_input("IMD '", source, "': ", k, " = '", printable(v), "' is not a number");
      ImdBand& b = bands[name];
      b.name = name;
      (field == "absCalFactor" ? b.abs_cal_factor : b.effective_bandwidth) = x;
    }
  }
  for (const std::string& name : band_order)
    if (const auto it = bands.find(name); it != bands.end() && it->second.abs_cal_factor > 0 &&
                                          it->second.effective_bandwidth > 0) {
      m.bands.push_back(it->second);
      bands.erase(it);  // a group given twice counts once, where it first appeared
    }
  return m;
}

ImdMetadata read_imd(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) fail_input("cannot read IMD '", path.string(), "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_imd(ss.str(), path.string());
}

double iso8601_days(const std::string& time, const std::string& what) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0;
  double s = 0;
  char tail = 0;
  const int n = std::sscanf(time.c_str(), "%d-%d-%dT%d:%d:%lf%c", &y, &mo, &d, &h, &mi, &s, &tail);
  if (n < 6 || (n == 7 && tail != 'Z') || mo < 1 || mo > 12 || d < 1 || d > 31 || h > 23 || mi > 59 || s >= 61)
    fail_input(what, ": '", time, "' is not an ISO 8601 UTC time (YYYY-MM-DDThh:mm:ss[.s]Z)");
  // Days from 1970-01-01 of the civil date (Howard Hinnant's algorithm).
  const int yy = y - (mo <= 2);
  const int era = (yy >= 0 ? yy : yy - 399) / 400;
  const unsigned yoe = static_cast<unsigned>(yy - era * 400);
  const unsigned doy = (153 * static_cast<unsigned>(mo > 2 ? mo - 3 : mo + 9) + 2) / 5 + static_cast<unsigned>(d) - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  const double days = static_cast<double>(era) * 146097.0 + static_cast<double>(doe) - 719468.0;
  return days + (h * 3600.0 + mi * 60.0 + s) / 86400.0;
}

}  // namespace tessera::stereo
