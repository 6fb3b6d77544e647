#include "tessera/core/reduce.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <type_traits>

namespace tessera {

void ValueRange::operator+=(const ValueRange& o) {
  count += o.count;
  invalid += o.invalid;
  min = std::min(min, o.min);
  max = std::max(max, o.max);
  sum += o.sum;
}

template <class T>
ValueRange value_range(View<const T> view, std::optional<double> nodata) {
  ValueRange r;
  const bool has_nodata = nodata.has_value() && !std::isnan(*nodata);
  if constexpr (std::is_integral_v<T>) {
    if (!has_nodata) {
      // Every value is valid: reduce in T (the loop vectorizes).
      if (view.empty()) return r;
      T lo = std::numeric_limits<T>::max(), hi = std::numeric_limits<T>::min();
      double sum = 0;
      for (i64 y = view.y0(); y < view.rect().bottom(); ++y) {
        const T* row = view.row(y);
        i64 row_sum = 0;  // exact for rows of up to 2^31 values of 32 bits
        for (i64 i = 0; i < view.width(); ++i) lo = std::min(lo, row[i]), hi = std::max(hi, row[i]), row_sum += row[i];
        sum += static_cast<double>(row_sum);
      }
      r.min = lo;
      r.max = hi;
      r.sum = sum;
      r.count = view.rect().area();
      return r;
    }
  }
  // Locals so the loop keeps them in registers.
  double lo = r.min, hi = r.max, sum = 0;
  i64 count = 0;
  const double nd = has_nodata ? *nodata : 0.0;
  for (i64 y = view.y0(); y < view.rect().bottom(); ++y) {
    const T* row = view.row(y);
    for (i64 i = 0; i < view.width(); ++i) {
      const double v = static_cast<double>(row[i]);
      if (!std::isfinite(v) || (has_nodata && v == nd)) continue;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
      sum += v;
      ++count;
    }
  }
  r.min = lo;
  r.max = hi;
  r.sum = sum;
  r.count = count;
  r.invalid = view.rect().area() - count;
  return r;
}

template ValueRange value_range(View<const std::uint8_t>, std::optional<double>);
template ValueRange value_range(View<const std::uint16_t>, std::optional<double>);
template ValueRange value_range(View<const std::int16_t>, std::optional<double>);
template ValueRange value_range(View<const std::uint32_t>, std::optional<double>);
template ValueRange value_range(View<const std::int32_t>, std::optional<double>);
template ValueRange value_range(View<const float>, std::optional<double>);
template ValueRange value_range(View<const double>, std::optional<double>);

i64 Histogram::in_bins() const {
  i64 n = 0;
  for (i64 b : bins) n += b;
  return n;
}

void Histogram::operator+=(const Histogram& o) {
  if (bins.size() < o.bins.size()) bins.resize(o.bins.size(), 0);
  for (std::size_t i = 0; i < o.bins.size(); ++i) bins[i] += o.bins[i];
  below += o.below;
  above += o.above;
  invalid += o.invalid;
}

namespace {

RasterInfo checked_info(const RasterSource& source, int band, const char* what) {
  const RasterInfo info = source.info();
  if (info.width <= 0 || info.height <= 0) fail_input(what, ": ", source.describe(), " is empty");
  if (band < 0 || band >= info.bands)
    fail_input(what, ": ", source.describe(), " has ", info.bands, " band(s), band ", band + 1, " was asked for");
  return info;
}

// A one-port kernel over the band in the source's own pixel type, its tile
// summary computed by `per_tile(View<const T>, nodata)`.
template <class Summary, class PerTile>
Summary reduce_band(const RasterSource& source, int band, const StreamOptions& options, const char* name,
                    PerTile per_tile) {
  const RasterInfo info = source.info();
  const std::optional<double> nodata = is_floating(info.type) ? std::nullopt : info.nodata;
  const Kernel<Summary> k{
      .spec = {.name = name, .inputs = {{.name = "band", .type = info.type, .first_band = band}}},
      .run = [nodata, per_tile, type = info.type](const auto&, const TileInputs& in, const TileOutputs&) {
        return visit_pixel_type(type, [&](auto zero) { return per_tile(in.get<decltype(zero)>(0), nodata); });
      }};
  StreamOptions so = options;
  so.extent = info.extent();
  return stream(k, {&source}, {}, so).summary;
}

// Order-preserving keys: a < b (as numbers, -0 before +0) iff key(a) < key(b).
std::uint64_t key64(double v) {
  const auto b = std::bit_cast<std::uint64_t>(v);
  return (b >> 63) ? ~b : (b | (std::uint64_t{1} << 63));
}
double value64(std::uint64_t k) {
  return std::bit_cast<double>((k >> 63) ? (k & ~(std::uint64_t{1} << 63)) : ~k);
}
std::uint32_t key32(float v) {
  const auto b = std::bit_cast<std::uint32_t>(v);
  return (b >> 31) ? ~b : (b | (std::uint32_t{1} << 31));
}
float value32(std::uint32_t k) { return std::bit_cast<float>((k >> 31) ? (k & ~(std::uint32_t{1} << 31)) : ~k); }

// Every value of these types is a float exactly: 32-bit keys suffice.
bool float_exact(PixelType t) {
  return t == PixelType::U8 || t == PixelType::U16 || t == PixelType::I16 || t == PixelType::F32;
}

constexpr int kDigitBits = 16;
constexpr std::size_t kDigits = std::size_t{1} << kDigitBits;

// Counts, per selection, the candidates (keys with the selection's prefix)
// by their next 16-bit digit.
struct DigitCounts {
  std::vector<std::vector<i64>> counts;  // [selection][digit]
  void operator+=(const DigitCounts& o) {
    if (counts.empty()) {
      counts = o.counts;
      return;
    }
    for (std::size_t s = 0; s < o.counts.size(); ++s)
      for (std::size_t d = 0; d < kDigits; ++d) counts[s][d] += o.counts[s][d];
  }
};

struct Selection {
  std::uint64_t prefix = 0;  // the digits chosen so far (high bits), in key space
  int known_bits = 0;        // how many high bits of the key are chosen
  i64 rank = 0;              // among the candidates
  double q = 0;
  bool done = false;
  double value = 0;
};

}  // namespace

ValueRange raster_range(const RasterSource& source, int band, const StreamOptions& options) {
  checked_info(source, band, "raster range");
  return reduce_band<ValueRange>(source, band, options, "range",
                                 [](auto view, std::optional<double> nodata) { return value_range(view, nodata); });
}

Histogram raster_histogram(const RasterSource& source, int band, double lo, double hi, int bins,
                           const StreamOptions& options) {
  checked_info(source, band, "raster histogram");
  if (bins < 1) fail_input("raster histogram of ", source.describe(), ": bins = ", bins, " must be >= 1");
  if (!(std::isfinite(lo) && std::isfinite(hi) && lo < hi))
    fail_input("raster histogram of ", source.describe(), ": bounds [", lo, ", ", hi, "] must be finite with lo < hi");
  const double scale = double(bins) / (hi - lo);
  return reduce_band<Histogram>(source, band, options, "histogram", [=](auto view, std::optional<double> nodata) {
    Histogram h;
    h.lo = lo;
    h.hi = hi;
    h.bins.assign(static_cast<std::size_t>(bins), 0);
    const bool has_nodata = nodata.has_value() && !std::isnan(*nodata);
    for (i64 y = view.y0(); y < view.rect().bottom(); ++y)
      for (i64 x = view.x0(); x < view.rect().right(); ++x) {
        const double v = static_cast<double>(view(x, y));
        if (!std::isfinite(v) || (has_nodata && v == *nodata)) {
          ++h.invalid;
        } else if (v < lo) {
          ++h.below;
        } else if (v > hi) {
          ++h.above;
        } else {
          const auto b = std::min<i64>(bins - 1, static_cast<i64>((v - lo) * scale));
          ++h.bins[static_cast<std::size_t>(b)];
        }
      }
    return h;
  });
}

std::vector<double> raster_percentiles(const RasterSource& source, int band, const std::vector<double>& q,
                                       const StreamOptions& options) {
  const RasterInfo info = checked_info(source, band, "raster percentiles");
  for (double v : q)
    if (!(v >= 0 && v <= 1))
      fail_input("raster percentiles of ", source.describe(), ": q = ", v, " must lie in [0, 1]");
  const int key_bits = float_exact(info.type) ? 32 : 64;
  auto key_of = [key_bits](double v) -> std::uint64_t {
    return key_bits == 32 ? key32(static_cast<float>(v)) : key64(v);
  };

  std::vector<Selection> sel(q.size());
  for (std::size_t i = 0; i < q.size(); ++i) sel[i].q = q[i];
  i64 n = -1;
  for (int pass = 0; pass * kDigitBits < key_bits; ++pass) {
    std::vector<Selection*> open;
    for (auto& s : sel)
      if (!s.done) open.push_back(&s);
    if (open.empty()) break;
    // Pass 0 is the same for every selection (no prefix yet): count once.
    const std::size_t groups = pass == 0 ? 1 : open.size();
    std::vector<std::pair<std::uint64_t, int>> prefixes;
    for (std::size_t g = 0; g < groups; ++g) prefixes.emplace_back(open[g]->prefix, open[g]->known_bits);
    const DigitCounts counts = reduce_band<DigitCounts>(
        source, band, options, "percentiles", [=](auto view, std::optional<double> nodata) {
          DigitCounts c;
          c.counts.assign(groups, std::vector<i64>(kDigits, 0));
          const bool has_nodata = nodata.has_value() && !std::isnan(*nodata);
          for (i64 y = view.y0(); y < view.rect().bottom(); ++y)
            for (i64 x = view.x0(); x < view.rect().right(); ++x) {
              const double v = static_cast<double>(view(x, y));
              if (!std::isfinite(v) || (has_nodata && v == *nodata)) continue;
              const std::uint64_t k = key_of(v);
              for (std::size_t g = 0; g < groups; ++g) {
                const auto [prefix, known] = prefixes[g];
                if (known > 0 && (k >> (key_bits - known)) != prefix) continue;
                const auto digit = static_cast<std::size_t>((k >> (key_bits - known - kDigitBits)) & (kDigits - 1));
                ++c.counts[g][digit];
              }
            }
          return c;
        });
    if (pass == 0) {
      n = 0;
      for (i64 c : counts.counts[0]) n += c;
      if (n == 0) return std::vector<double>(q.size(), std::numeric_limits<double>::quiet_NaN());
      for (auto* s : open) s->rank = static_cast<i64>(std::floor(s->q * double(n - 1) + 0.5));
    }
    for (std::size_t i = 0; i < open.size(); ++i) {
      Selection& s = *open[i];
      const std::vector<i64>& c = counts.counts[pass == 0 ? 0 : i];
      std::size_t d = 0;
      while (s.rank >= c[d]) s.rank -= c[d++];
      s.prefix = (s.prefix << kDigitBits) | d;
      s.known_bits += kDigitBits;
      if (s.known_bits == key_bits) {
        s.done = true;
        s.value = key_bits == 32 ? double(value32(static_cast<std::uint32_t>(s.prefix))) : value64(s.prefix);
      }
    }
  }
  std::vector<double> out;
  for (const auto& s : sel) out.push_back(s.value);
  return out;
}

}  // namespace tessera
