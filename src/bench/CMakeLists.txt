find_package(ZLIB REQUIRED)
add_library(fogcal_bench plan_file.cpp truth_file.cpp allan_input.cpp atomic_file.cpp sha256.cpp run_store.cpp points_csv.cpp
            bench_file.cpp modbus_turntable.cpp probe_link.cpp sequencer.cpp operators.cpp)
target_include_directories(fogcal_bench PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_bench PUBLIC fogcal_calib fogcal_wire
                      PRIVATE PkgConfig::TOMLPP PkgConfig::SQLITE3 PkgConfig::MODBUS ZLIB::ZLIB nlohmann_json::nlohmann_json)
