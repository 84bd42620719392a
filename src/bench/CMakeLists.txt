configure_file(build_info.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp @ONLY)
add_library(fogcal_bench plan_file.cpp truth_file.cpp allan_input.cpp sha256.cpp run_store.cpp points_csv.cpp
            bench_file.cpp link_uri.cpp modbus_turntable.cpp probe_link.cpp probe_reader.cpp probe_clock.cpp
            frame_check.cpp run_session.cpp sequencer.cpp operators.cpp atomic_file.cpp json_text.cpp
            coefficient_file.cpp coefficient_transfer.cpp verification.cpp
            ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp)
fogcal_include_dirs(fogcal_bench)
target_link_libraries(fogcal_bench PUBLIC fogcal_calib fogcal_wire
                      PRIVATE PkgConfig::TOMLPP PkgConfig::SQLITE3 PkgConfig::MODBUS ZLIB::ZLIB OpenSSL::Crypto
                              nlohmann_json::nlohmann_json)
