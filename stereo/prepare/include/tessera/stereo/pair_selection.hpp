// Pair selection (DESIGN.md section 5, step 4): which images of an AOI make
// stereo pairs worth rectifying, after the heuristics of Facciolo, de
// Franchis and Meinhardt-Llopis (2017) that the paper follows: drop images
// too far from nadir; keep pairs whose intersection angle is neither so
// small that heights are poorly determined nor so large that the views
// differ too much to match; keep pairs whose acquisitions are close enough
// in time; sort by time difference (closest first).
//
// Every figure is taken at one ground point, the AOI's centre at the middle
// of its height range:
//   * an image's acquisition (describe_acquisition): time, satellite and sun
//     angles from its .IMD when it has one (DigitalGlobe's mean angles), the
//     satellite angles from its RPC otherwise (geometry/viewing.hpp; no time
//     and no sun then);
//   * a pair's intersection angle from the two RPCs' lines of sight;
//   * its expected disparity span: how far apart the secondary's and the
//     reference's image motions are when the ground point rises through the
//     height range (pixels), the width of the disparity range a matcher
//     needs before the rectification measures it.
// The reference of a pair is the image that comes first in the list.
//
// Failure modes: invalid options, images that cannot be localized at the
// centre and malformed .IMD files throw InputError naming the option or
// file. Images without an acquisition time pass a time-difference limit
// only when there is none (the default), and are then sorted last.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "tessera/geometry/rpc.hpp"

namespace tessera::stereo {

// One image as pair selection and the dataset's metadata see it.
struct Acquisition {
  std::string id;
  std::filesystem::path image;
  std::filesystem::path imd;         // empty: none found
  std::optional<std::string> time;   // ISO 8601 UTC, from the .IMD
  std::optional<double> days;        // the same in days since 1970-01-01
  double satellite_azimuth_deg = 0;  // clockwise from north, ground -> satellite
  double satellite_elevation_deg = 0;
  double off_nadir_deg = 0;
  std::optional<double> sun_azimuth_deg, sun_elevation_deg;
  std::string satellite;             // satId from the .IMD, if any
  std::string angles_from = "rpc";   // "imd" or "rpc"
  nlohmann::json to_json() const;
};

// The ground point every figure is taken at.
struct GroundPoint {
  double lon = 0, lat = 0, h = 0;
};

// The image's acquisition at `centre`: the satellite angles from its RPC,
// replaced by the .IMD's when `imd` names one (empty: the image's path with
// the extension .IMD, used if it exists).
Acquisition describe_acquisition(const std::string& id, const std::filesystem::path& image,
                                 const geometry::RpcModel& rpc, const GroundPoint& centre,
                                 std::filesystem::path imd = {});

struct PairSelectionOptions {
  double off_nadir_max_deg = 40;       // images seen further from nadir are dropped
  double intersection_min_deg = 5;     // pairs outside [min, max] are rejected
  double intersection_max_deg = 45;
  double max_time_difference_days = std::numeric_limits<double>::infinity();
  int max_pairs_per_image = 0;         // 0: no limit; else each image joins at most this many pairs (closest in time first)
  // Throws InputError naming the option ("pair selection option
  // intersection_min_deg = 50: must lie in [0, intersection_max_deg = 45]").
  void validate() const;
  nlohmann::json to_json() const;
};

struct CandidatePair {
  int reference = 0, secondary = 0;            // indices into PairSelection::images
  double intersection_angle_deg = 0;
  std::optional<double> time_difference_days;  // |t_sec - t_ref| when both times are known
  double expected_disparity_span_px = 0;
  std::string rejected;                        // empty: selected; else why not
  std::string id(const std::vector<Acquisition>& images) const;  // "<ref id>_<sec id>"
};

struct PairSelection {
  GroundPoint centre;
  double height_min = 0, height_max = 0;
  std::vector<Acquisition> images;
  std::vector<std::string> dropped_images;  // "<id>: <reason>"
  std::vector<CandidatePair> selected;      // sorted by time difference, then by id
  std::vector<CandidatePair> rejected;      // every other pair of kept images, in list order
  // pairs.json: the options, the images, the selected pairs (ids, dates,
  // time difference, both images' satellite and sun angles, intersection
  // angle, expected disparity span) and the rejected ones with reasons.
  nlohmann::json to_json(const PairSelectionOptions& options) const;
};

// The images with their RPCs (same order), the AOI centre and height range
// (MIN <= MAX, metres above the ellipsoid).
PairSelection select_pairs(std::vector<Acquisition> images, const std::vector<geometry::RpcModel>& rpcs,
                           const GroundPoint& centre, double height_min, double height_max,
                           const PairSelectionOptions& options);

// An image of an AOI as a configuration lists it.
struct AoiImage {
  std::string id;                // empty: the file's stem
  std::filesystem::path image;   // with an RPC (tags, .RPB, _RPC.TXT)
  std::filesystem::path imd;     // empty: beside the image if there
};

// The images of a folder: its GeoTIFF and NITF files (.tif, .tiff, .ntf,
// any case), sorted by name, ids their stems. Throws InputError naming the
// folder when it is missing or holds none.
std::vector<AoiImage> images_in_folder(const std::filesystem::path& folder);

// The AOI centre when none is given: the first image's RPC centre (its
// line and sample offsets) localized at the middle of the height range.
GroundPoint default_centre(const geometry::RpcModel& first, double height_min, double height_max);

// Reads every image's RPC (or takes rpcs[i] for images[i] when `rpcs` is
// not empty: the bundle adjustment's corrected ones), describes its
// acquisition at `centre` (default: default_centre()) and selects the pairs.
// Throws InputError naming an image without a readable RPC, or two images
// with the same id.
PairSelection select_image_pairs(const std::vector<AoiImage>& images, std::optional<GroundPoint> centre,
                                 double height_min, double height_max, const PairSelectionOptions& options,
                                 std::vector<geometry::RpcModel> rpcs = {});

}  // namespace tessera::stereo
