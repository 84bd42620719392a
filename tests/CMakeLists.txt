include(GoogleTest)
function(fogcal_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main GTest::gmock)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

fogcal_test(test_model test_model.cpp)
target_link_libraries(test_model PRIVATE fogcal_model)

fogcal_test(test_world test_world.cpp)
target_link_libraries(test_world PRIVATE fogcal_world)
