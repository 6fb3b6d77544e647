tessera_add_test(core_tests
  SOURCES
    basics_test.cpp
    atomic_file_test.cpp
    file_digest_test.cpp
    timer_test.cpp
    tile_grid_test.cpp
    chip_file_test.cpp
    tile_store_test.cpp
    stream_test.cpp
    kernel_api_test.cpp
    reduce_test.cpp
    budget_test.cpp
  LIBS tessera::core)
