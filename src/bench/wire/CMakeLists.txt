# fogcal_wire: the wire formats (register value codecs, described register fields, stand register map, probe frames, the
# coefficient image), written once and linked by both the application and the simulator.
# The standard library and zlib (CRC-32) only: no Eigen, no Ceres.
add_library(fogcal_wire word32.cpp register_value.cpp register_field.cpp register_map.cpp probe_protocol.cpp coefficient_image.cpp)
target_include_directories(fogcal_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_wire PRIVATE ZLIB::ZLIB)
