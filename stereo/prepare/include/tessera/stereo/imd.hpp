// DigitalGlobe / Maxar .IMD image metadata: what the pipeline needs of it
// (acquisition time, sun and satellite angles for the dataset's metadata;
// per-band absCalFactor and effectiveBandwidth for top-of-atmosphere
// reflectance).
//
// The format: `key = value;` lines, string values in double quotes, list
// values in parentheses (possibly over several lines), groups between
// `BEGIN_GROUP = NAME` and `END_GROUP = NAME` (nested groups allowed), a
// final `END;`. Lines that are empty or start with `#` or `//` are skipped.
// Values are kept as text under "GROUP.key" ("key" at the top level, nested
// groups joined by dots); the fields below are read from them.
//
// Failure modes: an unreadable file, an unterminated group or list, a line
// that is neither, a number that does not parse, or (for the accessors that
// require one) a missing key: InputError naming the file, the line or key.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace tessera::stereo {

struct ImdBand {
  std::string name;              // the group's name without "BAND_": "P", "B", "N", ...
  double abs_cal_factor = 0;     // W m-2 sr-1 count-1
  double effective_bandwidth = 0;  // micrometres
};

struct ImdMetadata {
  std::string source;                        // the file, for messages
  std::map<std::string, std::string> values;  // "GROUP.key" -> value text (quotes removed)
  std::vector<ImdBand> bands;                // every BAND_* group with both calibration keys, in the file's
                                             // order (the image's band order)

  // The value of `key` (e.g. "IMAGE_1.meanSunEl"), if present.
  std::optional<std::string> text(const std::string& key) const;
  std::optional<double> number(const std::string& key) const;  // InputError if present but not a number
  // The same for the first IMAGE_* group's key (IMAGE_1 in single-image products).
  std::optional<std::string> image_text(const std::string& key) const;
  std::optional<double> image_number(const std::string& key) const;
  // Required: InputError naming the file and the key when absent.
  double require_image_number(const std::string& key) const;

  // The acquisition time: IMAGE_*.firstLineTime (or earliestAcqTime), ISO 8601 UTC.
  std::optional<std::string> acquisition_time() const;
};

ImdMetadata parse_imd(std::string_view text, const std::string& source);
ImdMetadata read_imd(const std::filesystem::path& path);

// Days since 1970-01-01T00:00:00Z of an ISO 8601 UTC time
// ("2015-06-15T16:00:00.000000Z", fractional seconds optional); InputError
// naming `what` if it does not parse.
double iso8601_days(const std::string& time, const std::string& what);

}  // namespace tessera::stereo
