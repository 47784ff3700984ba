# Hysteresis models shared by plant_sim and controller (MODELS.md).
add_library(pea_hysteresis STATIC bouc_wen.c)
target_include_directories(pea_hysteresis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_hysteresis PUBLIC ${MATH_LIBRARY})
set_target_properties(pea_hysteresis PROPERTIES POSITION_INDEPENDENT_CODE ON)
pea_warnings(pea_hysteresis)
