#include "report_html.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "tessera/core/atomic_file.hpp"
#include "tessera/core/error.hpp"
#include "tessera/geometry/rpc.hpp"
#include "tessera/raster/gdal_io.hpp"
#include "tessera/raster/quicklook.hpp"
#include "tessera/stereo/pipeline.hpp"
#include "tessera/stereo/rectified_pair.hpp"

namespace tessera::stereo::pipeline_detail {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string escape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// A JSON value as table text: numbers with `digits` decimals, null as a dash.
std::string cell(const json& v, int digits = 2) {
  if (v.is_null()) return "&ndash;";
  if (v.is_number_integer() || v.is_number_unsigned()) return std::to_string(v.get<std::int64_t>());
  if (v.is_number()) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(digits) << v.get<double>();
    return s.str();
  }
  if (v.is_string()) return escape(v.get<std::string>());
  return escape(v.dump());
}
std::string percent(const json& v) {
  if (!v.is_number()) return "&ndash;";
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << 100 * v.get<double>() << "%";
  return s.str();
}
const json& at(const json& j, std::initializer_list<const char*> path) {
  static const json kNull;
  const json* p = &j;
  for (const char* k : path) {
    if (!p->is_object() || !p->contains(k)) return kNull;
    p = &(*p)[k];
  }
  return *p;
}

// The rectification error histogram as a small SVG bar chart.
std::string histogram_svg(const json& rect_error) {
  const json& counts = rect_error["histogram"];
  const json& edges = rect_error["histogram_edges_px"];
  if (!counts.is_array() || counts.empty()) return "";
  double top = 1;
  for (const json& c : counts) top = std::max(top, c.get<double>());
  const int bar = 28, height = 90;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << bar * int(counts.size()) + 20 << "\" height=\""
    << height + 34 << "\" role=\"img\"><title>rectification error histogram</title>";
  for (std::size_t i = 0; i < counts.size(); ++i) {
    const double h = height * counts[i].get<double>() / top;
    s << "<rect x=\"" << 10 + bar * int(i) << "\" y=\"" << 10 + height - h << "\" width=\"" << bar - 3 << "\" height=\""
      << h << "\" fill=\"#4a78b5\"/>";
    std::ostringstream label;
    label << (i + 1 < edges.size() ? "" : "&gt;") << edges[i].get<double>();
    s << "<text x=\"" << 10 + bar * int(i) + (bar - 3) / 2 << "\" y=\"" << height + 24
      << "\" font-size=\"9\" text-anchor=\"middle\" font-family=\"sans-serif\">" << label.str() << "</text>";
  }
  s << "</svg>";
  return s.str();
}

// The images' footprints (corners localized with their RPCs at the middle
// of the height range) and the AOI polygon, in metres east and north of the
// AOI centre, as an SVG map.
std::string footprints_svg(const json& summary) {
  const json& centre = summary["centre"];
  const double lon0 = centre["lon"].get<double>(), lat0 = centre["lat"].get<double>(), h = centre["h"].get<double>();
  const double m_per_deg_lat = 111132.0, m_per_deg_lon = 111320.0 * std::cos(lat0 * M_PI / 180);
  const auto local = [&](double lon, double lat) {
    return Eigen::Vector2d((lon - lon0) * m_per_deg_lon, (lat - lat0) * m_per_deg_lat);
  };
  std::vector<std::pair<std::string, std::vector<Eigen::Vector2d>>> shapes;
  for (const json& im : summary["images"]) {
    const fs::path image = im["image"].get<std::string>();
    const geometry::RpcModel rpc = geometry::read_rpc(image);
    const RasterInfo info = raster::GdalSource::open(image)->info();
    std::vector<Eigen::Vector2d> corners;
    for (const auto& [x, y] : {std::pair{0.0, 0.0}, {double(info.width - 1), 0.0},
                               {double(info.width - 1), double(info.height - 1)}, {0.0, double(info.height - 1)}}) {
      const geometry::Localization l = geometry::localize(rpc, x, y, h);
      if (l.ok()) corners.push_back(local(l.lon, l.lat));
    }
    if (corners.size() == 4) shapes.emplace_back(im["id"].get<std::string>(), corners);
  }
  std::vector<Eigen::Vector2d> aoi;
  for (const json& p : summary["aoi_lonlat"]) aoi.push_back(local(p[0].get<double>(), p[1].get<double>()));
  double extent = 1;
  for (const auto& [id, c] : shapes)
    for (const auto& p : c) extent = std::max(extent, p.cwiseAbs().maxCoeff());
  for (const auto& p : aoi) extent = std::max(extent, p.cwiseAbs().maxCoeff());
  const double side = 360, scale = (side / 2 - 20) / extent;
  const auto point = [&](const Eigen::Vector2d& p) {
    std::ostringstream s;
    s << side / 2 + p.x() * scale << "," << side / 2 - p.y() * scale;
    return s.str();
  };
  static const char* kColours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"};
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << side + 120 << "\" height=\"" << side
    << "\" role=\"img\"><title>image footprints and the AOI</title>";
  for (std::size_t i = 0; i < shapes.size(); ++i) {
    std::string pts;
    for (const auto& p : shapes[i].second) pts += point(p) + " ";
    const char* colour = kColours[i % 8];
    s << "<polygon points=\"" << pts << "\" fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"1.5\"/>"
      << "<text x=\"" << side + 8 << "\" y=\"" << 20 + 16 * int(i) << "\" font-size=\"12\" font-family=\"sans-serif\" fill=\""
      << colour << "\">" << escape(shapes[i].first) << "</text>";
  }
  if (!aoi.empty()) {
    std::string pts;
    for (const auto& p : aoi) pts += point(p) + " ";
    s << "<polygon points=\"" << pts << "\" fill=\"#0002\" stroke=\"#000\" stroke-dasharray=\"4 2\"/>";
  }
  s << "<text x=\"4\" y=\"" << side - 6 << "\" font-size=\"10\" font-family=\"sans-serif\">"
    << std::lround(2 * extent) << " m across; north up; dashed: the AOI</text></svg>";
  return s.str();
}

class Page {
 public:
  void heading(const std::string& h) { body_ << "<h2>" << escape(h) << "</h2>\n"; }
  void raw(const std::string& html) { body_ << html << "\n"; }
  void table(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
    body_ << "<table><thead><tr>";
    for (const auto& h : header) body_ << "<th>" << escape(h) << "</th>";
    body_ << "</tr></thead><tbody>\n";
    for (const auto& r : rows) {
      body_ << "<tr>";
      for (const auto& c : r) body_ << "<td>" << c << "</td>";
      body_ << "</tr>\n";
    }
    body_ << "</tbody></table>\n";
  }
  void image(const std::string& file, const std::string& caption) {
    body_ << "<figure><img src=\"" << escape(file) << "\" alt=\"" << escape(caption) << "\"><figcaption>"
          << escape(caption) << "</figcaption></figure>\n";
  }
  std::string html(const std::string& title) const {
    std::ostringstream s;
    s << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << escape(title)
      << "</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse;"
         "margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}th{background:#eee}"
         "figure{display:inline-block;margin:0 1em 1em 0;vertical-align:top}img{max-width:24em;border:1px solid #ccc}"
         "figcaption{font-size:small}#failed{display:none;background:#fdd;padding:0.5em}</style></head>\n<body>\n"
      << "<p id=\"failed\">Some images of this report did not load: keep index.html in its report folder.</p>\n"
      << "<h1>" << escape(title) << "</h1>\n"
      << body_.str()
      << "<script>\n(function(){var imgs=document.images,ok=0,bad=0,left=imgs.length;\n"
         "function done(){document.body.dataset.imagesLoaded=ok;document.body.dataset.imagesFailed=bad;"
         "if(bad>0)document.getElementById('failed').style.display='block';}\n"
         "if(left===0){done();return;}\n"
         "for(var i=0;i<imgs.length;i++){(function(im){function fin(good){good?ok++:bad++;if(--left===0)done();}\n"
         "if(im.complete){fin(im.naturalWidth>0);}else{im.addEventListener('load',function(){fin(true);});"
         "im.addEventListener('error',function(){fin(false);});}})(imgs[i]);}})();\n</script>\n"
      << "</body></html>\n";
    return s.str();
  }

 private:
  std::ostringstream body_;
};

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::vector<fs::path> write_html_report(const fs::path& run_dir, const std::vector<std::string>& pair_ids,
                                        const json& summary) {
  const fs::path dir = run_dir / "report";
  fs::create_directories(dir);
  std::vector<fs::path> written;
  const auto quicklook = [&](const fs::path& raster, const std::string& name, raster::QuicklookOptions q) {
    q.max_size = 480;
    q.write_legend = false;
    q.source_name = raster.lexically_relative(run_dir).string();
    const auto source = raster::open_raster(raster);
    raster::write_quicklook(*source, dir / name, q);
    written.push_back(dir / name);
    return name;
  };
  const auto copy = [&](const fs::path& from, const std::string& name) {
    copy_file_atomically(from, dir / name);
    written.push_back(dir / name);
    return name;
  };

  Page page;
  const std::string title = "Tessera run" + (summary["name"].is_string() && !summary["name"].get<std::string>().empty()
                                                 ? ": " + summary["name"].get<std::string>()
                                                 : std::string());

  page.heading("Images");
  {
    std::vector<std::vector<std::string>> rows;
    for (const json& im : summary["images"])
      rows.push_back({cell(im["id"]), cell(im["acquisition_time"]), cell(im["off_nadir_deg"], 1),
                      cell(im["satellite_azimuth_deg"], 1), cell(im["satellite_elevation_deg"], 1),
                      cell(im["sun_azimuth_deg"], 1), cell(im["sun_elevation_deg"], 1), cell(im["angles_from"])});
    page.table({"image", "acquired", "off-nadir (deg)", "sat. azimuth", "sat. elevation", "sun azimuth",
                "sun elevation", "angles from"},
               rows);
  }

  page.raw("<figure>" + footprints_svg(summary) +
           "<figcaption>image footprints (RPC corners at the middle of the height range)</figcaption></figure>");

  if (const json& adjust = at(summary, {"stages", "adjust", "summary"}); adjust.is_object()) {
    page.heading("RPC bias adjustment");
    std::vector<std::vector<std::string>> rows;
    for (const auto& [id, b] : adjust["biases_px"].items()) rows.push_back({escape(id), cell(b["dx"], 3), cell(b["dy"], 3)});
    page.table({"image", "bias dx (px)", "bias dy (px)"}, rows);
    page.raw("<p>" + cell(adjust["tracks"], 0) + " tie-point tracks, " + cell(adjust["observations"], 0) +
             " observations; residual median " + cell(at(adjust, {"residual_median_px", "before"}), 3) + " px before, " +
             cell(at(adjust, {"residual_median_px", "after"}), 3) + " px after (gauge: " + cell(adjust["gauge"]) +
             "; adjust/adjust.json has them per image and pair).</p>");
  }

  page.heading("Pairs");
  {
    std::vector<std::vector<std::string>> rows;
    for (const json& p : summary["pairs"]) {
      const std::string id = p["id"].get<std::string>();
      const json& rect = at(summary, {"per_pair", id.c_str(), "rectify"});
      rows.push_back({cell(p["id"]), cell(p["time_difference_days"], 1), cell(p["intersection_angle_deg"], 1),
                      cell(p["expected_disparity_span_px"], 1), cell(at(rect, {"rectification_error_px", "mean"}), 3),
                      cell(at(summary, {"per_pair", id.c_str(), "match", "density"}), 3)});
    }
    page.table({"pair", "time difference (days)", "intersection (deg)", "expected span (px)",
                "rectification error mean (px)", "matcher density"},
               rows);
    page.raw("<p>" + std::to_string(summary["rejected_pairs"].get<int>()) +
             " more pairs were rejected by the selection (pairs.json says why).</p>");
  }

  page.heading("Rectified pairs and ground truth");
  for (const std::string& id : pair_ids) {
    const fs::path pair_dir = run_dir / "pairs" / id;
    page.raw("<h3>" + escape(id) + "</h3>");
    page.image(quicklook(pair_dir / "rect" / "ref_rect.tif", id + "_ref.png", {}), id + ": rectified reference");
    page.image(quicklook(pair_dir / "rect" / "sec_rect.tif", id + "_sec.png", {}), id + ": rectified secondary");
    const json truth = read_json_file(pair_dir / "truth" / "truth.json", " (the truth stage writes it)");
    raster::QuicklookOptions turbo;
    turbo.colormap = raster::Colormap::Turbo;
    turbo.low_value = truth["reference"]["disparity_range"][0].get<double>();
    turbo.high_value = truth["reference"]["disparity_range"][1].get<double>();
    if (!(*turbo.low_value < *turbo.high_value)) turbo.high_value = *turbo.low_value + 1;
    page.image(quicklook(pair_dir / "truth" / "disp_ref.tif", id + "_truth.png", turbo),
               id + ": ground-truth disparity (LRRL-checked)");
    page.image(quicklook(pair_dir / "disparity.tif", id + "_sgm.png", turbo), id + ": matcher disparity, same colours");
    const json eval = read_json_file(pair_dir / "rect" / "rect_eval.json", "");
    page.raw("<figure>" + histogram_svg(eval["rectification_error_px"]) +
             "<figcaption>rectification error |y_ref - y_sec| (px), world points on a 3D grid</figcaption></figure>");
  }

  page.heading("Fused DSM");
  page.image(copy(run_dir / "fused" / "hillshade.png", "fused_hillshade.png"), "fused DSM, hillshade");
  {
    const json& fuse = at(summary, {"stages", "fuse", "summary"});
    page.raw("<p>" + cell(fuse["inputs"]) + " pairwise DSMs, median per cell.</p>");
  }

  page.heading("LiDAR alignment");
  {
    const json& a = at(summary, {"stages", "align", "summary"});
    const auto row = [&](const char* name, const json& d) {
      return std::vector<std::string>{name, cell(d["cells"]), cell(d["median_abs_m"], 3), cell(d["nmad_m"], 3),
                                      cell(d["rmse_m"], 3), percent(d["within_1m"])};
    };
    page.table({"LiDAR vs fused DSM", "cells", "median |dh| (m)", "NMAD (m)", "RMSE (m)", "within 1 m"},
               {row("before", a["before"]), row("after", a["after"])});
    page.raw("<p>shift dx " + cell(at(a, {"shift_m", "dx"}), 3) + " m, dy " + cell(at(a, {"shift_m", "dy"}), 3) +
             " m, dz " + cell(at(a, {"shift_m", "dz"}), 3) + " m (" + cell(a["convention"]) + ")</p>");
  }

  page.heading("Ground truth");
  {
    std::vector<std::vector<std::string>> rows;
    bool exact = false;
    for (const std::string& id : pair_ids) {
      const json& t = at(summary, {"per_pair", id.c_str(), "truth"});
      const json& e = t["exact_truth"];
      exact = exact || !e.is_null();
      rows.push_back({escape(id), cell(at(t, {"reference", "truths"})), percent(at(t, {"reference", "lrrl", "removed_fraction"})),
                      cell(e["median_abs_px"], 3), cell(e["p95_abs_px"], 3), percent(e["within_1px"]),
                      cell(at(e, {"roofs", "mean_abs_px"}), 3)});
    }
    page.table({"pair", "pixels with truth", "LRRL removed", "vs exact: median |err| (px)", "p95 (px)",
                "within 1 px (holes as errors)", "roofs mean (px)"},
               rows);
    if (!exact) page.raw("<p>No exact truth: this AOI is not synthetic (the configuration names no truth.json).</p>");
  }

  page.heading("Matchers (figure 10 of the paper)");
  {
    const fs::path figure = run_dir / "eval" / "figure10.svg";
    if (fs::exists(figure)) page.raw("<figure>" + read_text(figure) + "<figcaption>bad-1, holes as errors</figcaption></figure>");
    std::vector<std::vector<std::string>> rows;
    for (const json& r : at(summary, {"evaluation", "per_pair"}))
      rows.push_back({cell(r["pair"]), cell(r["matcher"]), cell(r["bin"]), percent(at(r, {"all", "bad1"})),
                      percent(at(r, {"all", "bad2"})), percent(at(r, {"all", "density"})), cell(at(r, {"all", "mae"}), 3),
                      percent(at(r, {"buildings", "bad1"}))});
    page.table({"pair", "matcher", "days", "bad-1", "bad-2", "density", "MAE (px)", "bad-1 on buildings"}, rows);
  }

  page.heading("Time and memory");
  {
    std::vector<std::vector<std::string>> rows;
    for (const std::string& stage : pipeline_stages()) {
      if (!summary["stages"].contains(stage)) continue;
      const json& s = summary["stages"][stage];
      rows.push_back({escape(stage), cell(s["items"]), cell(s["seconds"], 2), cell(s["peak_rss_mib"], 0)});
    }
    page.table({"stage", "items", "seconds (as run)", "peak RSS so far (MiB)"}, rows);
    page.raw("<p>memory budget " + cell(summary["memory_budget_mib"], 0) + " MiB; peak RSS " +
             cell(summary["peak_rss_mib"], 0) + " MiB.</p>");
  }

  write_file_atomically(dir / "index.html", page.html(title));
  written.push_back(dir / "index.html");
  return written;
}

}  // namespace tessera::stereo::pipeline_detail
