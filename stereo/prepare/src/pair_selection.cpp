#include "tessera/stereo/pair_selection.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>

#include "tessera/core/error.hpp"
#include "tessera/geometry/viewing.hpp"
#include "tessera/stereo/imd.hpp"

namespace tessera::stereo {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json optional_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json optional_json(const std::optional<std::string>& v) { return v ? json(*v) : json(nullptr); }

std::string format_number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

json Acquisition::to_json() const {
  json j = {{"id", id},
            {"image", image.string()},
            {"acquisition_time", optional_json(time)},
            {"satellite_azimuth_deg", satellite_azimuth_deg},
            {"satellite_elevation_deg", satellite_elevation_deg},
            {"off_nadir_deg", off_nadir_deg},
            {"sun_azimuth_deg", optional_json(sun_azimuth_deg)},
            {"sun_elevation_deg", optional_json(sun_elevation_deg)},
            {"angles_from", angles_from}};
  if (!satellite.empty()) j["satellite"] = satellite;
  if (!imd.empty()) j["imd"] = imd.string();
  return j;
}

Acquisition describe_acquisition(const std::string& id, const fs::path& image, const geometry::RpcModel& rpc,
                                 const GroundPoint& centre, fs::path imd) {
  Acquisition a;
  a.id = id;
  a.image = image;
  const geometry::ViewDirection view = geometry::satellite_direction(rpc, centre.lon, centre.lat, centre.h);
  a.satellite_azimuth_deg = view.azimuth_deg;
  a.satellite_elevation_deg = view.elevation_deg;
  a.off_nadir_deg = view.off_nadir_deg;
  if (imd.empty()) {
    fs::path beside = image;
    beside.replace_extension(".IMD");
    if (fs::exists(beside)) imd = beside;
  } else if (!fs::exists(imd)) {
    fail_input(image.string(), ": its metadata file ", imd.string(), " does not exist");
  }
  if (imd.empty()) return a;
  const ImdMetadata m = read_imd(imd);
  a.imd = imd;
  a.angles_from = "imd";
  if ((a.time = m.acquisition_time())) a.days = iso8601_days(*a.time, imd.string());
  a.sun_azimuth_deg = m.image_number("meanSunAz");
  a.sun_elevation_deg = m.image_number("meanSunEl");
  if (const auto v = m.image_number("meanSatAz")) a.satellite_azimuth_deg = *v;
  if (const auto v = m.image_number("meanSatEl")) a.satellite_elevation_deg = *v;
  if (const auto v = m.image_number("meanOffNadirViewAngle")) a.off_nadir_deg = *v;
  if (const auto v = m.image_text("satId")) a.satellite = *v;
  return a;
}

void PairSelectionOptions::validate() const {
  const auto bad = [](const char* name, double value, const std::string& allowed) {
    fail_input("pair selection option ", name, " = ", value, ": must ", allowed);
  };
  if (!(off_nadir_max_deg > 0 && off_nadir_max_deg <= 90)) bad("off_nadir_max_deg", off_nadir_max_deg, "lie in (0, 90]");
  if (!(intersection_max_deg > 0 && intersection_max_deg <= 180))
    bad("intersection_max_deg", intersection_max_deg, "lie in (0, 180]");
  if (!(intersection_min_deg >= 0 && intersection_min_deg <= intersection_max_deg))
    bad("intersection_min_deg", intersection_min_deg,
        "lie in [0, intersection_max_deg = " + format_number(intersection_max_deg) + "]");
  if (!(max_time_difference_days >= 0)) bad("max_time_difference_days", max_time_difference_days, "be >= 0");
  if (max_pairs_per_image < 0) bad("max_pairs_per_image", max_pairs_per_image, "be >= 0 (0: no limit)");
}

json PairSelectionOptions::to_json() const {
  return {{"off_nadir_max_deg", off_nadir_max_deg},
          {"intersection_min_deg", intersection_min_deg},
          {"intersection_max_deg", intersection_max_deg},
          {"max_time_difference_days",
           std::isfinite(max_time_difference_days) ? json(max_time_difference_days) : json(nullptr)},
          {"max_pairs_per_image", max_pairs_per_image}};
}

std::string CandidatePair::id(const std::vector<Acquisition>& images) const {
  return images.at(static_cast<std::size_t>(reference)).id + "_" + images.at(static_cast<std::size_t>(secondary)).id;
}

PairSelection select_pairs(std::vector<Acquisition> images, const std::vector<geometry::RpcModel>& rpcs,
                           const GroundPoint& centre, double height_min, double height_max,
                           const PairSelectionOptions& options) {
  options.validate();
  if (images.size() != rpcs.size())
    fail_input("select_pairs: ", images.size(), " images but ", rpcs.size(), " RPCs");
  if (!(height_min <= height_max)) fail_input("select_pairs: height range [", height_min, ", ", height_max, "] is empty");
  PairSelection s;
  s.centre = centre;
  s.height_min = height_min;
  s.height_max = height_max;
  s.images = std::move(images);

  std::vector<bool> kept(s.images.size(), true);
  for (std::size_t i = 0; i < s.images.size(); ++i)
    if (s.images[i].off_nadir_deg > options.off_nadir_max_deg) {
      kept[i] = false;
      s.dropped_images.push_back(s.images[i].id + ": off-nadir " + format_number(s.images[i].off_nadir_deg) +
                                 " deg above " + format_number(options.off_nadir_max_deg));
    }

  // Image motion of the centre as it rises through the height range.
  std::vector<Eigen::Vector2d> motion(s.images.size());
  for (std::size_t i = 0; i < s.images.size(); ++i)
    motion[i] = rpcs[i].project(centre.lon, centre.lat, height_max) - rpcs[i].project(centre.lon, centre.lat, height_min);

  std::vector<CandidatePair> candidates;
  for (std::size_t i = 0; i < s.images.size(); ++i)
    for (std::size_t k = i + 1; k < s.images.size(); ++k) {
      if (!kept[i] || !kept[k]) continue;
      CandidatePair c;
      c.reference = static_cast<int>(i);
      c.secondary = static_cast<int>(k);
      c.intersection_angle_deg = geometry::intersection_angle(rpcs[i], rpcs[k], centre.lon, centre.lat, centre.h);
      if (s.images[i].days && s.images[k].days) c.time_difference_days = std::abs(*s.images[k].days - *s.images[i].days);
      c.expected_disparity_span_px = (motion[k] - motion[i]).norm();
      if (c.intersection_angle_deg < options.intersection_min_deg || c.intersection_angle_deg > options.intersection_max_deg)
        c.rejected = "intersection angle " + format_number(c.intersection_angle_deg) + " deg outside [" +
                     format_number(options.intersection_min_deg) + ", " + format_number(options.intersection_max_deg) +
                     "]";
      else if (std::isfinite(options.max_time_difference_days) && !c.time_difference_days)
        c.rejected = "acquisition time unknown";
      else if (c.time_difference_days && *c.time_difference_days > options.max_time_difference_days)
        c.rejected = "time difference " + format_number(*c.time_difference_days) + " days above " +
                     format_number(options.max_time_difference_days);
      candidates.push_back(c);
    }

  std::vector<CandidatePair> passing;
  for (const CandidatePair& c : candidates) (c.rejected.empty() ? passing : s.rejected).push_back(c);
  std::stable_sort(passing.begin(), passing.end(), [](const CandidatePair& a, const CandidatePair& b) {
    const double ta = a.time_difference_days.value_or(std::numeric_limits<double>::infinity());
    const double tb = b.time_difference_days.value_or(std::numeric_limits<double>::infinity());
    return ta < tb;  // stable: list order among equal times
  });
  std::vector<int> uses(s.images.size(), 0);
  for (CandidatePair& c : passing) {
    const auto r = static_cast<std::size_t>(c.reference), q = static_cast<std::size_t>(c.secondary);
    if (options.max_pairs_per_image > 0 &&
        (uses[r] >= options.max_pairs_per_image || uses[q] >= options.max_pairs_per_image)) {
      c.rejected = "an image already in " + std::to_string(options.max_pairs_per_image) + " pairs";
      s.rejected.push_back(c);
      continue;
    }
    ++uses[r], ++uses[q];
    s.selected.push_back(c);
  }
  std::stable_sort(s.rejected.begin(), s.rejected.end(), [](const CandidatePair& a, const CandidatePair& b) {
    return std::pair(a.reference, a.secondary) < std::pair(b.reference, b.secondary);
  });
  return s;
}

json PairSelection::to_json(const PairSelectionOptions& options) const {
  const auto pair_json = [this](const CandidatePair& c) {
    const Acquisition& r = images.at(static_cast<std::size_t>(c.reference));
    const Acquisition& q = images.at(static_cast<std::size_t>(c.secondary));
    json j = {{"id", c.id(images)},
              {"reference", r.id},
              {"secondary", q.id},
              {"reference_time", optional_json(r.time)},
              {"secondary_time", optional_json(q.time)},
              {"time_difference_days", optional_json(c.time_difference_days)},
              {"intersection_angle_deg", c.intersection_angle_deg},
              {"expected_disparity_span_px", c.expected_disparity_span_px},
              {"reference_angles",
               {{"satellite_azimuth_deg", r.satellite_azimuth_deg}, {"satellite_elevation_deg", r.satellite_elevation_deg},
                {"sun_azimuth_deg", optional_json(r.sun_azimuth_deg)}, {"sun_elevation_deg", optional_json(r.sun_elevation_deg)}}},
              {"secondary_angles",
               {{"satellite_azimuth_deg", q.satellite_azimuth_deg}, {"satellite_elevation_deg", q.satellite_elevation_deg},
                {"sun_azimuth_deg", optional_json(q.sun_azimuth_deg)}, {"sun_elevation_deg", optional_json(q.sun_elevation_deg)}}}};
    if (!c.rejected.empty()) j["rejected"] = c.rejected;
    return j;
  };
  json j = {{"options", options.to_json()},
            {"centre", {{"lon", centre.lon}, {"lat", centre.lat}, {"h", centre.h}}},
            {"height_range_m", {height_min, height_max}},
            {"images", json::array()},
            {"dropped_images", dropped_images},
            {"pairs", json::array()},
            {"rejected_pairs", json::array()}};
  for (const Acquisition& a : images) j["images"].push_back(a.to_json());
  for (const CandidatePair& c : selected) j["pairs"].push_back(pair_json(c));
  for (const CandidatePair& c : rejected) j["rejected_pairs"].push_back(pair_json(c));
  return j;
}

std::vector<AoiImage> images_in_folder(const fs::path& folder) {
  if (!fs::is_directory(folder)) fail_input(folder.string(), ": not a folder of images");
  std::vector<AoiImage> images;
  for (const fs::directory_entry& e : fs::directory_iterator(folder)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (e.is_regular_file() && (ext == ".tif" || ext == ".tiff" || ext == ".ntf"))
      images.push_back({e.path().stem().string(), e.path(), {}});
  }
  if (images.empty()) fail_input(folder.string(), ": holds no images (.tif, .tiff, .ntf)");
  std::sort(images.begin(), images.end(), [](const AoiImage& a, const AoiImage& b) { return a.image < b.image; });
  return images;
}

GroundPoint default_centre(const geometry::RpcModel& first, double height_min, double height_max) {
  const double h = 0.5 * (height_min + height_max);
  const geometry::Localization l = geometry::localize(first, first.samp_off, first.line_off, h);
  if (!l.ok())
    fail_input("the first image's RPC centre does not localize at ", h, " m (", geometry::to_string(l.status), ")");
  return {l.lon, l.lat, h};
}

PairSelection select_image_pairs(const std::vector<AoiImage>& images, std::optional<GroundPoint> centre,
                                 double height_min, double height_max, const PairSelectionOptions& options,
                                 std::vector<geometry::RpcModel> rpcs) {
  if (images.size() < 2) fail_input("pair selection: ", images.size(), " image(s); a pair needs two");
  if (rpcs.empty())
    for (const AoiImage& image : images) rpcs.push_back(geometry::read_rpc(image.image));
  if (rpcs.size() != images.size())
    fail_input("pair selection: ", rpcs.size(), " RPCs for ", images.size(), " images");
  if (!centre) centre = default_centre(rpcs.front(), height_min, height_max);
  std::vector<Acquisition> acquisitions;
  std::set<std::string> ids;
  for (std::size_t i = 0; i < images.size(); ++i) {
    const std::string id = images[i].id.empty() ? images[i].image.stem().string() : images[i].id;
    if (!ids.insert(id).second) fail_input(images[i].image.string(), ": a second image with the id '", id, "'");
    acquisitions.push_back(describe_acquisition(id, images[i].image, rpcs[i], *centre, images[i].imd));
  }
  return select_pairs(std::move(acquisitions), rpcs, *centre, height_min, height_max, options);
}

}  // namespace tessera::stereo
