#include "tessera/stereo/las.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/core/timer.hpp"
#include "tessera/raster/crs.hpp"
#include "tessera/stereo/dsm_files.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
static_assert(std::endian::native == std::endian::little, "LAS is little-endian; this reader assumes a little-endian host");

bool is_point_cloud(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".las" || ext == ".laz";
}

namespace {

// An open file read with pread (one per reader: concurrent tiles each open their own).
class File {
 public:
  explicit File(const fs::path& path) : path_(path), fd_(::open(path.c_str(), O_RDONLY | O_CLOEXEC)) {
    if (fd_ < 0) fail_input(path.string(), ": cannot open the point cloud (", std::strerror(errno), ")");
  }
  ~File() { ::close(fd_); }
  File(const File&) = delete;
  File& operator=(const File&) = delete;
  // Reads exactly n bytes at offset, or fails naming what was being read.
  void read(std::uint64_t offset, void* dst, std::size_t n, const char* what) const {
    std::size_t done = 0;
    while (done < n) {
      const ssize_t r = ::pread(fd_, static_cast<char*>(dst) + done, n - done, static_cast<off_t>(offset + done));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) fail_input(path_.string(), ": the file ends inside its ", what, " (truncated LAS file?)");
      done += static_cast<std::size_t>(r);
    }
  }

 private:
  fs::path path_;
  int fd_;
};

template <class T>
T get(const unsigned char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

int minimum_record_length(int format) {
  switch (format) {
    case 0: return 20;
    case 1: return 28;
    case 2: return 26;
    case 3: return 34;
    case 6: return 30;
    case 7: return 36;
    case 8: return 38;
    default: return -1;
  }
}

// The CRS of a GeoKeyDirectoryTag record: "EPSG:<ProjectedCSTypeGeoKey>".
std::string crs_of_geokeys(const std::vector<unsigned char>& data) {
  const std::size_t n = data.size() / 2;
  if (n < 4) return "";
  auto key = [&](std::size_t k) { return get<std::uint16_t>(data.data() + 2 * k); };
  const std::size_t keys = key(3);
  for (std::size_t k = 0; k < keys && 4 + 4 * k + 3 < n; ++k) {
    const std::size_t e = 4 + 4 * k;
    if (key(e) == 3072 && key(e + 1) == 0) return "EPSG:" + std::to_string(key(e + 3));
  }
  return "";
}

}  // namespace

LasHeader read_las_header(const fs::path& path) {
  const std::string name = path.string();
  if (!fs::exists(path)) fail_input(name, ": no such point cloud");
  const File file(path);
  unsigned char h[375] = {};
  const std::uint64_t size = fs::file_size(path);
  if (size < 227) fail_input(name, ": too short for a LAS header (", size, " bytes)");
  file.read(0, h, static_cast<std::size_t>(std::min<std::uint64_t>(size, sizeof h)), "header");
  if (std::memcmp(h, "LASF", 4) != 0) fail_input(name, ": not a LAS file (no LASF signature)");
  LasHeader hd;
  hd.version_major = h[24];
  hd.version_minor = h[25];
  const int format_byte = h[104];
  const bool laz = (format_byte & 0xC0) != 0 || path.extension() == ".laz" || path.extension() == ".LAZ";
  if (laz)
    fail_input(name, ": a LAZ (compressed) point cloud; Debian ships no LAZ decoder, so decompress it first, e.g. "
                     "`pdal translate ", name, " out.las` or `laszip -i ", name, " -o out.las`, and give the .las file");
  if (hd.version_major != 1 || hd.version_minor < 2 || hd.version_minor > 4)
    fail_input(name, ": LAS version ", hd.version_major, ".", hd.version_minor, " (1.2 to 1.4 are read)");
  const std::uint16_t header_size = get<std::uint16_t>(h + 94);
  hd.point_data_offset = get<std::uint32_t>(h + 96);
  const std::uint32_t vlrs = get<std::uint32_t>(h + 100);
  hd.point_format = format_byte & 0x3F;
  hd.record_length = get<std::uint16_t>(h + 105);
  const int needed = minimum_record_length(hd.point_format);
  if (needed < 0) fail_input(name, ": point data format ", hd.point_format, " (formats 0-3 and 6-8 are read)");
  if (hd.record_length < needed)
    fail_input(name, ": point records of ", hd.record_length, " bytes, but format ", hd.point_format, " needs ", needed);
  hd.points = get<std::uint32_t>(h + 107);
  for (int k = 0; k < 3; ++k) {
    hd.scale[k] = get<double>(h + 131 + 8 * k);
    hd.offset[k] = get<double>(h + 155 + 8 * k);
    hd.max[k] = get<double>(h + 179 + 16 * k);
    hd.min[k] = get<double>(h + 187 + 16 * k);
    if (!(hd.scale[k] != 0) || !std::isfinite(hd.scale[k] + hd.offset[k]))
      fail_input(name, ": scale and offset must be finite with a non-zero scale");
  }
  std::uint64_t evlr_start = 0;
  std::uint32_t evlrs = 0;
  if (hd.version_minor >= 4 && header_size >= 375) {
    evlr_start = get<std::uint64_t>(h + 235);
    evlrs = get<std::uint32_t>(h + 243);
    const std::uint64_t count = get<std::uint64_t>(h + 247);
    if (count != 0) hd.points = count;
  }
  if (hd.point_data_offset + hd.points * std::uint64_t(hd.record_length) > size)
    fail_input(name, ": the header promises ", hd.points, " points of ", hd.record_length, " bytes from byte ",
               hd.point_data_offset, ", more than the file's ", size, " bytes");

  // CRS records.
  std::string wkt, geokeys;
  auto take = [&](const char* user, std::uint16_t id, std::uint64_t at, std::uint64_t length) {
    if (std::strncmp(user, "LASF_Projection", 16) != 0 || length > (64u << 20) || at + length > size) return;
    std::vector<unsigned char> data(static_cast<std::size_t>(length));
    file.read(at, data.data(), data.size(), "CRS record");
    if (id == 2112) wkt.assign(data.begin(), std::find(data.begin(), data.end(), '\0'));
    if (id == 34735) geokeys = crs_of_geokeys(data);
  };
  // The records from `at`: user id at +2 (16 chars), record id at +18, the
  // data's length at +20 (16 bits; 64 in the extended records of 1.4).
  auto scan = [&](std::uint64_t at, std::uint32_t count, bool extended) {
    const std::uint64_t header = extended ? 60 : 54;
    for (std::uint32_t k = 0; k < count && at > 0 && at + header <= size; ++k) {
      unsigned char v[60];
      file.read(at, v, static_cast<std::size_t>(header), extended ? "extended variable length record" : "variable length record");
      char user[17] = {};
      std::memcpy(user, v + 2, 16);
      const std::uint64_t length = extended ? get<std::uint64_t>(v + 20) : get<std::uint16_t>(v + 20);
      take(user, get<std::uint16_t>(v + 18), at + header, length);
      at += header + length;
    }
  };
  scan(header_size, vlrs, false);
  scan(evlr_start, evlrs, true);
  hd.crs = !wkt.empty() ? wkt : geokeys;
  if (hd.crs.empty())
    fail_input(name, ": the point cloud has no CRS (neither an OGC WKT nor a GeoTIFF-keys record of LASF_Projection); "
                     "a WGS84 UTM zone is required");
  const raster::CrsInfo crs = raster::describe_crs(hd.crs, name);
  if (crs.utm_zone == 0) fail_input(name, ": the point cloud's CRS '", crs.name, "' is not UTM (a WGS84 UTM zone is required)");
  if (crs.geographic_epsg != 0 && crs.geographic_epsg != 4326)
    fail_input(name, ": the point cloud's UTM zone is not on WGS84 (datum EPSG:", crs.geographic_epsg, ")");
  hd.zone = geometry::UtmZone{crs.utm_zone, crs.utm_north};
  return hd;
}

void LasRasterOptions::validate() const {
  for (const int c : exclude_classes)
    if (c < 0 || c > 255) fail_input("LAS option exclude_classes: class ", c, " must lie in [0, 255]");
  stream.validate();
}

nlohmann::json LasRasterSummary::to_json() const {
  return {{"points", points}, {"used", used}, {"excluded_class", excluded_class}, {"withheld", withheld},
          {"outside", outside}, {"cells", cells}, {"valid_cells", valid_cells}, {"seconds", seconds},
          {"stream", stream.brief()}};
}

namespace {

struct LasTileSummary {
  std::uint64_t used = 0, excluded_class = 0, withheld = 0, outside = 0;
  i64 valid = 0;
  void operator+=(const LasTileSummary& o) {
    used += o.used, excluded_class += o.excluded_class, withheld += o.withheld, outside += o.outside, valid += o.valid;
  }
};

constexpr std::uint64_t kChunkPoints = 65536;

}  // namespace

LasRasterSummary rasterize_las(const fs::path& path, const geometry::DsmGrid& grid, ChipFile& out,
                               const LasRasterOptions& options) {
  options.validate();
  const Stopwatch watch;
  const LasHeader hd = read_las_header(path);
  std::vector<bool> excluded(256, false);
  for (const int c : options.exclude_classes) excluded[static_cast<std::size_t>(c)] = true;
  const bool skip_withheld = options.skip_withheld;
  const bool same_zone = hd.zone == grid.zone;
  const geometry::UtmProjection from(hd.zone), to(grid.zone);
  const bool legacy = hd.point_format <= 5;

  Kernel<LasTileSummary> kernel{
      .spec = {.name = "rasterize_las",
               .outputs = {{.name = "heights"}},
               .tile_bytes = static_cast<i64>(kChunkPoints) * hd.record_length},
      .run = [&](const auto& ctx, const TileInputs&, const TileOutputs& o) {
        LasTileSummary sum;
        const Rect& core = ctx.tile.core;
        const View<float> dst = o.get<float>(0);
        for (i64 y = core.y; y < core.bottom(); ++y)
          std::fill_n(dst.row(y), core.width, -std::numeric_limits<float>::infinity());
        const bool counts_outside = core.x == 0 && core.y == 0;
        const File file(path);
        std::vector<unsigned char> chunk(static_cast<std::size_t>(kChunkPoints * std::uint64_t(hd.record_length)));
        for (std::uint64_t first = 0; first < hd.points; first += kChunkPoints) {
          const std::uint64_t n = std::min(kChunkPoints, hd.points - first);
          file.read(hd.point_data_offset + first * std::uint64_t(hd.record_length), chunk.data(),
                    static_cast<std::size_t>(n * std::uint64_t(hd.record_length)), "point records");
          for (std::uint64_t k = 0; k < n; ++k) {
            const unsigned char* p = chunk.data() + k * std::uint64_t(hd.record_length);
            double e = hd.offset[0] + hd.scale[0] * get<std::int32_t>(p);
            double nn = hd.offset[1] + hd.scale[1] * get<std::int32_t>(p + 4);
            const double z = hd.offset[2] + hd.scale[2] * get<std::int32_t>(p + 8);
            if (!same_zone) {
              const Eigen::Vector2d ll = from.to_geodetic(e, nn);
              const Eigen::Vector2d en = to.to_grid(ll.x(), ll.y());
              e = en.x(), nn = en.y();
            }
            const Eigen::Vector2d c = grid.cell_of(e, nn);
            const i64 ci = static_cast<i64>(std::floor(c.x() + 0.5)), cj = static_cast<i64>(std::floor(c.y() + 0.5));
            if (!grid.extent().contains(ci, cj)) {
              if (counts_outside) ++sum.outside;
              continue;
            }
            if (!core.contains(ci, cj)) continue;
            const int cls = legacy ? (p[15] & 0x1F) : p[16];
            const bool is_withheld = legacy ? (p[15] & 0x80) != 0 : (p[15] & 0x04) != 0;
            if (skip_withheld && is_withheld) {
              ++sum.withheld;
              continue;
            }
            if (excluded[static_cast<std::size_t>(cls)]) {
              ++sum.excluded_class;
              continue;
            }
            ++sum.used;
            float& cell = dst(ci, cj);
            cell = std::max(cell, static_cast<float>(z));
          }
        }
        for (i64 y = core.y; y < core.bottom(); ++y)
          for (i64 x = core.x; x < core.right(); ++x) {
            float& v = dst(x, y);
            if (std::isinf(v)) v = std::numeric_limits<float>::quiet_NaN();
            else ++sum.valid;
          }
        return sum;
      }};
  StreamOptions so = options.stream;
  so.extent = grid.extent();
  so.tile_width = grid.width;
  const auto r = stream(kernel, {}, {&out}, so);
  LasRasterSummary s;
  s.points = hd.points;
  s.used = r.summary.used;
  s.excluded_class = r.summary.excluded_class;
  s.withheld = r.summary.withheld;
  s.outside = r.summary.outside;
  s.cells = grid.width * grid.height;
  s.valid_cells = r.summary.valid;
  s.stream = r.stream;
  s.seconds = watch.seconds();
  return s;
}

LasRasterSummary write_las_dsm(const fs::path& path, const geometry::DsmGrid& grid, const fs::path& out,
                               const LasRasterOptions& options) {
  auto chip = dsm_files::scratch_chip(out, "lidar", grid, PixelType::F32);
  const LasRasterSummary s = rasterize_las(path, grid, *chip, options);
  dsm_files::export_on_grid(*chip, grid, out, {{"height_convention", "highest point per cell (the file's Z), NaN = none"}},
                            std::numeric_limits<double>::quiet_NaN(), options.stream.resolved_threads());
  dsm_files::write_summary(out, s.to_json());
  return s;
}

geometry::DsmGrid las_grid(const LasHeader& header, double cell) {
  return geometry::DsmGrid::covering(header.zone, header.min[0], header.max[0], header.min[1], header.max[1], cell);
}

}  // namespace tessera::stereo
