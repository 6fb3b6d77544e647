# tessera::stereo_prepare: the front of the pipeline (imd.hpp: the .IMD
# metadata of DigitalGlobe / Maxar images; chips, reflectance, bundle
# adjustment and pair selection are to come, see README.md).
tessera_add_module(stereo_prepare SOURCES
  src/imd.cpp
)
target_link_libraries(tessera_stereo_prepare PUBLIC tessera::core)
