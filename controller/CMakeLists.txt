# Control laws, references and metrics (a library), the controller node, and
# pea_metrics (indicators of a logged run).
add_library(pea_control STATIC pid.c reference.c metrics.c)
target_include_directories(pea_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_control PUBLIC pea_hysteresis ${MATH_LIBRARY})
pea_warnings(pea_control)

add_executable(controller controller_node.c controller_main.c)
target_link_libraries(controller PRIVATE pea_control pea_node)
pea_warnings(controller)

add_executable(pea_metrics metrics_main.c)
target_link_libraries(pea_metrics PRIVATE pea_control pea_util pea_lcmtypes lcm)
pea_warnings(pea_metrics)
