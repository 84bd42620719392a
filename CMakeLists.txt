cmake_minimum_required(VERSION 3.20)
project(fogcal VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Warnings on and clean. No -march=native: Eigen's alignment must match Ceres' build.
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(GTest REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(ZLIB REQUIRED)
find_package(OpenSSL REQUIRED)  # libcrypto for SHA-256 (OpenSSL::Crypto)

add_compile_definitions(FOGCAL_VERSION="${PROJECT_VERSION}")
# The git commit, captured at configure time into one generated source (cmake/git_commit.cmake);
# "unknown" outside a git checkout.
include(cmake/git_commit.cmake)

# The include paths of a library whose internal headers sit beside its sources (src/calib's
# full_fit_model.hpp, src/bench's toml_reader.hpp): its users see only its fogcal/ folder (a
# build-tree root holding a link to it), the library itself also the headers beside its sources.
function(fogcal_include_dirs target)
  set(root ${CMAKE_CURRENT_BINARY_DIR}/include)
  file(MAKE_DIRECTORY ${root})
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/fogcal ${root}/fogcal SYMBOLIC)
  target_include_directories(${target} PUBLIC ${root} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endfunction()

add_subdirectory(src/bench/wire)
add_subdirectory(src/model)
add_subdirectory(src/calib)
add_subdirectory(sim/world)
add_subdirectory(sim/turntable)
add_subdirectory(src/bench)
add_subdirectory(src/cli)
add_subdirectory(benchmarks)

enable_testing()
add_subdirectory(tests)
