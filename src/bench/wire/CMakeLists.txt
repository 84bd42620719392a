# fogcal_wire: the wire formats (32-bit register codecs, stand register map, probe frames),
# written once and linked by both the application and the simulator. Standard library only.
add_library(fogcal_wire word32.cpp probe_protocol.cpp)
target_include_directories(fogcal_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
