# The file formats read and written without hardware or a store: plan, bench, truth, Allan input,
# points CSV and coefficient files, link URIs and the atomic writer of every output file. Apart
# so that the fuzz targets (fuzz/) link, and build, only what they test.
configure_file(build_info.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp @ONLY)
add_library(fogcal_files plan_file.cpp plan_writer.cpp truth_file.cpp allan_input.cpp points_csv.cpp bench_file.cpp turntable_map.cpp link_uri.cpp
            atomic_file.cpp text_file.cpp coefficient_file.cpp probe_type_json.cpp sha256.cpp json_text.cpp ${CMAKE_CURRENT_BINARY_DIR}/build_info.cpp)
fogcal_include_dirs(fogcal_files)
target_link_libraries(fogcal_files PUBLIC fogcal_calib_types fogcal_wire
                      PRIVATE PkgConfig::TOMLPP nlohmann_json::nlohmann_json OpenSSL::Crypto)

add_library(fogcal_bench run_store.cpp modbus_link.cpp modbus_turntable.cpp modbus_turntable_mapped.cpp modbus_chamber.cpp probe_link.cpp probe_frame.cpp probe_reader.cpp probe_clock.cpp
            frame_check.cpp wiring_check.cpp run_session.cpp sequencer.cpp operators.cpp stand_time_model.cpp
            coefficient_transfer.cpp calibration_temperatures.cpp allan_store_record.cpp verification.cpp)
fogcal_include_dirs(fogcal_bench)
target_link_libraries(fogcal_bench PUBLIC fogcal_files fogcal_calib fogcal_wire
                      PRIVATE PkgConfig::SQLITE3 PkgConfig::MODBUS ZLIB::ZLIB nlohmann_json::nlohmann_json)
