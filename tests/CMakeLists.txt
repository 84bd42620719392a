include(GoogleTest)
function(fogcal_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main GTest::gmock)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

fogcal_test(test_calib test_calib.cpp)
target_link_libraries(test_calib PRIVATE fogcal_world fogcal_bench)
target_compile_definitions(test_calib PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(test_bench test_bench.cpp)
target_link_libraries(test_bench PRIVATE fogcal_bench)
target_compile_definitions(test_bench PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(test_cli test_cli.cpp)
target_link_libraries(test_cli PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                            FOGCAL_BINARY="$<TARGET_FILE:fogcal>")
add_dependencies(test_cli fogcal)

fogcal_test(test_model test_model.cpp)
target_link_libraries(test_model PRIVATE fogcal_model)

fogcal_test(test_world test_world.cpp)
target_link_libraries(test_world PRIVATE fogcal_world)

fogcal_test(test_allan test_allan.cpp)
target_link_libraries(test_allan PRIVATE fogcal_calib fogcal_world fogcal_bench)
target_compile_definitions(test_allan PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
