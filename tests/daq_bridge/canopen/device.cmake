# board_emulator's CiA 401 device: its EDS as a peer CANopen stack reads it.
set(device_here ${CMAKE_CURRENT_SOURCE_DIR})
set(canopen_eds ${PROJECT_SOURCE_DIR}/config/canopen/pea_cia401.eds)

# The EDS loads in python-canopen with every object of the contract, typed as CiA 301/401 say.
pea_expect_test(canopen_device_eds LABELS "canopen;unit" EXIT 0
  OUTPUT "EDS ok: 22 objects of the contract"
  COMMAND ${PEA_PYTHON} ${device_here}/device_eds.py ${canopen_eds})
