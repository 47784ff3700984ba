# board_emulator: the plant core (plant_sim) as the amplifier and sensor boards on a
# CAN interface, speaking daq_bridge's protocol, for vcan tests and emulated HIL.
# It depends on daq_bridge's codec and INI; daq_bridge depends on nothing here.
# The CiA 401 device's object dictionary, generated from its EDS by python-canopen
# (canopen_od.py): the device serves exactly what the EDS tells a master.
set(canopen_eds ${PROJECT_SOURCE_DIR}/config/canopen/pea_cia401.eds)
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/canopen_od_table.c
  COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/canopen_od.py ${canopen_eds}
          ${CMAKE_CURRENT_BINARY_DIR}/canopen_od_table.c
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/canopen_od.py ${canopen_eds} VERBATIM)
add_library(pea_emulator STATIC emulator.c canopen.c canopen_emulator.c ${CMAKE_CURRENT_BINARY_DIR}/canopen_od_table.c)
target_include_directories(pea_emulator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_emulator PUBLIC pea_bridge pea_plant)
pea_warnings(pea_emulator)

add_executable(board_emulator emulator_main.c)
target_link_libraries(board_emulator PRIVATE pea_emulator pea_can_socket pea_node)
pea_warnings(board_emulator)
