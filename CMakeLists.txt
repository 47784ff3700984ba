cmake_minimum_required(VERSION 3.25)
project(pea_hil VERSION 0.1.0 DESCRIPTION "Distributed HIL stack for piezoelectric actuators"
        LANGUAGES C CXX)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
add_compile_definitions(_GNU_SOURCE)

option(PEA_WERROR "Treat compiler warnings as errors (CI)" OFF)
option(PEA_FUZZ "Build the libFuzzer targets (clang) with ASan and UBSan" OFF)
if(PEA_FUZZ)
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()
set(PEA_PYTHON "python3" CACHE FILEPATH "Python of the project venv (has the lcm module)")

# The warning set of docs/style.md, applied to the project's own targets only.
function(pea_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Wfloat-equal -Wshadow
    $<$<BOOL:${PEA_WERROR}>:-Werror>)
endfunction()

find_package(lcm 1.5 REQUIRED)
find_package(SUNDIALS 6 REQUIRED COMPONENTS cvode nvecserial sunlinsoldense sunmatrixdense)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
find_library(MATH_LIBRARY m REQUIRED)

include(GNUInstallDirs)
# Installed binaries keep finding liblcm where it is (the project venv, which CMake's
# link-path rpath would skip, being inside the source tree).
get_target_property(lcm_library lcm IMPORTED_LOCATION_RELEASE)
get_filename_component(lcm_library_dir "${lcm_library}" DIRECTORY)
set(CMAKE_INSTALL_RPATH "${lcm_library_dir}")
enable_testing()

add_subdirectory(lcmtypes)
add_subdirectory(common)
add_subdirectory(hysteresis)
add_subdirectory(plant_sim)
add_subdirectory(fmi)
add_subdirectory(controller)
add_subdirectory(logger)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/daq_bridge/CMakeLists.txt)
  add_subdirectory(daq_bridge)
  add_subdirectory(board_emulator)
endif()
add_subdirectory(tests)
add_subdirectory(bench)

# cmake --install: the node binaries, the message library and node plumbing for
# downstream projects (find_package(pea_hil) -> pea::lcmtypes, pea::node), the
# types jar and Python package, the presets and the DBC.
install(TARGETS plant_sim controller logger pea_metrics RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set_target_properties(pea_lcmtypes PROPERTIES EXPORT_NAME lcmtypes)
set_target_properties(pea_node PROPERTIES EXPORT_NAME node)
set_target_properties(pea_util PROPERTIES EXPORT_NAME util)
install(TARGETS pea_lcmtypes pea_node pea_util EXPORT pea_hil_targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(EXPORT pea_hil_targets NAMESPACE pea:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pea_hil)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/pea_hilConfig.cmake.in
  ${PROJECT_BINARY_DIR}/pea_hilConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pea_hil)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/pea_hilConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/pea_hilConfig.cmake ${PROJECT_BINARY_DIR}/pea_hilConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pea_hil)
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pea_hil/config)
