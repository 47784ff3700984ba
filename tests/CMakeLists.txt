add_subdirectory(unit)
add_subdirectory(integration)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/vcan/CMakeLists.txt)
  add_subdirectory(vcan)
endif()

# Each component's own tests (unit and integration), in tests/<component>/.
foreach(component plant controller logger daq_bridge distributed spy)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${component}/CMakeLists.txt)
    add_subdirectory(${component})
  endif()
endforeach()
