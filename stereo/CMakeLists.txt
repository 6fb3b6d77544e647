# tessera::stereo: the pipeline's stages, one sub-folder and one library
# each (DESIGN.md section 2), in their order of dependence:
#
#   rectify/   tessera::stereo_rectify  tile-to-chip rectification and its evaluation
#   match/     tessera::stereo_match    SGM and OpenCV's StereoSGBM as tile kernels,
#                                       per-tile disparity ranges from a rectification plan
#   synth/     tessera::stereo_synth    the synthetic AOI writer (its RPC records
#                                       are rectified_pair.hpp's JSON)
#   dsm/       tessera::stereo_dsm      pairwise DSMs from disparities (triangulation,
#                                       gather rasterization on a UTM grid), fusion,
#                                       LiDAR alignment, building masks
#   truth/     tessera::stereo_truth    ground-truth disparities from the aligned LiDAR,
#                                       building masks in every view
#   eval/      tessera::stereo_eval     disparity scores against ground truth
#   prepare/   tessera::stereo_prepare  AOI chips, image metadata (.IMD), ToA reflectance,
#                                       tie points and the RPC bias adjustment, pair selection
#   dataset/   tessera::stereo_dataset  the benchmark dataset's files and tables
#   pipeline/  tessera::stereo_pipeline `tessera run`: every stage from one AOI
#                                       configuration, resumable
# tessera::stereo links every stage, for programs that want them all. Stages
# depend on core, raster and geometry; never on GDAL (rasters, metadata and
# CRSs go through tessera::raster).
add_subdirectory(rectify)
add_subdirectory(match)
add_subdirectory(synth)
add_subdirectory(dsm)
add_subdirectory(truth)
add_subdirectory(eval)
add_subdirectory(prepare)
add_subdirectory(dataset)
add_subdirectory(pipeline)

add_library(tessera_stereo INTERFACE)
add_library(tessera::stereo ALIAS tessera_stereo)
set_target_properties(tessera_stereo PROPERTIES EXPORT_NAME stereo)
target_link_libraries(tessera_stereo INTERFACE tessera::stereo_rectify tessera::stereo_match tessera::stereo_synth
                                                tessera::stereo_dsm tessera::stereo_truth tessera::stereo_eval
                                                tessera::stereo_prepare tessera::stereo_dataset tessera::stereo_pipeline)
install(TARGETS tessera_stereo EXPORT TesseraTargets-stereo)
install(EXPORT TesseraTargets-stereo NAMESPACE tessera:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/Tessera)
