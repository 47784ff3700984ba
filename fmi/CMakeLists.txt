# The plant as an FMI 2.0 co-simulation FMU (./hil fmu; tools/fmu.py packs it): the
# binary pea_plant (plant_t behind the fmi2 functions) and pea_fmu_describe, which
# writes the model description and start configuration for one actuator file. The
# FMI headers are fmpy's (the venv's, tools/setup.sh).
execute_process(COMMAND ${PEA_PYTHON} -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
  OUTPUT_VARIABLE FMI_HEADER_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE fmpy_rc)
if(NOT fmpy_rc EQUAL 0 OR NOT EXISTS "${FMI_HEADER_DIR}/fmi2Functions.h")
  message(FATAL_ERROR "fmi/: no FMI 2.0 headers from fmpy in ${PEA_PYTHON}'s environment (tools/setup.sh installs fmpy)")
endif()

add_library(pea_fmu_variables STATIC fmu_variables.c)
target_include_directories(pea_fmu_variables PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_fmu_variables PUBLIC pea_plant)
pea_warnings(pea_fmu_variables)

# The FMU's binary is a shared library: the static libraries inside it need PIC, and
# their symbols stay inside it (only fmi2* are exported), so a host that links the same
# libraries (plant_sim importing it) keeps its own.
set_target_properties(pea_plant pea_hysteresis pea_util pea_linalg pea_fmu_variables
  PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_library(pea_plant_fmu MODULE pea_plant_fmu.c)
target_include_directories(pea_plant_fmu PRIVATE ${FMI_HEADER_DIR})
target_link_libraries(pea_plant_fmu PRIVATE pea_fmu_variables pea_plant)
target_link_options(pea_plant_fmu PRIVATE -Wl,--exclude-libs,ALL -Wl,--no-undefined)
set_target_properties(pea_plant_fmu PROPERTIES PREFIX "" OUTPUT_NAME pea_plant)
pea_warnings(pea_plant_fmu)

add_executable(pea_fmu_describe fmu_describe.c)
target_link_libraries(pea_fmu_describe PRIVATE pea_fmu_variables)
pea_warnings(pea_fmu_describe)

# Import: any FMI 2.0 co-simulation FMU stepped through libzip, expat and dlopen.
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
pkg_check_modules(EXPAT REQUIRED IMPORTED_TARGET expat)
add_library(pea_fmu_import STATIC fmu_import.c)
target_include_directories(pea_fmu_import PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${FMI_HEADER_DIR})
target_link_libraries(pea_fmu_import PRIVATE PkgConfig::LIBZIP PkgConfig::EXPAT ${CMAKE_DL_LIBS})
pea_warnings(pea_fmu_import)
