# Control laws, feedforward, MPC (Eigen behind a C API), references and metrics (a
# library), the controller node, and pea_metrics (indicators of a logged run).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# The MPC's Eigen part as its own object library, so the no-allocation test can build
# the same source with EIGEN_RUNTIME_NO_MALLOC (tests/controller).
add_library(pea_control STATIC pid.c reference.c metrics.c feedforward.c linear_model.c control_law.c mpc.cpp narx.c mpc_narx.c
  lstm_narx.cpp mpc_lstm.c)
target_include_directories(pea_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_control PUBLIC pea_hysteresis pea_util ${MATH_LIBRARY} PRIVATE Eigen3::Eigen)
pea_warnings(pea_control)

add_executable(controller controller_node.c controller_main.c)
target_link_libraries(controller PRIVATE pea_control pea_node)
pea_warnings(controller)

add_executable(pea_metrics metrics_main.c)
target_link_libraries(pea_metrics PRIVATE pea_control pea_util pea_lcmtypes lcm)
pea_warnings(pea_metrics)
