configure_file(build_info.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp @ONLY)
add_library(fogcal_bench plan_file.cpp truth_file.cpp allan_input.cpp sha256.cpp run_store.cpp points_csv.cpp
            bench_file.cpp modbus_turntable.cpp probe_link.cpp probe_reader.cpp probe_clock.cpp frame_check.cpp
            sequencer.cpp operators.cpp atomic_file.cpp json_text.cpp coefficient_file.cpp coefficient_transfer.cpp
            verification.cpp
            ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp)
target_include_directories(fogcal_bench PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_bench PUBLIC fogcal_calib fogcal_wire
                      PRIVATE PkgConfig::TOMLPP PkgConfig::SQLITE3 PkgConfig::MODBUS ZLIB::ZLIB OpenSSL::Crypto
                              nlohmann_json::nlohmann_json)
