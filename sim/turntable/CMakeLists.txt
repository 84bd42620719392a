add_library(fogcal_stand stand_controller.cpp mapped_stand.cpp)
target_include_directories(fogcal_stand PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_stand PUBLIC fogcal_world fogcal_wire PkgConfig::MODBUS)

# The simulated probe's firmware for its attitude frames (docs/probe-protocol.md §Attitude frame).
add_library(fogcal_probe_firmware probe_attitude.cpp)
target_include_directories(fogcal_probe_firmware PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fogcal_probe_firmware PUBLIC fogcal_model fogcal_wire)

add_executable(fogcal-sim main.cpp simulator.cpp modbus_server.cpp chamber_controller.cpp net.cpp)
target_link_libraries(fogcal-sim PRIVATE fogcal_stand fogcal_probe_firmware fogcal_wire fogcal_bench CLI11::CLI11 nlohmann_json::nlohmann_json util)
set_target_properties(fogcal-sim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
install(TARGETS fogcal-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
