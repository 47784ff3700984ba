# CANopen CiA 401 (issue 19, label canopen on every test): the device side
# (board_emulator/canopen*, device_*) and the master side (daq_bridge/canopen*), each
# in its own file here so the two grow without touching each other.
include(${CMAKE_CURRENT_SOURCE_DIR}/device.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/master.cmake)
