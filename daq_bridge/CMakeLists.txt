# daq_bridge: the CAN protocol, the safety supervisor and the bridge logic (library
# pea_bridge, testable without sockets), SocketCAN I/O and the daq_bridge node. The
# emulated boards are board_emulator/.
add_library(pea_bridge STATIC can_protocol.c supervisor.c bridge.c node_config.c dbc_map.c canopen_master.c)
# A [dbc] section is resolved at start by dbc_map.py (cantools), a [canopen] one by
# canopen_setup.py (python-canopen), with the project's Python.
target_compile_definitions(pea_bridge PRIVATE PEA_DBC_MAP_PYTHON="${PEA_PYTHON}"
  PEA_DBC_MAP_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/dbc_map.py"
  PEA_CANOPEN_SETUP_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/canopen_setup.py")
target_include_directories(pea_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_bridge PUBLIC pea_util pea_lcmtypes ${MATH_LIBRARY})
pea_warnings(pea_bridge)

add_library(pea_can_socket STATIC can_socket.c)
target_include_directories(pea_can_socket PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
pea_warnings(pea_can_socket)

add_executable(daq_bridge bridge_main.c bridge_node.c)
target_link_libraries(daq_bridge PRIVATE pea_bridge pea_can_socket pea_node)
pea_warnings(daq_bridge)

