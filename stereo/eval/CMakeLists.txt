# tessera::stereo_eval: the accuracy figures (disparity_scores.hpp: a
# disparity map against ground truth, bad-1/bad-2 with holes as errors,
# density, MAE, overall and inside the building mask; the paper's
# time-difference bins; dataset_eval.hpp: matchers and submissions scored on a
# tessera export dataset, by pair and by time-difference bin; tie_points.hpp:
# the ground truth against annotated tie points; exact_truth.hpp: against a
# synthetic AOI's exact correspondences; middlebury.hpp: Middlebury pairs and
# their truth in our conventions, and the sub-pixel figure on common pixels).
tessera_add_module(stereo_eval SOURCES
  src/disparity_scores.cpp
  src/dataset_eval.cpp
  src/tie_points.cpp
  src/exact_truth.cpp
  src/middlebury.cpp
)
target_link_libraries(tessera_stereo_eval
  PUBLIC tessera::core tessera::geometry tessera::stereo_rectify nlohmann_json::nlohmann_json
  PRIVATE tessera::raster tessera::stereo_match tessera::stereo_rectify opencv_core opencv_imgproc opencv_imgcodecs)
