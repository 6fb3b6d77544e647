// The static HTML report of a `tessera run` folder: report/index.html with
// every image beside it in report/ (PNG quicklooks made here, the fused
// DSM's hillshade and each pair's disparity quicklook copied) or inlined
// (SVG charts: rectification error histograms, the matchers' bad-1 by time
// difference), so the folder can be moved or mailed and opened without a
// network.
//
// Sections: the AOI (images with dates and angles, their footprints on the
// fused DSM's grid), the pair table, per pair the rectified reference, its
// ground-truth disparity and the matcher's, and its rectification error
// histogram; the fused DSM's hillshade; the LiDAR alignment before and
// after; the ground truth against exact truth (synthetic AOIs) ; the
// matchers' scores (the paper's figure 10); time and memory per stage.
//
// A small script at the end of the page counts the images that loaded and
// those that did not (body data-images-loaded / data-images-failed) and
// shows a warning when any failed, e.g. after moving index.html alone.
//
// Failure modes: missing run files throw InputError naming them.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>


namespace tessera::stereo::pipeline_detail {

// Writes run_dir/report/ from the run's files and summary.json's content
// (`summary`); returns the files written (for the stage's manifest).
std::vector<std::filesystem::path> write_html_report(const std::filesystem::path& run_dir,
                                                     const std::vector<std::string>& pair_ids,
                                                     const nlohmann::json& summary);

}  // namespace tessera::stereo::pipeline_detail
