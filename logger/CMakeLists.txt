# The event-log recorder: drop accounting (a library) and the node.
add_library(pea_logger STATIC streams.c logger.c)
target_include_directories(pea_logger PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_logger PUBLIC pea_node pea_lcmtypes lcm)
pea_warnings(pea_logger)

add_executable(logger logger_main.c)
target_link_libraries(logger PRIVATE pea_logger)
pea_warnings(logger)
