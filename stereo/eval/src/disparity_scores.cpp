#include "tessera/stereo/disparity_scores.hpp"

#include <cmath>

#include "tessera/core/error.hpp"

namespace tessera::stereo {

void DisparityScores::operator+=(const DisparityScores& o) {
  evaluated += o.evaluated, valid += o.valid, over_1 += o.over_1, over_2 += o.over_2, sum_abs += o.sum_abs;
}

double DisparityScores::density() const {
  return evaluated ? static_cast<double>(valid) / static_cast<double>(evaluated) : 0.0;
}

double DisparityScores::bad(double t) const {
  if (!evaluated) return 0.0;
  const i64 over = t == 1 ? over_1 : t == 2 ? over_2 : -1;
  TESSERA_ASSERT(over >= 0, "DisparityScores::bad: thresholds are 1 and 2 px, got ", t);
  return static_cast<double>(evaluated - valid + over) / static_cast<double>(evaluated);
}

double DisparityScores::mae() const { return valid ? sum_abs / static_cast<double>(valid) : 0.0; }

nlohmann::json DisparityScores::to_json() const {
  return {{"evaluated", evaluated}, {"valid", valid}, {"bad1", bad(1)}, {"bad2", bad(2)},
          {"density", density()},   {"mae", mae()}};
}

nlohmann::json DisparityEvaluation::to_json() const {
  nlohmann::json j = {{"all", all.to_json()},
                      {"convention", "holes count as errors in bad1/bad2; density beside; MAE over the valid pixels"}};
  if (has_mask) j["buildings"] = buildings.to_json();
  return j;
}

namespace {
struct ScorePair {
  DisparityScores all, buildings;
  void operator+=(const ScorePair& o) { all += o.all, buildings += o.buildings; }
};
}  // namespace

DisparityEvaluation evaluate_disparity(const RasterSource& disparity, const RasterSource& truth,
                                       const RasterSource* mask, const DisparityEvalOptions& options) {
  if (!std::isfinite(options.sign) || options.sign == 0)
    fail_input("disparity evaluation: the sign must be 1 or -1, got ", options.sign);
  const RasterInfo d = disparity.info(), t = truth.info();
  if (d.width != t.width || d.height != t.height)
    fail_input("disparity evaluation: '", disparity.describe(), "' is ", d.width, " x ", d.height, " but the truth '",
               truth.describe(), "' is ", t.width, " x ", t.height);
  if (mask && (mask->info().width != t.width || mask->info().height != t.height))
    fail_input("disparity evaluation: the mask '", mask->describe(), "' is ", mask->info().width, " x ",
               mask->info().height, " but the truth '", truth.describe(), "' is ", t.width, " x ", t.height);
  std::vector<InputPort> inputs{{.name = "disparity"}, {.name = "truth"}};
  std::vector<const RasterSource*> sources{&disparity, &truth};
  if (mask) {
    inputs.push_back({.name = "mask", .type = PixelType::U8});
    sources.push_back(mask);
  }
  const double sign = options.sign;
  const std::optional<double> floor = options.invalid_at_or_below;
  const Kernel<ScorePair> kernel{
      .spec = {.name = "disparity_scores", .inputs = inputs},
      .run = [sign, floor](const auto& ctx, const TileInputs& in, const TileOutputs&) {
        const View<const float> dv = in.get<float>(0), tv = in.get<float>(1);
        const bool with_mask = in.ports() > 2;
        const View<const std::uint8_t> mv = with_mask ? in.get<std::uint8_t>(2) : View<const std::uint8_t>();
        ScorePair s;
        const Rect& c = ctx.tile.core;
        for (i64 y = c.y; y < c.bottom(); ++y)
          for (i64 x = c.x; x < c.right(); ++x) {
            const double truth_d = tv(x, y);
            if (!std::isfinite(truth_d)) continue;
            const double raw = dv(x, y);
            const bool hole = !std::isfinite(raw) || (floor && raw <= *floor);
            DisparityScores one;
            one.evaluated = 1;
            if (!hole) {
              const double e = std::abs(sign * raw - truth_d);
              one.valid = 1;
              one.over_1 = e > 1;
              one.over_2 = e > 2;
              one.sum_abs = e;
            }
            s.all += one;
            if (with_mask && mv(x, y) != 0) s.buildings += one;
          }
        return s;
      }};
  StreamOptions so = options.stream;
  so.extent = Rect{0, 0, t.width, t.height};
  const auto r = stream(kernel, sources, {}, so);
  DisparityEvaluation e;
  e.all = r.summary.all;
  e.buildings = r.summary.buildings;
  e.has_mask = mask != nullptr;
  e.stream = r.stream;
  return e;
}

const char* time_difference_bin(double days) {
  const double d = std::abs(days);
  if (d < 25) return "<25";
  if (d < 100) return "25-100";
  if (d < 250) return "100-250";
  return ">250";
}

}  // namespace tessera::stereo
