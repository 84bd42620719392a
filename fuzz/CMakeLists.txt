# Fuzz targets (docs/reliability.md §Fuzzing and sanitizers). One line per target:
#   fogcal_fuzz_target(NAME LIBRARIES...)  builds NAME_fuzz from NAME_fuzz.cpp;
# its seed and regression corpus is fuzz/corpus/NAME/, its dictionary fuzz/dict/NAME.dict (if any).
#
# With -DFOGCAL_FUZZ=ON (clang; scripts/test's build-fuzz/, scripts/fuzz-long) each is a libFuzzer
# program. Otherwise each is linked with replay_main.cpp and ctest runs it once over its corpus,
# so every build checks the properties on the seeds and on every input a fuzzer ever found.
set(FOGCAL_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
add_custom_target(fuzz)

function(fogcal_fuzz_target name)
  set(exe ${name}_fuzz)
  add_executable(${exe} ${name}_fuzz.cpp)
  target_link_libraries(${exe} PRIVATE ${ARGN})
  set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  if(FOGCAL_FUZZ)
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    target_sources(${exe} PRIVATE replay_main.cpp)
    add_test(NAME fuzz_corpus_${name} COMMAND ${exe} ${FOGCAL_FUZZ_CORPUS}/${name})
  endif()
  add_dependencies(fuzz ${exe})
  set_property(GLOBAL APPEND PROPERTY FOGCAL_FUZZ_NAMES ${name})
endfunction()

fogcal_fuzz_target(probe_stream fogcal_wire)
fogcal_fuzz_target(probe_packets fogcal_wire)
fogcal_fuzz_target(stand_registers fogcal_wire)
fogcal_fuzz_target(plan_file fogcal_files)
fogcal_fuzz_target(bench_file fogcal_files)
fogcal_fuzz_target(points_csv fogcal_files)
fogcal_fuzz_target(allan_input fogcal_files)
fogcal_fuzz_target(truth_file fogcal_files nlohmann_json::nlohmann_json)
fogcal_fuzz_target(coefficient_image fogcal_wire)
fogcal_fuzz_target(coefficient_file fogcal_files nlohmann_json::nlohmann_json)
# The run store's `columns` chunk codec is internal to fogcal_bench: compiled in alone (zlib and the
# wire's frame type), not with the whole bench library.
fogcal_fuzz_target(frame_columns fogcal_wire ZLIB::ZLIB)
target_sources(frame_columns_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/src/bench/frame_columns.cpp)
target_include_directories(frame_columns_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/src/bench)

# The list the scripts run (scripts/test, scripts/fuzz-long): one name per line.
get_property(names GLOBAL PROPERTY FOGCAL_FUZZ_NAMES)
list(JOIN names "\n" names)
file(WRITE ${PROJECT_BINARY_DIR}/fuzz/targets.txt "${names}\n")
