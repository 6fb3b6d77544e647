# An outside project using an installed Tessera: find_package(Tessera) and
# tessera::core alone (no GDAL, OpenCV or Ceres needed). Built and run by the
# `install_consumer` test (tests/install_consumer/run.sh).
cmake_minimum_required(VERSION 3.22)
project(TesseraConsumer LANGUAGES CXX)
find_package(Tessera 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE tessera::core)
