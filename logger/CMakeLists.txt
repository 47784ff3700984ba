# The event-log recorder: drop accounting, write queue, file writer (a library) and
# the node.
find_package(Threads REQUIRED)
add_library(pea_logger STATIC streams.c write_queue.c log_file.c logger.c)
target_include_directories(pea_logger PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_logger PUBLIC pea_node pea_lcmtypes lcm Threads::Threads)
pea_warnings(pea_logger)

add_executable(logger logger_main.c)
target_link_libraries(logger PRIVATE pea_logger)
# For the metadata's git revision (git describe at run time, read-only).
target_compile_definitions(logger PRIVATE PEA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
pea_warnings(logger)
