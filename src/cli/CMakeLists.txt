add_executable(fogcal main.cpp simulate_command.cpp allan_command.cpp coefficients_json.cpp runs_command.cpp
                      points_command.cpp solve_command.cpp run_command.cpp parse_errors.cpp
                      export_command.cpp inspect_command.cpp upload_command.cpp verify_command.cpp report_command.cpp
                      report_svg.cpp plan_command.cpp)
target_link_libraries(fogcal PRIVATE fogcal_bench fogcal_in_process_bench fogcal_calib CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
# Where `fogcal plan optimize` finds the paper plan when --target is not given.
target_compile_definitions(fogcal PRIVATE FOGCAL_INSTALLED_PLANS="${CMAKE_INSTALL_FULL_DATADIR}/fogcal/plans"
                                          FOGCAL_SOURCE_PLANS="${PROJECT_SOURCE_DIR}/plans")
set_target_properties(fogcal PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
install(TARGETS fogcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
