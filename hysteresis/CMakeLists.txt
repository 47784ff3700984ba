# Hysteresis models shared by plant_sim and controller (docs/models.md): Bouc-Wen and its
# inverse feedforward, PI / MPI and their inverses, the M(p) form, identification; and
# csv_columns.c, the CSV reader of pea_identify and of the stepper's waveform tables.
find_package(NLopt REQUIRED)

add_library(pea_hysteresis STATIC
  bouc_wen.c bouc_wen_inverse.c prandtl_ishlinskii.c memory_pi.c identify.c csv_columns.c)
target_include_directories(pea_hysteresis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_hysteresis PUBLIC ${MATH_LIBRARY} PRIVATE NLopt::nlopt pea_util)
set_target_properties(pea_hysteresis PROPERTIES POSITION_INDEPENDENT_CODE ON)
pea_warnings(pea_hysteresis)

# pea_identify: (u, y) CSV -> parameters INI + fit report.
add_executable(pea_identify identify_main.c)
target_link_libraries(pea_identify PRIVATE pea_hysteresis pea_util)
pea_warnings(pea_identify)
