add_library(fogcal_world gaussian.cpp noise_source.cpp world.cpp in_process_bench.cpp)
target_include_directories(fogcal_world PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_world PUBLIC fogcal_model fogcal_calib)
