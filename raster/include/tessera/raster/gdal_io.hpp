// GDAL input and output: any raster GDAL reads (GeoTIFF, NITF, PNG, JPEG, ...)
// as a streaming source, imported into a memory-mapped chip, and chips or
// in-memory images exported to (Cloud Optimized) GeoTIFF.
//
// Conventions (DESIGN.md section 3): pixel (x, y) is column x, row y; the
// centre of the top-left pixel is (0, 0). GDAL's geotransform maps pixel
// *corners* (its (0, 0) is the top-left corner of the top-left pixel); the
// geotransform is stored and handed on unchanged, in GDAL's order
// (x0, dx/dcol, dx/drow, y0, dy/dcol, dy/drow), so the world position of
// our pixel centre (x, y) is gt(x + 0.5, y + 0.5). RPC metadata is handed on
// verbatim (GDAL's RPC domain: LINE_OFF and SAMP_OFF are in the RPC00B
// convention, 0 = the centre of the first pixel; geometry/rpc.hpp relates it
// to GDAL's RPC transformer). Other metadata domains, .RPB sidecars:
// metadata.hpp; CRS transforms: crs.hpp.
//
// Pixel types: GDAL Byte, UInt16, Int16, UInt32, Int32, Float32, Float64 map
// to u8, u16, i16, u32, i32, f32, f64. Any other GDAL type (complex, Int8,
// Int64, UInt64) is an InputError naming the file and the supported types.
// Nodata: integer rasters keep GDAL's nodata value (RasterInfo::nodata).
// Float rasters use NaN for invalid pixels: a float GDAL band with a finite
// nodata value is read with those pixels replaced by NaN, and its RasterInfo
// has no nodata (the original value stays available through nodata()).
// Exports of float rasters declare NaN as nodata (NaN pixels stay NaN in the
// file whatever nodata value is declared). GeoTIFFs are written tiled and
// pixel-interleaved (the layout most readers, vips included, support).
//
// Chip metadata (ChipInfo::metadata) written by import_to_chip and read by
// export_geotiff(ChipFile):
//   "geotransform"  six numbers, space-separated, %.17g, GDAL order (above)
//   "srs_wkt"       the spatial reference as one-line WKT (GDAL's projection)
//   "rpc.<KEY>"     every item of GDAL's "RPC" metadata domain, value
//                   verbatim: rpc.LINE_OFF, rpc.SAMP_OFF, rpc.LAT_OFF,
//                   rpc.LONG_OFF, rpc.HEIGHT_OFF, rpc.LINE_SCALE,
//                   rpc.SAMP_SCALE, rpc.LAT_SCALE, rpc.LONG_SCALE,
//                   rpc.HEIGHT_SCALE, rpc.LINE_NUM_COEFF, rpc.LINE_DEN_COEFF,
//                   rpc.SAMP_NUM_COEFF, rpc.SAMP_DEN_COEFF (20 numbers each,
//                   space-separated), and ERR_BIAS/ERR_RAND/... when present
//   "source"        the path the chip was imported from
// Use rpc_metadata() to get the "rpc." entries back with GDAL's key names.
//
// Memory: GDAL's block cache is capped at 16 MiB when the first dataset is
// opened (its default is 5% of physical memory, outside any budget), unless
// GDAL_CACHEMAX is set in the environment or GDAL's configuration.
//
// Threading: GDAL dataset handles are not thread-safe. GdalSource keeps a
// pool of handles on the same file and gives each concurrent read its own
// handle (at most one handle per reading thread), so the engine may read
// tiles from several threads at once.
//
// Errors: a missing, unreadable or unsupported file, a band or window out
// of range, and I/O failures throw tessera::InputError naming the file and
// what is allowed; invalid ImportOptions / GeoTiffOptions throw it naming
// the option (their validate()), before any file is opened. Outputs are
// published atomically (AtomicFile, tessera/core/atomic_file.hpp): written
// under "<out>.partial-<pid>", flushed and renamed when complete; on
// failure the temporary files are removed.
// Tested by tests/raster/gdal_io_test.cpp.
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/image.hpp"
#include "tessera/core/raster_source.hpp"

namespace tessera::raster {

// GDAL order: x0, dx/dcol, dx/drow, y0, dy/dcol, dy/drow (pixel corners).
using GeoTransform = std::array<double, 6>;

// Metadata key names (see the header comment).
inline constexpr const char* kGeoTransformKey = "geotransform";
inline constexpr const char* kSrsWktKey = "srs_wkt";
inline constexpr const char* kRpcPrefix = "rpc.";
inline constexpr const char* kSourceKey = "source";

// "geotransform" value <-> GeoTransform. parse throws InputError on
// anything but six finite numbers.
std::string format_geotransform(const GeoTransform& gt);
GeoTransform parse_geotransform(const std::string& text);
// The "rpc.<KEY>" entries of md, with the prefix removed (GDAL's key names).
Metadata rpc_metadata(const Metadata& md);

// Makes sure GDAL's drivers are registered (idempotent, thread-safe). Every
// function of this module that opens a dataset calls it; tests and apps that
// use GDAL directly may. It changes no other setting of GDAL's.
void ensure_gdal_registered();

// Sets GDAL's block cache, a process-wide setting that the library itself
// never changes (GDAL's default is 5 % of physical memory, outside any
// budget). Applications that stream under a memory budget set it once and
// count it in their budget: a streamed job reads each block about once, so a
// small cache costs little (measured on `tessera remap` GeoTIFF -> GeoTIFF,
// 5000^2, --memory 32M: 64 MiB 0.87 s and 160 MiB peak RSS, 16 MiB 0.66 s
// and 112 MiB, 4 MiB 0.70 s and 100 MiB). GDAL_CACHEMAX (environment or
// config) wins: then nothing changes. Returns the cache size in effect.
std::int64_t set_gdal_cache_bytes(std::int64_t bytes);

class GdalSource final : public RasterSource {
 public:
  // Opens a raster dataset read-only. Throws InputError when the file is
  // missing, not a raster GDAL can read, has no bands, bands of different
  // sizes or types, or a pixel type outside the supported list.
  static std::unique_ptr<GdalSource> open(const std::filesystem::path& path);
  ~GdalSource() override;
  GdalSource(const GdalSource&) = delete;
  GdalSource& operator=(const GdalSource&) = delete;

  // RasterSource.
  RasterInfo info() const override { return info_; }
  // Reads band `band` (0-based) over `window` into dst (dst.rect == window,
  // dst.type == info().type). Thread-safe.
  void read(int band, const Rect& window, const AnyView& dst) const override;
  bool concurrent_reads() const override { return true; }
  std::string describe() const override { return path_.string(); }
  // Like read(), but dst may have any pixel type: GDAL converts (rounding,
  // saturating to the target range). Float targets get NaN at nodata pixels.
  void read_as(int band, const Rect& window, const AnyView& dst) const;

  const std::filesystem::path& path() const { return path_; }
  std::string driver() const { return driver_; }
  // GDAL's natural block size of band 1 (for choosing read windows).
  i64 block_width() const { return block_width_; }
  i64 block_height() const { return block_height_; }
  // The geotransform, when the dataset has one.
  std::optional<GeoTransform> geotransform() const { return geotransform_; }
  // One-line WKT of the spatial reference; empty when there is none.
  const std::string& srs_wkt() const { return srs_wkt_; }
  // GDAL's nodata value of band 1 as stored in the file (also for float bands).
  std::optional<double> nodata() const { return gdal_nodata_; }
  // The items of GDAL's "RPC" metadata domain (GDAL key names); empty when none.
  const Metadata& rpc() const { return rpc_; }
  // Everything above as chip metadata entries (keys of the header comment).
  Metadata chip_metadata() const;

 private:
  struct HandlePool;
  GdalSource() = default;

  std::filesystem::path path_;
  std::string driver_;
  RasterInfo info_;
  i64 block_width_ = 256, block_height_ = 256;
  std::optional<GeoTransform> geotransform_;
  std::string srs_wkt_;
  std::optional<double> gdal_nodata_;
  Metadata rpc_;
  std::unique_ptr<HandlePool> pool_;
};

// Reads a whole band of a small raster into memory, converting to T
// (saturating, see tessera::convert_pixels). For truth files and tests.
template <class T>
Image<T> read_image(const std::filesystem::path& path, int band = 0);

// ---------------------------------------------------------------------------
// Import.

struct ImportOptions {
  i64 block_width = 500;   // block size of the chip (the engine's default tile); 16 .. 8192
  i64 block_height = 500;
  // Largest read buffer (bytes) held at once: the import reads windows of
  // whole chip block rows, cut into column ranges so that one window stays
  // under this size. >= one block.
  std::int64_t buffer_bytes = 64LL << 20;

  // Throws InputError naming the option, its value and what is allowed
  // ("import option block_width = 8: must be in 16 .. 8192").
  void validate() const;
};

struct ImportSummary {
  RasterInfo info;
  std::string driver;
  i64 windows_read = 0;
  std::int64_t bytes_written = 0;
  bool has_geotransform = false, has_srs = false, has_rpc = false;
  double seconds = 0;
  std::string brief() const;
};

// Streams the raster at in_path into a new chip file at chip_path (same
// type, bands and nodata; metadata as in the header comment), window by
// window: memory stays at most options.buffer_bytes plus GDAL's block cache.
// The chip is committed only when every window has been copied.
ImportSummary import_to_chip(const std::filesystem::path& in_path, const std::filesystem::path& chip_path,
                             const ImportOptions& options = {});
// The same streamed copy from any source (a chip, an in-memory raster, ...)
// with the given metadata; summary.driver is src.describe().
ImportSummary copy_to_chip(const RasterSource& src, const std::filesystem::path& chip_path, const Metadata& metadata,
                           const ImportOptions& options = {});

// Opens a raster for reading whatever it is: a Tessera chip file (by its
// magic bytes) or anything GDAL reads. InputError when it is neither.
std::unique_ptr<RasterSource> open_raster(const std::filesystem::path& path);
// The chip metadata of a raster opened by open_raster (a chip's own, or a
// GDAL dataset's georeferencing/RPC); empty for other sources.
Metadata metadata_of(const RasterSource& src);
// True when the file starts with the chip magic "TESSCHIP".
bool is_chip_file(const std::filesystem::path& path);

// ---------------------------------------------------------------------------
// Export.

enum class Compression { None, Deflate, Zstd, Lzw };
// "none", "deflate", "zstd", "lzw" (case-insensitive); InputError otherwise.
Compression parse_compression(const std::string& name);
// The highest compression level of `c` (deflate 9, zstd 22; 0 for none and
// LZW, which have no levels); level 0 always means GDAL's default.
int max_compression_level(Compression c);

struct GeoTiffOptions {
  Compression compression = Compression::Zstd;
  // Fast, lossless and compact by default: zstd level 1 with the predictor.
  // On the rectification's float32 x/y maps (5000^2, 2 bands) that writes
  // 18 MB in 2.8 s against 185 MB in 7.7 s at GDAL's default level (9)
  // without it; on a rectified image 77 MB in 1.6 s against 88 MB in 3.5 s.
  int compression_level = 1;   // 0: GDAL's default; deflate 1..9, zstd 1..22
  bool predictor = true;       // horizontal (integers) / floating-point predictor
  i64 block_size = 256;        // square tiles; multiple of 16 in 16 .. 4096
  // Cloud Optimized GeoTIFF (GDAL's COG driver: tiled, with overviews). The
  // tiled GeoTIFF is written first, then copied to COG layout.
  bool cog = false;
  // Nodata to declare. Default: the source's RasterInfo::nodata, or NaN for
  // float rasters.
  std::optional<double> nodata;
  // Georeferencing and RPC in chip-metadata form ("geotransform", "srs_wkt",
  // "rpc.*"); other keys are stored as GDAL metadata items of the default
  // domain, prefixed "TESSERA_".
  Metadata metadata;
  // Rows of pixels read from the source per write; 0: one tile row.
  i64 rows_per_write = 0;
  int threads = 1;             // GDAL compression threads (NUM_THREADS)

  // Throws InputError naming the option, its value and what is allowed
  // ("geotiff option block_size = 100: must be a multiple of 16 in 16 .. 4096").
  void validate() const;
};

struct ExportSummary {
  RasterInfo info;
  std::filesystem::path path;
  std::int64_t file_bytes = 0;
  double seconds = 0;
  std::string brief() const;
};

// Writes every band of src to a tiled GeoTIFF at out_path, streamed in
// strips of options.rows_per_write rows (memory: one strip of all bands),
// published atomically. src must be readable in windows (any RasterSource).
ExportSummary export_geotiff(const RasterSource& src, const std::filesystem::path& out_path,
                             const GeoTiffOptions& options = {});
// A chip file: as above, with the chip's own metadata (georeferencing, RPC)
// merged under options.metadata (options win on equal keys).
ExportSummary export_geotiff(const ChipFile& chip, const std::filesystem::path& out_path,
                             const GeoTiffOptions& options = {});
// In-memory bands (all of one size and type, origin anywhere: the file's
// pixel (0, 0) is each view's top-left pixel). For small rasters and truth.
ExportSummary export_geotiff(const std::vector<AnyView>& bands, const std::filesystem::path& out_path,
                             const GeoTiffOptions& options = {});
template <class T>
ExportSummary export_geotiff(View<const T> band, const std::filesystem::path& out_path,
                             const GeoTiffOptions& options = {}) {
  return export_geotiff(std::vector<AnyView>{AnyView::of(band)}, out_path, options);
}
template <class T>
ExportSummary export_geotiff(const Image<T>& image, const std::filesystem::path& out_path,
                             const GeoTiffOptions& options = {}) {
  return export_geotiff(image.view(), out_path, options);
}

}  // namespace tessera::raster
