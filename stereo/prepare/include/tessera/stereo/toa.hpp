// Top-of-atmosphere reflectance of WorldView-2 and WorldView-3 images
// (DESIGN.md section 5, step 2), after DigitalGlobe's radiometric use notes
// (Kuester, "Radiometric Use of WorldView-2/-3 Imagery", 2016; the 2016v0
// absolute calibration, Thuillier 2003 solar irradiances):
//
//   radiance     L = GAIN x DN x absCalFactor / effectiveBandwidth + OFFSET
//                    [W m-2 sr-1 um-1]; absCalFactor and effectiveBandwidth
//                    from the image's .IMD (per band), GAIN and OFFSET the
//                    published per-band adjustment (band_calibration());
//   reflectance  rho = L x d^2 x pi / (ESUN x cos(theta_s)), d the Earth-Sun
//                    distance in AU on the acquisition date
//                    (earth_sun_distance_au()), theta_s = 90 deg - meanSunEl.
//
// So per band rho = scale x DN + offset (reflectance_coefficients()), and
// write_toa_reflectance() applies it as a tile kernel: float32 out, DN 0
// (the products' fill) gives NaN.
//
// Conventions: bands in the image's order, which is the order of the .IMD's
// BAND_* groups (imd.hpp); band names as the .IMD spells them without
// "BAND_" (P, C, B, G, Y, R, RE, N, N2).
// Failure modes (InputError naming the .IMD and what is missing): a
// satellite other than WV02/WV03 (no published calibration here), a band
// name it does not have, a missing satId, time or meanSunEl, the sun at or
// below the horizon, a raster whose band count differs from the .IMD's.
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tessera/core/raster_source.hpp"
#include "tessera/core/stream.hpp"
#include "tessera/stereo/imd.hpp"

namespace tessera::stereo {

struct BandCalibration {
  const char* satellite;  // the .IMD's satId: "WV02", "WV03"
  const char* band;       // the .IMD's band name: "P", "C", ...
  double gain, offset;    // the absolute calibration adjustment (2016v0)
  double esun;            // band-averaged solar irradiance at 1 AU, W m-2 um-1 (Thuillier 2003)
};
std::span<const BandCalibration> band_calibrations();
const BandCalibration& band_calibration(const std::string& satellite, const std::string& band);

// The Earth-Sun distance in astronomical units at `days` since
// 1970-01-01T00:00Z (the low-precision solar ephemeris of the notes:
// d = 1.00014 - 0.01671 cos g - 0.00014 cos 2g, g the Sun's mean anomaly).
double earth_sun_distance_au(double days);

// rho = scale x DN + offset for one band.
struct ReflectanceCoefficients {
  std::string band;
  double scale = 0, offset = 0;
  nlohmann::json to_json() const;
};
// Every band of the .IMD (in its order).
std::vector<ReflectanceCoefficients> reflectance_coefficients(const ImdMetadata& imd);

struct ToaSummary {
  struct Band {
    i64 valid = 0, fill = 0;
    double min = 0, max = 0, sum = 0;
  };
  std::vector<Band> bands;
  void operator+=(const ToaSummary& o);
  nlohmann::json to_json() const;
};

// DN of `dn` (every band) to reflectance in `out` (float32, as many bands),
// one coefficient set per band.
struct ToaResult {
  ToaSummary summary;
  StreamSummary stream;
};
ToaResult write_toa_reflectance(const RasterSource& dn, RasterSink& out, const std::vector<ReflectanceCoefficients>& bands,
                                const StreamOptions& stream_options);

// The reflectance of the image file `image` (DN, every band; calibrated by
// the .IMD `imd`) as the float32 GeoTIFF `out`, with the image's
// georeferencing and RPC: streamed through a scratch chip beside `out`, then
// published atomically. What `tessera toa` and the run's toa stage write.
struct ToaImageResult {
  std::vector<ReflectanceCoefficients> bands;
  ToaResult toa;
  nlohmann::json to_json() const;  // the coefficients and the reflectance figures, per band
};
ToaImageResult write_toa_image(const std::filesystem::path& image, const std::filesystem::path& imd,
                               const std::filesystem::path& out, const StreamOptions& stream_options);

}  // namespace tessera::stereo
