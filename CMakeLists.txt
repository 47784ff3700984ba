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
set(PEA_PYTHON "python3" CACHE FILEPATH "Python of the project venv (has the lcm module)")

# The warning set of STYLE.md, applied to the project's own targets only.
function(pea_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Wfloat-equal -Wshadow
    $<$<BOOL:${PEA_WERROR}>:-Werror>)
endfunction()

find_package(lcm 1.5 REQUIRED)
find_package(SUNDIALS 6 REQUIRED COMPONENTS cvode nvecserial sunlinsoldense sunmatrixdense)
find_package(PkgConfig REQUIRED)
pkg_check_modules(INIH REQUIRED IMPORTED_TARGET inih)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
find_library(MATH_LIBRARY m REQUIRED)

enable_testing()

add_subdirectory(lcmtypes)
add_subdirectory(common)
add_subdirectory(hysteresis)
add_subdirectory(plant_sim)
add_subdirectory(controller)
add_subdirectory(logger)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/daq_bridge/CMakeLists.txt)
  add_subdirectory(daq_bridge)
endif()
add_subdirectory(tests)
add_subdirectory(bench)
