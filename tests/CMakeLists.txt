include(GoogleTest)
function(fogcal_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main GTest::gmock)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

fogcal_test(wire_test wire_test.cpp)
target_link_libraries(wire_test PRIVATE fogcal_wire)
