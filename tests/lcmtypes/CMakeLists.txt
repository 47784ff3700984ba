# lcmtypes/ tests (cmocka, label unit): the guard in front of lcm-gen's decoders.
pea_unit_test(test_wire SOURCES test_wire.c LIBS pea_lcmtypes)
