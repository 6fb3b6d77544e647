#include "vertical_consistency.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "tessera/geometry/affine.hpp"

namespace tessera::stereo::detail {

namespace {

double median(std::vector<double> v) {
  const std::size_t n = v.size(), k = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  if (n % 2 == 1) return v[k];
  const double upper = v[k];
  return 0.5 * (*std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k)) + upper);
}

}  // namespace

double row_shift(const TileRowCorrection& t, const Eigen::Vector2d& q) {
  const Eigen::Vector2d s = geometry::apply_homography(t.S2, q);
  return geometry::apply_homography(t.V * t.S2, q).y() - s.y();
}

std::vector<VerticalDeparture> find_vertical_departures(const std::vector<TileRowCorrection>& tiles,
                                                        double max_departure_px) {
  std::map<std::pair<i64, i64>, std::size_t> at;
  for (std::size_t k = 0; k < tiles.size(); ++k)
    if (tiles[k].fitted) at[{tiles[k].col, tiles[k].row}] = k;
  std::vector<VerticalDeparture> out;
  for (std::size_t k = 0; k < tiles.size(); ++k) {
    const TileRowCorrection& t = tiles[k];
    if (!t.fitted) continue;
    std::vector<std::size_t> neighbours;
    for (i64 dr = -1; dr <= 1; ++dr)
      for (i64 dc = -1; dc <= 1; ++dc) {
        if (dr == 0 && dc == 0) continue;
        const auto it = at.find({t.col + dc, t.row + dr});
        if (it != at.end()) neighbours.push_back(it->second);
      }
    if (neighbours.size() < 3) continue;
    const auto consensus = [&](const Eigen::Vector2d& q) {
      std::vector<double> shifts;
      shifts.reserve(neighbours.size());
      for (std::size_t j : neighbours) shifts.push_back(row_shift(tiles[j], q));
      return median(std::move(shifts));
    };
    double departure = 0;
    Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
    int probes = 0;
    for (const auto& q : t.probes) {
      if (!q.allFinite()) continue;
      departure = std::max(departure, std::abs(row_shift(t, q) - consensus(q)));
      centroid += q;
      ++probes;
    }
    if (probes == 0 || !(departure > max_departure_px)) continue;
    out.push_back({k, departure, consensus(centroid / double(probes))});
  }
  return out;
}

}  // namespace tessera::stereo::detail
