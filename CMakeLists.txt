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


add_subdirectory(src/bench/wire)
add_subdirectory(src/model)
add_subdirectory(src/calib)
add_subdirectory(sim/world)
add_subdirectory(sim/turntable)
add_subdirectory(src/bench)
add_subdirectory(src/cli)

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(benchmarks)
  add_subdirectory(tests)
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
