include(GoogleTest)

# One precompiled header of what the tests include most (GoogleTest, nlohmann-json, Eigen, the
# standard library), reused by every test program: a third of a test's compile time is these
# headers. Off by default under a compiler launcher (ccache compiles whatever uses a precompiled
# header uncached unless told otherwise, and is the faster of the two for a local rebuild), so on
# in CI's fresh builds.
if(CMAKE_CXX_COMPILER_LAUNCHER)
  set(fogcal_test_pch_default OFF)
else()
  set(fogcal_test_pch_default ON)
endif()
option(FOGCAL_TEST_PCH "A precompiled header for the test programs" ${fogcal_test_pch_default})
if(FOGCAL_TEST_PCH)
  add_library(fogcal_test_pch OBJECT test_pch.cpp)
  target_link_libraries(fogcal_test_pch PRIVATE GTest::gtest GTest::gmock nlohmann_json::nlohmann_json Eigen3::Eigen)
  target_precompile_headers(fogcal_test_pch PRIVATE
    <gtest/gtest.h> <gmock/gmock.h> <nlohmann/json.hpp> <Eigen/Dense>
    <algorithm> <array> <atomic> <chrono> <cmath> <cstdint> <cstdio> <filesystem> <fstream> <functional>
    <map> <memory> <optional> <random> <set> <sstream> <string> <thread> <variant> <vector>)
endif()

# fogcal_test(NAME SOURCE... [SOURCE_DIR] [RUNS PROGRAM...] [LIBS LIBRARY...]): a GoogleTest
# program and its tests in ctest. SOURCE_DIR: it reads the repository's files (plans/, benches/),
# found through FOGCAL_SOURCE_DIR. RUNS: the programs it starts as child processes, fogcal
# (FOGCAL_BINARY) and fogcal-sim (FOGCAL_SIM_PATH), built before it. LIBS: what it links.
function(fogcal_test name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "SOURCE_DIR" "" "RUNS;LIBS")
  add_executable(${name} ${arg_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE GTest::gtest_main GTest::gmock ${arg_LIBS})
  if(arg_SOURCE_DIR)
    target_compile_definitions(${name} PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endif()
  foreach(program IN LISTS arg_RUNS)
    if(program STREQUAL "fogcal")
      target_compile_definitions(${name} PRIVATE FOGCAL_BINARY="$<TARGET_FILE:fogcal>")
    elseif(program STREQUAL "fogcal-sim")
      target_compile_definitions(${name} PRIVATE FOGCAL_SIM_PATH="$<TARGET_FILE:fogcal-sim>")
    else()
      message(FATAL_ERROR "fogcal_test(${name}): RUNS ${program}: a test runs fogcal or fogcal-sim")
    endif()
    add_dependencies(${name} ${program})
  endforeach()
  if(TARGET fogcal_test_pch)
    target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json Eigen3::Eigen)
    target_precompile_headers(${name} REUSE_FROM fogcal_test_pch)
  endif()
  # Only a deliberate skip (a missing Python peer, outside CI) is a skip: GoogleTest also prints
  # "[  SKIPPED ]" for the tests of a suite whose SetUpTestSuite failed, which must fail.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES SKIP_REGULAR_EXPRESSION "skipped: no allantools venv")
endfunction()

# An end-to-end suite: fogcal and fogcal-sim as child processes over loopback (tests/e2e_harness.hpp).
function(fogcal_e2e_test name)
  fogcal_test(${name} ${name}.cpp SOURCE_DIR RUNS fogcal fogcal-sim
              LIBS fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)
endfunction()

fogcal_test(calib_test calib_test.cpp SOURCE_DIR LIBS fogcal_in_process_bench fogcal_bench)

fogcal_test(bench_test bench_test.cpp SOURCE_DIR LIBS fogcal_bench nlohmann_json::nlohmann_json)

fogcal_test(cli_test cli_test.cpp SOURCE_DIR RUNS fogcal LIBS nlohmann_json::nlohmann_json)

fogcal_test(model_test model_test.cpp LIBS fogcal_model)

fogcal_test(world_test world_test.cpp LIBS fogcal_world)

fogcal_test(gaussian_test gaussian_test.cpp LIBS fogcal_world)

fogcal_test(allan_test allan_test.cpp)
target_link_libraries(allan_test PRIVATE fogcal_calib fogcal_in_process_bench fogcal_bench)
target_compile_definitions(allan_test PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(wire_test wire_test.cpp coefficient_image_test.cpp LIBS fogcal_wire)

fogcal_test(sim_modbus_test sim_modbus_test.cpp SOURCE_DIR RUNS fogcal-sim
            LIBS fogcal_wire PkgConfig::MODBUS nlohmann_json::nlohmann_json)

find_package(ZLIB REQUIRED)  # an independent CRC-32 for the coefficient-file test
fogcal_test(sim_probe_test sim_probe_test.cpp RUNS fogcal-sim
            LIBS fogcal_wire nlohmann_json::nlohmann_json ZLIB::ZLIB)

# The independent Modbus peer: pymodbus in the repo's .venv (scripts/setup installs it).
set(FOGCAL_VENV_PYTHON ${PROJECT_SOURCE_DIR}/.venv/bin/python)
if(EXISTS ${FOGCAL_VENV_PYTHON})
  add_test(NAME pymodbus_stand
           COMMAND ${FOGCAL_VENV_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/pymodbus_stand_test.py $<TARGET_FILE:fogcal-sim>)
  set_tests_properties(pymodbus_stand PROPERTIES TIMEOUT 30)
else()
  message(WARNING "no ${FOGCAL_VENV_PYTHON}: run scripts/setup to enable the pymodbus test")
endif()

# The coefficient file: canonical form, JSON <-> image, the atomic writer; Python's hashlib as an
# independent reader of the canonical form when the .venv is there.
fogcal_test(coefficient_file_test coefficient_file_test.cpp SOURCE_DIR
            LIBS fogcal_bench fogcal_world nlohmann_json::nlohmann_json)
if(EXISTS ${FOGCAL_VENV_PYTHON})
  target_compile_definitions(coefficient_file_test PRIVATE FOGCAL_VENV_PYTHON="${FOGCAL_VENV_PYTHON}")
endif()

# solve -> export -> inspect -> upload to fogcal-sim over loopback.
fogcal_test(coefficient_e2e_test coefficient_e2e_test.cpp SOURCE_DIR RUNS fogcal fogcal-sim
            LIBS fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)

fogcal_test(world_motion_test world_motion_test.cpp LIBS fogcal_world)

fogcal_test(run_store_test run_store_test.cpp)
target_link_libraries(run_store_test PRIVATE fogcal_bench fogcal_in_process_bench PkgConfig::SQLITE3 ZLIB::ZLIB)  # zlib: version-4 chunks
target_compile_definitions(run_store_test PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(points_csv_test points_csv_test.cpp LIBS fogcal_bench)

fogcal_test(store_cli_test store_cli_test.cpp SOURCE_DIR RUNS fogcal
            LIBS fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)

fogcal_test(cli_input_test cli_input_test.cpp SOURCE_DIR RUNS fogcal
            LIBS fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)

fogcal_test(full_fit_test full_fit_test.cpp SOURCE_DIR LIBS fogcal_calib fogcal_in_process_bench fogcal_bench)

# The application's stand driver and probe link against fogcal-sim over loopback.
fogcal_test(turntable_test turntable_test.cpp RUNS fogcal-sim
            LIBS fogcal_bench PkgConfig::MODBUS nlohmann_json::nlohmann_json)

fogcal_test(turntable_map_test turntable_map_test.cpp SOURCE_DIR RUNS fogcal-sim
            LIBS fogcal_bench PkgConfig::MODBUS nlohmann_json::nlohmann_json)
# The thermal chamber: register codec, [chamber] of the bench file, the driver against fogcal-sim.
fogcal_test(chamber_test chamber_test.cpp RUNS fogcal-sim LIBS fogcal_bench nlohmann_json::nlohmann_json)

fogcal_test(probe_link_test probe_link_test.cpp RUNS fogcal-sim LIBS fogcal_bench nlohmann_json::nlohmann_json util)

fogcal_test(bench_file_test bench_file_test.cpp SOURCE_DIR LIBS fogcal_bench)

fogcal_test(link_uri_test link_uri_test.cpp LIBS fogcal_bench)

fogcal_test(run_session_test run_session_test.cpp SOURCE_DIR LIBS fogcal_bench fogcal_world PkgConfig::SQLITE3)

fogcal_test(sequencer_test sequencer_test.cpp SOURCE_DIR LIBS fogcal_bench fogcal_in_process_bench)

fogcal_e2e_test(run_e2e_test)
fogcal_e2e_test(chamber_e2e_test)

fogcal_test(allan_store_test allan_store_test.cpp)
target_link_libraries(allan_store_test PRIVATE fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)
target_compile_definitions(allan_store_test PRIVATE FOGCAL_BINARY="$<TARGET_FILE:fogcal>")
add_dependencies(allan_store_test fogcal)

fogcal_test(probe_clock_test probe_clock_test.cpp LIBS fogcal_bench)

fogcal_e2e_test(fault_matrix_test)

fogcal_e2e_test(kill_resume_test)

# Internal headers are on no public include path: compiled with every include path a user of
# fogcal_bench and fogcal_calib gets (those of full_fit_test), `#include "NAME"` is not found.
foreach(header full_fit_model.hpp full_fit_ceres.hpp full_fit_diagnostics.hpp parallel_for.hpp toml_reader.hpp)
  set(probe ${CMAKE_CURRENT_BINARY_DIR}/include_${header}.cpp)
  file(WRITE ${probe} "#include \"${header}\"\n")
  add_test(NAME InternalHeader.${header}IsPrivate
           COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only
                   "-I$<JOIN:$<TARGET_PROPERTY:full_fit_test,INCLUDE_DIRECTORIES>,;-I>" ${probe}
           COMMAND_EXPAND_LISTS)
  set_tests_properties(InternalHeader.${header}IsPrivate PROPERTIES PASS_REGULAR_EXPRESSION "${header}: No such file")
endforeach()
# The control: with the same paths the public headers are found.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/include_public.cpp
     "#include \"fogcal/calib/full_fit.hpp\"\n#include \"fogcal/bench/bench_file.hpp\"\n")
add_test(NAME InternalHeader.PublicHeadersAreFound
         COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only
                 "-I$<JOIN:$<TARGET_PROPERTY:full_fit_test,INCLUDE_DIRECTORIES>,;-I>" ${CMAKE_CURRENT_BINARY_DIR}/include_public.cpp
         COMMAND_EXPAND_LISTS)

fogcal_test(allan_cli_test allan_cli_test.cpp)
target_link_libraries(allan_cli_test PRIVATE fogcal_model nlohmann_json::nlohmann_json)
target_compile_definitions(allan_cli_test PRIVATE FOGCAL_BINARY="$<TARGET_FILE:fogcal>")
add_dependencies(allan_cli_test fogcal)

# What leaves the bench, end to end (calibrate, export, upload, verify, report over loopback), and
# the certificate it writes rendered in headless Chromium (Debian chromium, scripts/setup): the
# rendering test needs the end-to-end test's certificate (a ctest fixture, run first).
set(FOGCAL_CERTIFICATE_DIR ${CMAKE_CURRENT_BINARY_DIR}/certificate)
add_executable(verify_e2e_test verify_e2e_test.cpp)
target_link_libraries(verify_e2e_test PRIVATE GTest::gtest_main fogcal_bench fogcal_in_process_bench nlohmann_json::nlohmann_json)
target_compile_definitions(verify_e2e_test PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FOGCAL_BINARY="$<TARGET_FILE:fogcal>"
                                                   FOGCAL_SIM_PATH="$<TARGET_FILE:fogcal-sim>"
                                                   FOGCAL_CERTIFICATE_DIR="${FOGCAL_CERTIFICATE_DIR}")
add_dependencies(verify_e2e_test fogcal fogcal-sim)
gtest_discover_tests(verify_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES FIXTURES_SETUP certificate TIMEOUT 180)

add_executable(report_render_test report_render_test.cpp)
target_link_libraries(report_render_test PRIVATE GTest::gtest_main ZLIB::ZLIB)
target_compile_definitions(report_render_test PRIVATE FOGCAL_CERTIFICATE_DIR="${FOGCAL_CERTIFICATE_DIR}")
gtest_discover_tests(report_render_test DISCOVERY_TIMEOUT 60 PROPERTIES FIXTURES_REQUIRED certificate TIMEOUT 60)
# Not a test: the Monte-Carlo behind docs/benchmarks.md §Verification (U against the truth).
add_executable(verification_monte_carlo verification_monte_carlo.cpp)
target_link_libraries(verification_monte_carlo PRIVATE fogcal_in_process_bench fogcal_bench)
target_compile_definitions(verification_monte_carlo PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(plan_design_test plan_design_test.cpp SOURCE_DIR LIBS fogcal_in_process_bench fogcal_bench)
fogcal_e2e_test(plan_e2e_test)
fogcal_test(temperature_fit_test temperature_fit_test.cpp SOURCE_DIR
            LIBS fogcal_in_process_bench fogcal_bench fogcal_probe_firmware)

# The fit over temperature over ≥ 100 seeds (docs/benchmarks.md §Fit over temperature); not a test.
add_executable(temperature_fit_seeds temperature_fit_seeds.cpp)
target_link_libraries(temperature_fit_seeds PRIVATE fogcal_in_process_bench fogcal_bench)
target_compile_definitions(temperature_fit_seeds PRIVATE FOGCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

fogcal_test(probe_type_test probe_type_test.cpp LIBS fogcal_bench)
