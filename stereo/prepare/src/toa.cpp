#include "tessera/stereo/toa.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "tessera/core/chip_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/core/kernel.hpp"
#include "tessera/raster/gdal_io.hpp"

namespace tessera::stereo {

namespace {

// DigitalGlobe 2016v0 absolute calibration (gain, offset) and Thuillier 2003
// band-averaged solar irradiance, from the radiometric use notes.
constexpr std::array<BandCalibration, 18> kCalibrations{{
    {"WV02", "P", 0.942, -2.704, 1571.36},  {"WV02", "C", 1.151, -7.478, 1773.81},
    {"WV02", "B", 0.988, -5.736, 2007.27},  {"WV02", "G", 0.936, -3.546, 1829.62},
    {"WV02", "Y", 0.949, -3.564, 1701.85},  {"WV02", "R", 0.952, -2.512, 1538.85},
    {"WV02", "RE", 0.974, -4.120, 1346.09}, {"WV02", "N", 0.961, -3.300, 1053.21},
    {"WV02", "N2", 1.002, -2.891, 856.599}, {"WV03", "P", 0.950, -3.629, 1574.41},
    {"WV03", "C", 0.905, -8.604, 1757.89},  {"WV03", "B", 0.940, -5.809, 2004.61},
    {"WV03", "G", 0.938, -4.996, 1830.18},  {"WV03", "Y", 0.962, -3.649, 1712.07},
    {"WV03", "R", 0.964, -3.021, 1535.33},  {"WV03", "RE", 1.000, -4.521, 1348.08},
    {"WV03", "N", 0.961, -5.522, 1055.94},  {"WV03", "N2", 0.978, -2.992, 858.77},
}};

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

}  // namespace

std::span<const BandCalibration> band_calibrations() { return kCalibrations; }

const BandCalibration& band_calibration(const std::string& satellite, const std::string& band) {
  bool known_satellite = false;
  for (const BandCalibration& c : kCalibrations) {
    known_satellite = known_satellite || satellite == c.satellite;
    if (satellite == c.satellite && band == c.band) return c;
  }
  if (!known_satellite)
    fail_input("no published radiometric calibration for satellite '", satellite, "' here (WV02 and WV03 have one)");
  fail_input("satellite ", satellite, " has no band '", band, "' (P, C, B, G, Y, R, RE, N, N2)");
}

double earth_sun_distance_au(double days) {
  const double julian_day = days + 2440587.5;
  const double g = (357.529 + 0.98560028 * (julian_day - 2451545.0)) * std::numbers::pi / 180.0;
  return 1.00014 - 0.01671 * std::cos(g) - 0.00014 * std::cos(2.0 * g);
}

nlohmann::json ReflectanceCoefficients::to_json() const { return {{"band", band}, {"scale", scale}, {"offset", offset}}; }

std::vector<ReflectanceCoefficients> reflectance_coefficients(const ImdMetadata& imd) {
  const std::optional<std::string> satellite = imd.image_text("satId");
  if (!satellite) fail_input("IMD '", imd.source, "': no IMAGE_1.satId (which satellite took the image)");
  const std::optional<std::string> time = imd.acquisition_time();
  if (!time) fail_input("IMD '", imd.source, "': no IMAGE_1.firstLineTime (the acquisition date)");
  const double sun_elevation = imd.require_image_number("meanSunEl");
  if (!(sun_elevation > 0 && sun_elevation <= 90))
    fail_input("IMD '", imd.source, "': meanSunEl = ", sun_elevation, " deg: the sun must be above the horizon");
  if (imd.bands.empty()) fail_input("IMD '", imd.source, "': no BAND_* group with absCalFactor and effectiveBandwidth");
  const double d = earth_sun_distance_au(iso8601_days(*time, "IMD '" + imd.source + "' acquisition time"));
  const double cos_zenith = std::cos((90.0 - sun_elevation) * std::numbers::pi / 180.0);
  std::vector<ReflectanceCoefficients> out;
  for (const ImdBand& b : imd.bands) {
    const BandCalibration* c = nullptr;
    try {
      c = &band_calibration(*satellite, b.name);
    } catch (const InputError& e) {
      fail_input("IMD '", imd.source, "': ", e.message());
    }
    const double to_reflectance = d * d * std::numbers::pi / (c->esun * cos_zenith);
    out.push_back({b.name, c->gain * b.abs_cal_factor / b.effective_bandwidth * to_reflectance, c->offset * to_reflectance});
  }
  return out;
}

void ToaSummary::operator+=(const ToaSummary& o) {
  if (bands.size() < o.bands.size()) bands.resize(o.bands.size());
  for (std::size_t k = 0; k < o.bands.size(); ++k) {
    Band& a = bands[k];
    const Band& b = o.bands[k];
    if (b.valid > 0) {
      a.min = a.valid ? std::min(a.min, b.min) : b.min;
      a.max = a.valid ? std::max(a.max, b.max) : b.max;
    }
    a.valid += b.valid, a.fill += b.fill, a.sum += b.sum;
  }
}

nlohmann::json ToaSummary::to_json() const {
  nlohmann::json j = nlohmann::json::array();
  for (const Band& b : bands)
    j.push_back({{"valid", b.valid},
                 {"fill", b.fill},
                 {"min", b.min},
                 {"max", b.max},
                 {"mean", b.valid ? b.sum / double(b.valid) : 0.0}});
  return j;
}

ToaResult write_toa_reflectance(const RasterSource& dn, RasterSink& out, const std::vector<ReflectanceCoefficients>& bands,
                                const StreamOptions& stream_options) {
  const RasterInfo in = dn.info(), oi = out.info();
  const int n = static_cast<int>(bands.size());
  if (in.bands != n)
    fail_input(dn.describe(), ": ", in.bands, " band(s), but the .IMD calibrates ", n, " (they must match, in order)");
  if (oi.bands != n || oi.width != in.width || oi.height != in.height || oi.type != PixelType::F32)
    fail_input("toa: the output must be float32 with the input's size and ", n, " band(s)");
  const Kernel<ToaSummary> kernel{
      .spec = {.name = "toa_reflectance",
               .inputs = {{.name = "dn", .type = PixelType::F32, .bands = n}},
               .outputs = {{.name = "reflectance", .type = PixelType::F32, .bands = n}}},
      .run = [&](const auto&, const TileInputs& tin, const TileOutputs& tout) {
        ToaSummary s;
        s.bands.resize(bands.size());
        for (int b = 0; b < n; ++b) {
          const View<const float> v = tin.get<float>(0, b);
          const View<float> r = tout.get<float>(0, b);
          const double scale = bands[std::size_t(b)].scale, offset = bands[std::size_t(b)].offset;
          ToaSummary::Band& t = s.bands[std::size_t(b)];
          const Rect rect = r.rect();
          for (i64 y = rect.y; y < rect.bottom(); ++y)
            for (i64 x = rect.x; x < rect.right(); ++x) {
              const float value = v(x, y);
              if (value == 0 || std::isnan(value)) {
                r(x, y) = kNaN;
                ++t.fill;
                continue;
              }
              const float rho = static_cast<float>(scale * value + offset);
              r(x, y) = rho;
              t.min = t.valid ? std::min(t.min, double(rho)) : rho;
              t.max = t.valid ? std::max(t.max, double(rho)) : rho;
              t.sum += rho;
              ++t.valid;
            }
        }
        return s;
      }};
  auto r = stream(kernel, {&dn}, {&out}, stream_options);
  return {std::move(r.summary), std::move(r.stream)};
}

nlohmann::json ToaImageResult::to_json() const {
  nlohmann::json out = nlohmann::json::array();
  const nlohmann::json figures = toa.summary.to_json();
  for (std::size_t b = 0; b < bands.size(); ++b) {
    nlohmann::json band = bands[b].to_json();
    band["reflectance"] = figures[b];
    out.push_back(band);
  }
  return out;
}

ToaImageResult write_toa_image(const std::filesystem::path& image, const std::filesystem::path& imd,
                               const std::filesystem::path& out, const StreamOptions& stream_options) {
  ToaImageResult r;
  r.bands = reflectance_coefficients(read_imd(imd));
  const auto source = raster::GdalSource::open(image);
  const RasterInfo in = source->info();
  ChipInfo info;
  info.width = in.width, info.height = in.height, info.bands = in.bands, info.type = PixelType::F32;
  auto chip = ChipFile::create_scratch(out, "toa", info);
  r.toa = write_toa_reflectance(*source, *chip, r.bands, stream_options);
  raster::GeoTiffOptions go;
  go.metadata = raster::metadata_of(*source);  // the image's georeferencing and RPC
  go.threads = stream_options.resolved_threads();
  raster::export_geotiff(static_cast<const RasterSource&>(*chip), out, go);
  return r;
}

}  // namespace tessera::stereo
