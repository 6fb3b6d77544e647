// select_pairs() on RPCs fitted to synthetic pushbroom cameras whose
// viewing geometry is known: the intersection angles against the cameras'
// own rays (ECEF, independent of the RPCs and of viewing.hpp's local
// frame), the expected disparity span against the cameras' image motion;
// the rules (off-nadir, intersection angle, time difference, per-image
// limit) with their reasons; the sort by time difference; the .IMD's angles
// and times replacing the RPC's; option validation.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <memory>

#include "input_error.hpp"
#include "temp_dir.hpp"
#include "tessera/geometry/synth/pushbroom_camera.hpp"
#include "tessera/geometry/synth/wgs84.hpp"
#include "tessera/stereo/pair_selection.hpp"

namespace tessera::stereo {
namespace {

namespace synth = geometry::synth;
using Eigen::Vector2d;
using Eigen::Vector3d;
using ::testing::HasSubstr;
using tessera::testing::input_error;

constexpr double kGround = 20;
const synth::Geodetic kTarget{-81.66, 30.32, kGround};

struct View {
  std::unique_ptr<synth::PushbroomCamera> camera;
  geometry::RpcModel rpc;
};

View make_view(double off_nadir, double azimuth) {
  View v;
  synth::PushbroomOptions o;
  o.target = kTarget;
  o.off_nadir_deg = off_nadir;
  o.satellite_azimuth_deg = azimuth;
  o.width = o.height = 800;
  v.camera = std::make_unique<synth::PushbroomCamera>(o);
  v.rpc = synth::fit_camera_rpc(*v.camera, kGround - 50, kGround + 50).rpc;
  return v;
}

// The camera's ray through the target's image point, ground -> satellite, in ECEF.
Vector3d camera_ray(const synth::PushbroomCamera& cam) {
  const Vector2d p = cam.project(kTarget.lon_deg, kTarget.lat_deg, kTarget.height);
  return (cam.localize_ecef(p.x(), p.y(), kTarget.height + 500) - cam.localize_ecef(p.x(), p.y(), kTarget.height))
      .normalized();
}

void write_imd(const std::filesystem::path& path, const std::string& time, double sat_el) {
  std::ofstream(path) << "version = \"28.3\";\nBEGIN_GROUP = IMAGE_1\n\tsatId = \"WV03\";\n\tfirstLineTime = " << time
                      << ";\n\tmeanSunAz = 150.5;\n\tmeanSunEl = 40.25;\n\tmeanSatEl = " << sat_el
                      << ";\nEND_GROUP = IMAGE_1\nEND;\n";
}

class PairSelectionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // a: near nadir; b: opposite side (wide angle); c: close to a (narrow
    // angle); d: far off nadir.
    const double geometry[4][2] = {{8, 100}, {20, 280}, {10, 110}, {38, 200}};
    const char* times[4] = {"2015-06-10T16:00:00Z", "2015-06-20T16:00:00Z", "2015-06-11T16:00:00Z",
                            "2015-09-01T16:00:00Z"};
    for (int i = 0; i < 4; ++i) {
      views.push_back(make_view(geometry[i][0], geometry[i][1]));
      rpcs.push_back(views.back().rpc);
      const std::string id = std::string(1, char('a' + i));
      const auto image = dir / (id + ".tif");
      write_imd(dir / (id + ".IMD"), times[i], 90 - geometry[i][0]);
      acquisitions.push_back(describe_acquisition(id, image, rpcs.back(), centre));
    }
  }
  testing::TempDir dir{"pairs"};
  GroundPoint centre{kTarget.lon_deg, kTarget.lat_deg, kGround};
  std::vector<View> views;
  std::vector<geometry::RpcModel> rpcs;
  std::vector<Acquisition> acquisitions;
};

TEST_F(PairSelectionTest, AnglesAndSpansAgreeWithTheCameras) {
  PairSelectionOptions o;
  o.off_nadir_max_deg = 45;
  o.intersection_min_deg = 0;
  o.intersection_max_deg = 90;
  const PairSelection s = select_pairs(acquisitions, rpcs, centre, kGround - 30, kGround + 30, o);
  ASSERT_EQ(s.selected.size(), 6u);
  for (const CandidatePair& c : s.selected) {
    const auto& cr = *views[static_cast<std::size_t>(c.reference)].camera;
    const auto& cs = *views[static_cast<std::size_t>(c.secondary)].camera;
    const double truth = std::acos(std::clamp(camera_ray(cr).dot(camera_ray(cs)), -1.0, 1.0)) * 180 / M_PI;
    EXPECT_NEAR(c.intersection_angle_deg, truth, 0.02) << c.id(s.images);
    // An Eigen::Vector2d, not `auto`: the difference expression would refer
    // to the two projections after they are gone.
    const auto motion = [&](const synth::PushbroomCamera& cam) -> Eigen::Vector2d {
      return cam.project(kTarget.lon_deg, kTarget.lat_deg, kGround + 30) -
             cam.project(kTarget.lon_deg, kTarget.lat_deg, kGround - 30);
    };
    EXPECT_NEAR(c.expected_disparity_span_px, (motion(cs) - motion(cr)).norm(), 0.05) << c.id(s.images);
  }
  // Sorted by time difference: a-c (1 day) first, then a-b (10), c-b (9)...
  EXPECT_EQ(s.selected[0].id(s.images), "a_c");
  EXPECT_NEAR(*s.selected[0].time_difference_days, 1.0, 1e-9);
  for (std::size_t i = 1; i < s.selected.size(); ++i)
    EXPECT_LE(*s.selected[i - 1].time_difference_days, *s.selected[i].time_difference_days);
  // The wide pair a-b sees a much larger span than the narrow a-c.
  const auto find = [&](const std::string& id) {
    for (const auto& c : s.selected)
      if (c.id(s.images) == id) return c;
    ADD_FAILURE() << id;
    return CandidatePair{};
  };
  EXPECT_GT(find("a_b").expected_disparity_span_px, 5 * find("a_c").expected_disparity_span_px);
}

TEST_F(PairSelectionTest, TheRulesRejectWithTheirReasons) {
  PairSelectionOptions o;  // defaults: off-nadir <= 40, intersection [5, 45]
  o.off_nadir_max_deg = 30;
  o.max_time_difference_days = 15;
  const PairSelection s = select_pairs(acquisitions, rpcs, centre, kGround - 30, kGround + 30, o);
  ASSERT_EQ(s.dropped_images.size(), 1u);
  EXPECT_NE(s.dropped_images[0].find("d: off-nadir"), std::string::npos) << s.dropped_images[0];
  // a-c is too narrow; a-b (10 days) and b-c (9 days) pass, b-c first.
  ASSERT_EQ(s.selected.size(), 2u);
  EXPECT_EQ(s.selected[0].id(s.images), "b_c");  // the reference is the image listed first
  EXPECT_EQ(s.selected[1].id(s.images), "a_b");
  ASSERT_EQ(s.rejected.size(), 1u);
  EXPECT_EQ(s.rejected[0].id(s.images), "a_c");
  EXPECT_NE(s.rejected[0].rejected.find("intersection angle"), std::string::npos) << s.rejected[0].rejected;

  o.max_time_difference_days = 9.5;
  const PairSelection t = select_pairs(acquisitions, rpcs, centre, kGround - 30, kGround + 30, o);
  ASSERT_EQ(t.selected.size(), 1u);
  EXPECT_EQ(t.selected[0].id(t.images), "b_c");
  bool time_reason = false;
  for (const auto& c : t.rejected) time_reason |= c.rejected.find("time difference 10 days above 9.5") == 0;
  EXPECT_TRUE(time_reason);

  // Each image in at most one pair: b-c, closest in time, takes b from a-b.
  o.max_time_difference_days = std::numeric_limits<double>::infinity();
  o.max_pairs_per_image = 1;
  const PairSelection u = select_pairs(acquisitions, rpcs, centre, kGround - 30, kGround + 30, o);
  ASSERT_EQ(u.selected.size(), 1u);
  EXPECT_EQ(u.selected[0].id(u.images), "b_c");

  const nlohmann::json j = s.to_json(o);
  EXPECT_EQ(j["pairs"].size(), 2u);
  EXPECT_EQ(j["pairs"][1]["reference_time"], "2015-06-10T16:00:00Z");
  EXPECT_EQ(j["rejected_pairs"][0]["id"], "a_c");
  EXPECT_EQ(j["dropped_images"].size(), 1u);
}

TEST_F(PairSelectionTest, TheImdReplacesTheRpcAngles) {
  const Acquisition& a = acquisitions[0];
  EXPECT_EQ(a.angles_from, "imd");
  EXPECT_EQ(a.satellite, "WV03");
  EXPECT_DOUBLE_EQ(a.satellite_elevation_deg, 82);
  EXPECT_DOUBLE_EQ(*a.sun_elevation_deg, 40.25);
  EXPECT_EQ(*a.time, "2015-06-10T16:00:00Z");
  // Without an .IMD: the RPC's angles, no time, no sun.
  const Acquisition r = describe_acquisition("x", dir / "none.tif", rpcs[0], centre);
  EXPECT_EQ(r.angles_from, "rpc");
  EXPECT_FALSE(r.time.has_value());
  EXPECT_FALSE(r.sun_elevation_deg.has_value());
  // Off-nadir 8 deg at the camera's 617 km: zenith asin((R + H) / R sin 8 deg) at the ground.
  const double zenith = std::asin((6371e3 + 617e3) / 6371e3 * std::sin(8 * M_PI / 180)) * 180 / M_PI;
  EXPECT_NEAR(r.satellite_elevation_deg, 90 - zenith, 0.05);
  EXPECT_NEAR(r.satellite_azimuth_deg, 100, 0.5);
  // An image without a time fails a time-difference limit, with a reason.
  std::vector<Acquisition> mixed = {acquisitions[0], r};
  PairSelectionOptions o;
  o.max_time_difference_days = 100;
  mixed[1].id = "b";
  const PairSelection s = select_pairs(mixed, {rpcs[0], rpcs[1]}, centre, kGround - 30, kGround + 30, o);
  ASSERT_EQ(s.rejected.size(), 1u);
  EXPECT_EQ(s.rejected[0].rejected, "acquisition time unknown");
  EXPECT_THAT(input_error([&] { describe_acquisition("x", dir / "a.tif", rpcs[0], centre, dir / "missing.IMD"); }),
              HasSubstr("missing.IMD"));
}

TEST(PairSelectionOptions, ValidationNamesTheOption) {
  PairSelectionOptions o;
  o.intersection_min_deg = 50;
  EXPECT_THAT(input_error([&] { o.validate(); }),
              HasSubstr("intersection_min_deg = 50: must lie in [0, intersection_max_deg = 45]"));
  o = {};
  o.max_pairs_per_image = -1;
  EXPECT_THAT(input_error([&] { o.validate(); }), HasSubstr("max_pairs_per_image"));
  o = {};
  o.off_nadir_max_deg = 0;
  EXPECT_THAT(input_error([&] { o.validate(); }), HasSubstr("off_nadir_max_deg"));
}

}  // namespace
}  // namespace tessera::stereo
