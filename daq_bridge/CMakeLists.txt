# daq_bridge: the CAN protocol, the safety supervisor and the bridge logic (library
# pea_bridge, testable without sockets), SocketCAN I/O, the daq_bridge node, and
# board_emulator (the plant core as CAN boards, for vcan).
add_library(pea_bridge STATIC can_protocol.c supervisor.c bridge.c node_config.c)
target_include_directories(pea_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_bridge PUBLIC pea_util pea_lcmtypes ${MATH_LIBRARY})
pea_warnings(pea_bridge)

add_library(pea_can_socket STATIC can_socket.c)
target_include_directories(pea_can_socket PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
pea_warnings(pea_can_socket)

add_executable(daq_bridge bridge_main.c)
target_link_libraries(daq_bridge PRIVATE pea_bridge pea_can_socket pea_node)
pea_warnings(daq_bridge)

add_library(pea_emulator STATIC emulator.c)
target_include_directories(pea_emulator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_emulator PUBLIC pea_bridge pea_plant)
pea_warnings(pea_emulator)

add_executable(board_emulator emulator_main.c)
target_link_libraries(board_emulator PRIVATE pea_emulator pea_can_socket pea_node)
pea_warnings(board_emulator)
