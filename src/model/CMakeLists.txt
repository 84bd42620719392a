add_library(fogcal_model positions.cpp earth.cpp rotation.cpp coefficient_layout.cpp sensor_model.cpp probe_type.cpp attitude.cpp
            stand.cpp temperature_model.cpp)
target_include_directories(fogcal_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_model PUBLIC Eigen3::Eigen)
