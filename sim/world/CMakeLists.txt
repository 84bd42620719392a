# The simulated world (model only) and, apart, the in-process bench that runs a plan on it and
# returns calib's observations (and the noise model calib's error prediction takes).
add_library(fogcal_world gaussian.cpp noise_source.cpp world.cpp)
target_include_directories(fogcal_world PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_world PUBLIC fogcal_model)

add_library(fogcal_in_process_bench in_process_bench.cpp plan_prediction.cpp)
target_link_libraries(fogcal_in_process_bench PUBLIC fogcal_world fogcal_calib)
