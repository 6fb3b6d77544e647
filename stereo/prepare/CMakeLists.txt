# tessera::stereo_prepare: the front of the pipeline (imd.hpp: the .IMD
# metadata of DigitalGlobe / Maxar images; pair_selection.hpp: images'
# acquisitions and the pairs worth rectifying; bundle_adjust.hpp: tie points,
# tracks, and the RPC biases through geometry/bias_adjustment.hpp; toa.hpp:
# top-of-atmosphere reflectance; chips.hpp: AOI chips cut from full scenes).
tessera_add_module(stereo_prepare SOURCES
  src/imd.cpp
  src/pair_selection.cpp
  src/bundle_adjust.cpp
  src/toa.cpp
  src/chips.cpp
)
target_link_libraries(tessera_stereo_prepare
  PUBLIC tessera::core tessera::geometry nlohmann_json::nlohmann_json
  PRIVATE tessera::raster tessera::stereo_rectify)
