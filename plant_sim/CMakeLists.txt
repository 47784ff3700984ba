# The actuator model (a library, reused by board emulation) and its LCM node. Its two
# integrators: plant_exact.c (the default; pea_linalg at create) and plant_cvode.c. The
# walking piezo stepper of seed 003 (stepper.h): stepper.c (its FAST integrator),
# stepper_cvode.c (the event-located reference), stepper_waveform.c.
add_library(pea_plant STATIC plant.c plant_config.c plant_model.c plant_exact.c plant_cvode.c
  stepper.c stepper_cvode.c stepper_waveform.c)
target_include_directories(pea_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pea_plant PUBLIC pea_hysteresis pea_util
  SUNDIALS::cvode_shared SUNDIALS::nvecserial_shared
  SUNDIALS::sunlinsoldense_shared SUNDIALS::sunmatrixdense_shared ${MATH_LIBRARY} PRIVATE pea_linalg)
pea_warnings(pea_plant)

# plant_fmu.c: [fmu] file, the actuator from a co-simulation FMU (fmi/fmu_import).
add_executable(plant_sim plant_node.c plant_fmu.c plant_main.c)
target_link_libraries(plant_sim PRIVATE pea_plant pea_node pea_fmu_import)
pea_warnings(plant_sim)
