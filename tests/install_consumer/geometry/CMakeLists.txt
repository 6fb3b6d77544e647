# An outside project using the installed geometry component:
# find_package(Tessera COMPONENTS geometry) must load what geometry stands on
# (raster, and through it GDAL) without naming it. Built and run by the
# `install_consumer` test (tests/install_consumer/run.sh).
cmake_minimum_required(VERSION 3.22)
project(TesseraGeometryConsumer LANGUAGES CXX)
find_package(Tessera 0.1 REQUIRED COMPONENTS geometry)
add_executable(geometry_consumer main.cpp)
target_link_libraries(geometry_consumer PRIVATE tessera::geometry)
