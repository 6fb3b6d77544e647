#include "tessera/raster/gdal_io.hpp"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <cpl_string.h>
#include <gdal.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <system_error>

#include "tessera/core/atomic_file.hpp"
#include "gdal_common.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/timer.hpp"

namespace tessera::raster {

namespace fs = std::filesystem;
using detail::GdalErrorScope;
using detail::one_line;
using detail::open_dataset;

namespace {

std::optional<PixelType> pixel_type_from_gdal(GDALDataType t) {
  switch (t) {
    case GDT_Byte: return PixelType::U8;
    case GDT_UInt16: return PixelType::U16;
    case GDT_Int16: return PixelType::I16;
    case GDT_UInt32: return PixelType::U32;
    case GDT_Int32: return PixelType::I32;
    case GDT_Float32: return PixelType::F32;
    case GDT_Float64: return PixelType::F64;
    default: return std::nullopt;
  }
}

GDALDataType gdal_type_of(PixelType t) {
  switch (t) {
    case PixelType::U8: return GDT_Byte;
    case PixelType::U16: return GDT_UInt16;
    case PixelType::I16: return GDT_Int16;
    case PixelType::U32: return GDT_UInt32;
    case PixelType::I32: return GDT_Int32;
    case PixelType::F32: return GDT_Float32;
    case PixelType::F64: return GDT_Float64;
  }
  TESSERA_ASSERT(false, "unknown pixel type tag ", static_cast<int>(t));
  return GDT_Unknown;
}


void replace_nodata_by_nan(const AnyView& dst, double nodata) {
  if (std::isnan(nodata)) return;
  auto apply = [&](auto zero) {
    using T = decltype(zero);
    if constexpr (std::is_floating_point_v<T>) {
      const T nd = static_cast<T>(nodata);
      const View<T> v = dst.as<T>();
      for (i64 y = v.y0(); y < v.rect().bottom(); ++y) {
        T* row = v.row(y);
        for (i64 i = 0; i < v.width(); ++i)
          if (row[i] == nd) row[i] = std::numeric_limits<T>::quiet_NaN();
      }
    }
  };
  visit_pixel_type(dst.type, apply);
}

}  // namespace

void ensure_gdal_registered() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

std::int64_t set_gdal_cache_bytes(std::int64_t bytes) {
  ensure_gdal_registered();
  if (CPLGetConfigOption("GDAL_CACHEMAX", nullptr) == nullptr) GDALSetCacheMax64(std::max<std::int64_t>(bytes, 0));
  return GDALGetCacheMax64();
}

std::string format_geotransform(const GeoTransform& gt) {
  std::string out;
  char buf[64];
  for (std::size_t i = 0; i < gt.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.17g", gt[i]);
    if (i) out += ' ';
    out += buf;
  }
  return out;
}

GeoTransform parse_geotransform(const std::string& text) {
  std::istringstream in(text);
  GeoTransform gt{};
  for (auto& v : gt) {
    if (!(in >> v) || !std::isfinite(v))
      fail_input("metadata '", kGeoTransformKey, "' = '", text, "': expected six finite numbers");
  }
  std::string rest;
  if (in >> rest) fail_input("metadata '", kGeoTransformKey, "' = '", text, "': expected six finite numbers");
  return gt;
}

Metadata rpc_metadata(const Metadata& md) {
  Metadata out;
  const std::string prefix = kRpcPrefix;
  for (const auto& [k, v] : md)
    if (k.rfind(prefix, 0) == 0) out.emplace_back(k.substr(prefix.size()), v);
  return out;
}

// ---------------------------------------------------------------------------
// GdalSource

struct GdalSource::HandlePool {
  fs::path path;
  std::mutex mutex;
  std::vector<GDALDatasetH> free;

  ~HandlePool() {
    for (GDALDatasetH h : free) GDALClose(h);
  }
  GDALDatasetH acquire() {
    {
      std::lock_guard lock(mutex);
      if (!free.empty()) {
        GDALDatasetH h = free.back();
        free.pop_back();
        return h;
      }
    }
    return open_dataset(path);
  }
  void release(GDALDatasetH h) {
    std::lock_guard lock(mutex);
    free.push_back(h);
  }
};

namespace {
// A handle of the pool for the duration of one read.
template <class Pool>
class Lease {
 public:
  explicit Lease(Pool& pool) : pool_(pool), handle_(pool.acquire()) {}
  ~Lease() { pool_.release(handle_); }
  Lease(const Lease&) = delete;
  Lease& operator=(const Lease&) = delete;
  GDALDatasetH get() const { return handle_; }

 private:
  Pool& pool_;
  GDALDatasetH handle_;
};
}  // namespace

std::unique_ptr<GdalSource> GdalSource::open(const fs::path& path) {
  ensure_gdal_registered();
  std::unique_ptr<GdalSource> src(new GdalSource());
  src->path_ = path;
  src->pool_ = std::make_unique<HandlePool>();
  src->pool_->path = path;
  GDALDatasetH ds = open_dataset(path);
  src->pool_->release(ds);  // the pool owns it from here on

  const int bands = GDALGetRasterCount(ds);
  if (bands < 1) fail_input("raster file '", path.string(), "' has no raster bands");
  GDALRasterBandH b1 = GDALGetRasterBand(ds, 1);
  const GDALDataType gtype = GDALGetRasterDataType(b1);
  const auto type = pixel_type_from_gdal(gtype);
  if (!type)
    fail_input("raster file '", path.string(), "' has pixel type ", GDALGetDataTypeName(gtype),
               ": supported are Byte, UInt16, Int16, UInt32, Int32, Float32, Float64");
  for (int b = 2; b <= bands; ++b) {
    GDALRasterBandH hb = GDALGetRasterBand(ds, b);
    if (GDALGetRasterDataType(hb) != gtype)
      fail_input("raster file '", path.string(), "': band ", b, " has type ",
                 GDALGetDataTypeName(GDALGetRasterDataType(hb)), " but band 1 has ", GDALGetDataTypeName(gtype),
                 ": all bands must have one type");
  }
  src->driver_ = GDALGetDriverShortName(GDALGetDatasetDriver(ds));
  src->info_.width = GDALGetRasterXSize(ds);
  src->info_.height = GDALGetRasterYSize(ds);
  src->info_.bands = bands;
  src->info_.type = *type;
  int bw = 0, bh = 0;
  GDALGetBlockSize(b1, &bw, &bh);
  src->block_width_ = std::max(1, bw);
  src->block_height_ = std::max(1, bh);

  int has_nodata = 0;
  const double nd = GDALGetRasterNoDataValue(b1, &has_nodata);
  if (has_nodata) {
    src->gdal_nodata_ = nd;
    if (!is_floating(*type)) src->info_.nodata = nd;
  }
  double gt[6];
  if (GDALGetGeoTransform(ds, gt) == CE_None) {
    // GDAL returns the identity (0 1 0 0 0 1) with CE_Failure when there is
    // none, so CE_None means the file has one.
    src->geotransform_ = GeoTransform{gt[0], gt[1], gt[2], gt[3], gt[4], gt[5]};
  }
  if (const char* wkt = GDALGetProjectionRef(ds); wkt && *wkt) src->srs_wkt_ = one_line(wkt);
  if (char** rpc = GDALGetMetadata(ds, "RPC")) {
    for (char** item = rpc; *item; ++item) {
      char* key = nullptr;
      const char* value = CPLParseNameValue(*item, &key);
      if (key && value) src->rpc_.emplace_back(key, one_line(value));
      CPLFree(key);
    }
  }
  return src;
}

GdalSource::~GdalSource() = default;

Metadata GdalSource::chip_metadata() const {
  Metadata md;
  md.emplace_back(kSourceKey, one_line(path_.string()));
  if (geotransform_) md.emplace_back(kGeoTransformKey, format_geotransform(*geotransform_));
  if (!srs_wkt_.empty()) md.emplace_back(kSrsWktKey, srs_wkt_);
  for (const auto& [k, v] : rpc_) md.emplace_back(kRpcPrefix + k, v);
  return md;
}

void GdalSource::read(int band, const Rect& window, const AnyView& dst) const {
  if (dst.type != info_.type)
    fail_input("reading '", path_.string(), "': destination type ", pixel_type_name(dst.type),
               " differs from the raster's ", pixel_type_name(info_.type), " (use read_as to convert)");
  read_as(band, window, dst);
}

void GdalSource::read_as(int band, const Rect& window, const AnyView& dst) const {
  if (band < 0 || band >= info_.bands)
    fail_input("reading '", path_.string(), "': band ", band, " out of range (the raster has ", info_.bands,
               " bands, 0-based)");
  if (window.empty() || !info_.extent().contains(window))
    fail_input("reading '", path_.string(), "': window ", window, " is empty or outside the raster ",
               info_.extent());
  TESSERA_ASSERT(dst.rect.width == window.width && dst.rect.height == window.height, "destination ", dst.rect,
                 " does not match window ", window);
  TESSERA_ASSERT(dst.stride >= window.width, "destination stride ", dst.stride);
  Lease lease(*pool_);
  GdalErrorScope errors;
  GDALRasterBandH hb = GDALGetRasterBand(lease.get(), band + 1);
  const auto elem = static_cast<GSpacing>(pixel_size(dst.type));
  const CPLErr err = GDALRasterIOEx(hb, GF_Read, static_cast<int>(window.x), static_cast<int>(window.y),
                                    static_cast<int>(window.width), static_cast<int>(window.height), dst.data,
                                    static_cast<int>(window.width), static_cast<int>(window.height),
                                    gdal_type_of(dst.type), elem, elem * dst.stride, nullptr);
  if (err != CE_None)
    fail_input("reading window ", window, " of band ", band, " of '", path_.string(), "' failed",
               GdalErrorScope::last());
  if (gdal_nodata_ && is_floating(dst.type)) replace_nodata_by_nan(dst, *gdal_nodata_);
}

template <class T>
Image<T> read_image(const fs::path& path, int band) {
  const auto src = GdalSource::open(path);
  const RasterInfo info = src->info();
  Image<T> img(info.width, info.height);
  src->read_as(band, info.extent(), AnyView::of(img.view()));
  return img;
}

template Image<std::uint8_t> read_image(const fs::path&, int);
template Image<std::uint16_t> read_image(const fs::path&, int);
template Image<std::int16_t> read_image(const fs::path&, int);
template Image<std::uint32_t> read_image(const fs::path&, int);
template Image<std::int32_t> read_image(const fs::path&, int);
template Image<float> read_image(const fs::path&, int);
template Image<double> read_image(const fs::path&, int);

// ---------------------------------------------------------------------------
// Import

void ImportOptions::validate() const {
  if (block_width < 16 || block_width > 8192)
    fail_input("import option block_width = ", block_width, ": must be in 16 .. 8192");
  if (block_height < 16 || block_height > 8192)
    fail_input("import option block_height = ", block_height, ": must be in 16 .. 8192");
  if (buffer_bytes < block_width * block_height * 8)
    fail_input("import option buffer_bytes = ", buffer_bytes, ": must hold at least one block of ", block_width, " x ",
               block_height, " 8-byte pixels (", block_width * block_height * 8, " bytes)");
}

std::string ImportSummary::brief() const {
  std::ostringstream out;
  out << "imported " << info.width << " x " << info.height << " x " << info.bands << " "
      << pixel_type_name(info.type) << " from " << driver << " in " << windows_read << " windows ("
      << bytes_written << " bytes)" << (has_geotransform ? ", geotransform" : "") << (has_srs ? ", SRS" : "")
      << (has_rpc ? ", RPC" : "") << ", " << seconds << " s";
  return out.str();
}

ImportSummary copy_to_chip(const RasterSource& src, const fs::path& chip_path, const Metadata& metadata,
                           const ImportOptions& options) {
  options.validate();
  const Stopwatch timer;
  const RasterInfo info = src.info();
  if (info.width <= 0 || info.height <= 0 || info.bands < 1)
    fail_input("copy of '", src.describe(), "' to a chip: the raster is empty");

  ChipInfo chip_info;
  chip_info.width = info.width;
  chip_info.height = info.height;
  chip_info.bands = info.bands;
  chip_info.type = info.type;
  chip_info.block_width = options.block_width;
  chip_info.block_height = options.block_height;
  chip_info.nodata = info.nodata;
  chip_info.metadata = metadata;
  auto chip = ChipFile::create(chip_path, chip_info);

  ImportSummary summary;
  summary.info = info;
  summary.driver = src.describe();
  summary.has_geotransform = find_metadata(metadata, kGeoTransformKey).has_value();
  summary.has_srs = find_metadata(metadata, kSrsWktKey).has_value();
  summary.has_rpc = !rpc_metadata(metadata).empty();

  // Windows: one chip block row high, as many whole blocks wide as the
  // buffer allows, so that every write maps whole blocks of one block row.
  const i64 elem = static_cast<i64>(pixel_size(info.type));
  const i64 row_bytes = options.block_height * elem;
  const i64 blocks_across = std::max<i64>(1, options.buffer_bytes / (row_bytes * options.block_width));
  const i64 window_width = std::min(info.width, blocks_across * options.block_width);
  visit_pixel_type(info.type, [&](auto zero) {
    using T = decltype(zero);
    Image<T> buffer(Rect{0, 0, window_width, options.block_height});
    for (i64 y = 0; y < info.height; y += options.block_height) {
      for (i64 x = 0; x < info.width; x += window_width) {
        const Rect window = Rect{x, y, window_width, options.block_height}.intersect(info.extent());
        const View<T> view(buffer.data(), window, window.width);
        for (int b = 0; b < info.bands; ++b) {
          src.read(b, window, AnyView::of(view));
          chip->write(b, AnyView::of(View<const T>(view)));
          summary.bytes_written += window.area() * elem;
        }
        ++summary.windows_read;
      }
    }
  });
  chip->commit();
  summary.seconds = timer.seconds();
  return summary;
}

ImportSummary import_to_chip(const fs::path& in_path, const fs::path& chip_path, const ImportOptions& options) {
  options.validate();
  const auto src = GdalSource::open(in_path);
  ImportSummary summary = copy_to_chip(*src, chip_path, src->chip_metadata(), options);
  summary.driver = src->driver();
  return summary;
}

bool is_chip_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  in.read(magic, sizeof magic);
  return in.gcount() == 8 && std::memcmp(magic, "TESSCHIP", 8) == 0;
}

std::unique_ptr<RasterSource> open_raster(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail_input("raster file '", path.string(), "' does not exist");
  if (is_chip_file(path)) return ChipFile::open(path);
  return GdalSource::open(path);
}

Metadata metadata_of(const RasterSource& src) {
  if (const auto* chip = dynamic_cast<const ChipFile*>(&src)) return chip->chip_info().metadata;
  if (const auto* gdal = dynamic_cast<const GdalSource*>(&src)) return gdal->chip_metadata();
  return {};
}

// ---------------------------------------------------------------------------
// Export

Compression parse_compression(const std::string& name) {
  std::string n = name;
  std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
  if (n == "none") return Compression::None;
  if (n == "deflate") return Compression::Deflate;
  if (n == "zstd") return Compression::Zstd;
  if (n == "lzw") return Compression::Lzw;
  fail_input("unknown compression '", name, "': expected none, deflate, zstd or lzw");
}

int max_compression_level(Compression c) {
  switch (c) {
    case Compression::Deflate: return 9;
    case Compression::Zstd: return 22;
    default: return 0;
  }
}

void GeoTiffOptions::validate() const {
  if (block_size < 16 || block_size > 4096 || block_size % 16 != 0)
    fail_input("geotiff option block_size = ", block_size, ": must be a multiple of 16 in 16 .. 4096");
  // Compressions without levels (none, LZW) ignore the level.
  const int top = max_compression_level(compression);
  if (compression_level < 0 || (top > 0 && compression_level > top))
    fail_input("geotiff option compression_level = ", compression_level, ": allowed are 0 (GDAL's default) to ", top,
               compression == Compression::Deflate ? " for deflate" : " for zstd");
  if (rows_per_write < 0) fail_input("geotiff option rows_per_write = ", rows_per_write, ": must be >= 0");
  if (threads < 1) fail_input("geotiff option threads = ", threads, ": must be >= 1");
}

std::string ExportSummary::brief() const {
  std::ostringstream out;
  out << "wrote " << path.string() << ": " << info.width << " x " << info.height << " x " << info.bands << " "
      << pixel_type_name(info.type) << ", " << file_bytes << " bytes, " << seconds << " s";
  return out.str();
}

namespace {

const char* compression_name(Compression c) {
  switch (c) {
    case Compression::None: return "NONE";
    case Compression::Deflate: return "DEFLATE";
    case Compression::Zstd: return "ZSTD";
    case Compression::Lzw: return "LZW";
  }
  return "NONE";
}

// Owns a CSL string list.
struct StringList {
  char** list = nullptr;
  ~StringList() { CSLDestroy(list); }
  void set(const char* key, const std::string& value) { list = CSLSetNameValue(list, key, value.c_str()); }
};

void apply_metadata(GDALDatasetH ds, const Metadata& md, const fs::path& out) {
  StringList rpc, other;
  for (const auto& [k, v] : md) {
    if (k == kGeoTransformKey) {
      GeoTransform gt = parse_geotransform(v);
      if (GDALSetGeoTransform(ds, gt.data()) != CE_None)
        fail_input("writing '", out.string(), "': cannot set the geotransform", GdalErrorScope::last());
    } else if (k == kSrsWktKey) {
      if (GDALSetProjection(ds, v.c_str()) != CE_None)
        fail_input("writing '", out.string(), "': metadata srs_wkt is not a spatial reference GDAL accepts",
                   GdalErrorScope::last());
    } else if (k.rfind(kRpcPrefix, 0) == 0) {
      rpc.set(k.substr(std::string(kRpcPrefix).size()).c_str(), v);
    } else {
      std::string key = "TESSERA_" + k;
      std::replace_if(key.begin(), key.end(), [](char c) { return !std::isalnum(static_cast<unsigned char>(c)) && c != '_'; }, '_');
      other.set(key.c_str(), v);
    }
  }
  if (rpc.list) GDALSetMetadata(ds, rpc.list, "RPC");
  if (other.list) GDALSetMetadata(ds, other.list, nullptr);
}

}  // namespace

ExportSummary export_geotiff(const RasterSource& src, const fs::path& out_path, const GeoTiffOptions& options) {
  options.validate();
  ensure_gdal_registered();
  const Stopwatch timer;
  const RasterInfo info = src.info();
  if (info.width <= 0 || info.height <= 0 || info.bands < 1)
    fail_input("export to '", out_path.string(), "': source ", src.describe(), " is empty");
  if (info.width > std::numeric_limits<int>::max() || info.height > std::numeric_limits<int>::max())
    fail_input("export to '", out_path.string(), "': ", info.width, " x ", info.height,
               " exceeds GDAL's 2^31-1 pixels per side");
  GDALDriverH gtiff = GDALGetDriverByName("GTiff");
  TESSERA_ASSERT(gtiff, "GDAL has no GTiff driver");

  // GDAL writes the tiled GeoTIFF under the output's temporary name, or,
  // for a COG (a copy of that GeoTIFF by GDAL's COG driver), under a second
  // temporary name that is never published and goes away with this scope.
  AtomicFile out(out_path);
  std::optional<AtomicFile> cog_source;
  if (options.cog) cog_source.emplace(fs::path(out_path.string() + ".tiled"));
  const fs::path& tiled_path = options.cog ? cog_source->temporary() : out.temporary();
  const bool floating = is_floating(info.type);
  {
    GdalErrorScope errors;
    StringList co;
    co.set("TILED", "YES");
    co.set("BLOCKXSIZE", std::to_string(options.block_size));
    co.set("BLOCKYSIZE", std::to_string(options.block_size));
    co.set("COMPRESS", compression_name(options.compression));
    co.set("INTERLEAVE", "PIXEL");  // the most widely readable layout (vips, most viewers)
    co.set("BIGTIFF", "IF_SAFER");
    co.set("NUM_THREADS", std::to_string(options.threads));
    if (options.compression_level > 0 && options.compression == Compression::Zstd)
      co.set("ZSTD_LEVEL", std::to_string(options.compression_level));
    if (options.compression_level > 0 && options.compression == Compression::Deflate)
      co.set("ZLEVEL", std::to_string(options.compression_level));
    if (options.predictor && options.compression != Compression::None) co.set("PREDICTOR", floating ? "3" : "2");
    GDALDatasetH ds = GDALCreate(gtiff, tiled_path.c_str(), static_cast<int>(info.width),
                                 static_cast<int>(info.height), info.bands, gdal_type_of(info.type), co.list);
    if (!ds) fail_input("cannot create GeoTIFF '", tiled_path.string(), "'", GdalErrorScope::last());
    try {
      apply_metadata(ds, options.metadata, out_path);
      std::optional<double> nodata = options.nodata ? options.nodata : info.nodata;
      if (!nodata && floating) nodata = std::numeric_limits<double>::quiet_NaN();
      if (nodata)
        for (int b = 1; b <= info.bands; ++b) GDALSetRasterNoDataValue(GDALGetRasterBand(ds, b), *nodata);

      const i64 rows = options.rows_per_write > 0 ? options.rows_per_write : options.block_size;
      visit_pixel_type(info.type, [&](auto zero) {
        using T = decltype(zero);
        Image<T> strip(Rect{0, 0, info.width, std::min(rows, info.height)});
        for (i64 y = 0; y < info.height; y += rows) {
          const Rect window = Rect{0, y, info.width, rows}.intersect(info.extent());
          const View<T> view(strip.data(), window, window.width);
          for (int b = 0; b < info.bands; ++b) {
            src.read(b, window, AnyView::of(view));
            const CPLErr err =
                GDALRasterIO(GDALGetRasterBand(ds, b + 1), GF_Write, 0, static_cast<int>(y),
                             static_cast<int>(window.width), static_cast<int>(window.height), strip.data(),
                             static_cast<int>(window.width), static_cast<int>(window.height),
                             gdal_type_of(info.type), 0, 0);
            if (err != CE_None)
              fail_input("writing rows ", y, "..", window.bottom(), " of '", out_path.string(), "' failed",
                         GdalErrorScope::last());
          }
        }
      });
    } catch (...) {
      GDALClose(ds);
      throw;
    }
    CPLErrorReset();
    GDALClose(ds);
    if (GdalErrorScope::failed())
      fail_input("finishing GeoTIFF '", out_path.string(), "' failed", GdalErrorScope::last());
  }

  if (options.cog) {
    GdalErrorScope errors;
    GDALDriverH cog = GDALGetDriverByName("COG");
    if (!cog) fail_input("export to '", out_path.string(), "': this GDAL has no COG driver");
    StringList co;
    co.set("BLOCKSIZE", std::to_string(options.block_size));
    co.set("COMPRESS", compression_name(options.compression));
    co.set("BIGTIFF", "IF_SAFER");
    co.set("NUM_THREADS", std::to_string(options.threads));
    if (options.compression_level > 0 &&
        (options.compression == Compression::Zstd || options.compression == Compression::Deflate))
      co.set("LEVEL", std::to_string(options.compression_level));
    if (options.predictor && options.compression != Compression::None) co.set("PREDICTOR", "YES");
    GDALDatasetH tiled = GDALOpen(tiled_path.c_str(), GA_ReadOnly);
    if (!tiled) fail_input("cannot reopen '", tiled_path.string(), "'", GdalErrorScope::last());
    GDALDatasetH copy = GDALCreateCopy(cog, out.temporary().c_str(), tiled, FALSE, co.list, nullptr, nullptr);
    GDALClose(tiled);
    if (!copy) fail_input("writing COG '", out_path.string(), "' failed", GdalErrorScope::last());
    CPLErrorReset();
    GDALClose(copy);
    if (GdalErrorScope::failed()) fail_input("finishing COG '", out_path.string(), "' failed", GdalErrorScope::last());
  }
  out.publish();

  std::error_code ec;

  ExportSummary summary;
  summary.info = info;
  summary.path = out_path;
  summary.file_bytes = static_cast<std::int64_t>(fs::file_size(out_path, ec));
  summary.seconds = timer.seconds();
  return summary;
}

ExportSummary export_geotiff(const ChipFile& chip, const fs::path& out_path, const GeoTiffOptions& options) {
  GeoTiffOptions merged = options;
  merged.metadata.clear();
  for (const auto& [k, v] : chip.chip_info().metadata)
    if (!find_metadata(options.metadata, k)) merged.metadata.emplace_back(k, v);
  for (const auto& kv : options.metadata) merged.metadata.push_back(kv);
  return export_geotiff(static_cast<const RasterSource&>(chip), out_path, merged);
}

namespace {
// In-memory bands as a source; file pixel (0, 0) is each view's top-left pixel.
class ViewsSource final : public RasterSource {
 public:
  ViewsSource(std::vector<AnyView> bands, const fs::path& out) : bands_(std::move(bands)) {
    if (bands_.empty()) fail_input("export to '", out.string(), "': no bands given");
    const AnyView& b0 = bands_.front();
    for (std::size_t i = 1; i < bands_.size(); ++i)
      if (bands_[i].type != b0.type || bands_[i].rect.width != b0.rect.width ||
          bands_[i].rect.height != b0.rect.height)
        fail_input("export to '", out.string(), "': band ", i, " is ", bands_[i].rect.width, " x ",
                   bands_[i].rect.height, " ", pixel_type_name(bands_[i].type), " but band 0 is ", b0.rect.width,
                   " x ", b0.rect.height, " ", pixel_type_name(b0.type), ": all bands must match");
    info_ = RasterInfo{b0.rect.width, b0.rect.height, static_cast<int>(bands_.size()), b0.type, std::nullopt};
  }
  RasterInfo info() const override { return info_; }
  void read(int band, const Rect& window, const AnyView& dst) const override {
    const AnyView& b = bands_.at(static_cast<std::size_t>(band));
    const auto elem = pixel_size(b.type);
    for (i64 y = 0; y < window.height; ++y) {
      const auto* from = static_cast<const std::byte*>(b.data) +
                         ((window.y + y) * b.stride + window.x) * static_cast<i64>(elem);
      auto* to = static_cast<std::byte*>(dst.data) + y * dst.stride * static_cast<i64>(elem);
      std::memcpy(to, from, elem * static_cast<std::size_t>(window.width));
    }
  }
  std::string describe() const override { return "in-memory image"; }

 private:
  std::vector<AnyView> bands_;
  RasterInfo info_;
};
}  // namespace

ExportSummary export_geotiff(const std::vector<AnyView>& bands, const fs::path& out_path,
                             const GeoTiffOptions& options) {
  const ViewsSource src(bands, out_path);
  return export_geotiff(static_cast<const RasterSource&>(src), out_path, options);
}

}  // namespace tessera::raster
