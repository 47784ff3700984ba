# A downstream project: finds the installed pea-hil and publishes a sensor sample
# with the node plumbing over memq, decoding it back.
cmake_minimum_required(VERSION 3.25)
project(pea_consumer LANGUAGES C)
find_package(pea_hil 0.1 REQUIRED)
add_executable(consumer consumer.c)
target_link_libraries(consumer PRIVATE pea::node pea::lcmtypes)
