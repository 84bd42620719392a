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
option(FOGCAL_WERROR "Treat compiler warnings as errors (the CI's checking build, build-asan/)" OFF)
if(FOGCAL_WERROR)
  add_compile_options(-Werror)
endif()

# Sanitizers for every target, e.g. -DFOGCAL_SANITIZE=address,undefined (scripts/test's
# build-asan/, docs/reliability.md). Any report aborts the process, so it fails its test.
set(FOGCAL_SANITIZE "" CACHE STRING "Comma-separated -fsanitize= list for every target (empty: none)")
if(FOGCAL_SANITIZE)
  add_compile_options(-fsanitize=${FOGCAL_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${FOGCAL_SANITIZE} -fno-sanitize-recover=all)
  if(FOGCAL_SANITIZE MATCHES "address")
    # Eigen chooses its heap allocator per translation unit: plain malloc/free where it knows malloc
    # returns 16-byte-aligned blocks (glibc, LP64), else a "handmade" one (malloc more, offset the
    # pointer, keep the offset in the byte before the block), and it takes the handmade one
    # whenever __SANITIZE_ADDRESS__ is defined. libceres.a is not built with ASan, so its copies of
    # Eigen's templates use malloc while ours would use the handmade allocator. Both instantiate
    # some templates, JacobiSVD<MatrixXd> among them (our full fit; Ceres' BDCSVD in the DENSE_SVD
    # covariance runs it on blocks), and the linker keeps one copy of each for the whole program:
    # Ceres' BDCSVD then frees with free() what our JacobiSVD allocated by hand (ASan: "attempting
    # free on address which was not malloc()-ed" in BDCSVD::divide, 16 tests). That is an ODR
    # violation; defining EIGEN_MALLOC_ALREADY_ALIGNED=1 for our code removes it (every copy is
    # the malloc one again, as in the normal build), it does not hide it. And it is true: ASan's
    # malloc, like glibc's, returns 16-byte-aligned blocks on x86-64 (GCC's and clang's), which is
    # all Eigen needs without -march flags (EIGEN_DEFAULT_ALIGN_BYTES == 16). The sanitizer build
    # keeps assertions on, so Eigen's aligned_malloc asserts that alignment on every allocation.
    add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  endif()
endif()

# The fuzz targets as libFuzzer programs (clang only; fuzz/CMakeLists.txt). All code is built with
# coverage instrumentation so the fuzzer sees the paths taken inside the libraries it calls.
option(FOGCAL_FUZZ "Build the fuzz targets in fuzz/ as libFuzzer programs (needs clang)" OFF)
if(FOGCAL_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FOGCAL_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

include(GNUInstallDirs)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(ZLIB REQUIRED)
find_package(OpenSSL REQUIRED)  # libcrypto for SHA-256 (OpenSSL::Crypto)

# The tests and benchmarks (GoogleTest, Google Benchmark, the Python peers in .venv) are not
# needed to build the product: BUILD_TESTING=OFF builds fogcal and fogcal-sim alone. The default
# is ON where GoogleTest is installed.
find_package(GTest QUIET)
option(BUILD_TESTING "Build the tests and benchmarks" ${GTest_FOUND})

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

option(FOGCAL_BENCHMARKS "Build the Google Benchmark programs (benchmarks/)" ON)

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  enable_testing()
  if(FOGCAL_BENCHMARKS)
    add_subdirectory(benchmarks)
  endif()
  add_subdirectory(tests)
  add_subdirectory(fuzz)
endif()

# ---- Install (GNUInstallDirs) and the Debian package (CPack) ----
# fogcal and fogcal-sim go to bin (their own CMakeLists.txt); the bench and plan files to
# share/fogcal, the documents (docs/ is the contract for third parties) to share/doc/fogcal.
install(DIRECTORY benches plans DESTINATION "${CMAKE_INSTALL_DATADIR}/fogcal")
install(DIRECTORY docs/ DESTINATION "${CMAKE_INSTALL_DOCDIR}")
install(FILES README.md DESTINATION "${CMAKE_INSTALL_DOCDIR}")

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME fogcal)
set(CPACK_PACKAGE_VENDOR "fogcal")
set(CPACK_PACKAGE_CONTACT "fogcal maintainers <fogcal@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "Calibration bench for fibre-optic-gyro inclinometer probes, with a simulated stand and probe")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)           # fogcal_VERSION_ARCH.deb
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)           # Depends from dpkg-shlibdeps on the binaries
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "https://localhost/fogcal")
set(CPACK_STRIP_FILES ON)
include(CPack)
