plies_add_test(test_sensor SOURCES test_packet_parser.cpp test_serial_link.cpp test_drift.cpp DEPS plies::sensor plies::plot)
