# common/ tests (cmocka, label unit): the INI reader, the node, its MACs.
pea_unit_test(test_ini SOURCES test_ini.c LIBS pea_plant)
pea_unit_test(test_node SOURCES test_node.c LIBS pea_node)
pea_unit_test(test_auth SOURCES test_auth.c LIBS pea_node)
pea_unit_test(test_senders SOURCES test_senders.c LIBS pea_node)
pea_unit_test(test_registry SOURCES test_registry.c LIBS pea_node)
# pea_node's direct receive against stock liblcm on a real udpm group (loopback,
# ttl=0; needs the multicast route, as the integration tests do): PEA_TEST_PORT_BASE + 210.
math(EXPR node_direct_port "${PEA_TEST_PORT_BASE} + 210")
pea_unit_test(test_node_direct SOURCES test_node_direct.c LIBS pea_node)
target_compile_definitions(test_node_direct PRIVATE
  PEA_TEST_URL="udpm://239.255.76.67:${node_direct_port}?ttl=0")

# Every section of a key table is one pea_ini knows the project reads (else the other
# nodes would refuse the files that hold it).
pea_expect_test(ini_project_sections_complete LABELS unit EXIT 0
  OUTPUT "sections in key tables, [0-9]+ listed, 0 missing"
  COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_ini_sections.py ${PROJECT_SOURCE_DIR})

# pea_linalg (Eigen behind C) against closed forms, rebuilt with EIGEN_RUNTIME_NO_MALLOC
# and assertions on (-UNDEBUG: Eigen checks the flag through eigen_assert).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
pea_unit_test(test_linalg SOURCES test_linalg.cpp ${PROJECT_SOURCE_DIR}/common/pea_linalg.cpp LIBS Eigen3::Eigen)
target_include_directories(test_linalg PRIVATE ${PROJECT_SOURCE_DIR}/common)
target_compile_definitions(test_linalg PRIVATE EIGEN_RUNTIME_NO_MALLOC)
target_compile_options(test_linalg PRIVATE -UNDEBUG)
