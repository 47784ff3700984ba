# pea_util: strict number parsing and table-driven INI loading (no LCM, no INI library:
# inih cut lines at 200 characters, too short for identified model lists); pea_wait,
# the hybrid sleep-then-spin pacing on absolute deadlines.
add_library(pea_util STATIC pea_parse.c pea_ini.c pea_wait.c)
target_include_directories(pea_util PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/pea>)
target_link_libraries(pea_util PUBLIC ${MATH_LIBRARY})
pea_warnings(pea_util)

# pea_linalg: Eigen's matrix exponential and LU solve behind a C API, for create-time
# set-up (the plant's exact discretisation).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_library(pea_linalg STATIC pea_linalg.cpp)
target_include_directories(pea_linalg PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(pea_linalg PRIVATE Eigen3::Eigen)
pea_warnings(pea_linalg)

# pea_node: what every process shares: clock, channel names, allocation-free
# publishing with seq/source_id, heartbeats, events, peer discovery, common options,
# authenticated messages (pea_auth: libsodium keyed BLAKE2b; pea_guard + pea_senders: the
# receivers' one check, run binding and second-sender detection). libsodium is linked by
# its path, so find_package(pea_hil) consumers need no extra find step.
find_path(SODIUM_INCLUDE_DIR sodium.h REQUIRED)
find_library(SODIUM_LIBRARY sodium REQUIRED)
# The transport behind pea_node (pea_transport.h): LCM's udpm protocol on the node's own
# sockets (with fragment reassembly and the kernel channel filter), or liblcm.
add_library(pea_node STATIC pea_node.c pea_transport.c pea_transport_udpm.c pea_transport_lcm.c
  pea_udpm_reassembly.c pea_udpm_filter.c pea_cli.c pea_auth.c pea_guard.c pea_senders.c pea_registry.c)
target_include_directories(pea_node PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/pea>)
target_include_directories(pea_node SYSTEM PRIVATE ${SODIUM_INCLUDE_DIR})
target_link_libraries(pea_node PUBLIC pea_util pea_lcmtypes lcm ${SODIUM_LIBRARY})
pea_warnings(pea_node)

install(FILES pea_node.h pea_registry.h pea_auth.h pea_guard.h pea_senders.h pea_cli.h pea_parse.h pea_ini.h pea_wait.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/pea)
