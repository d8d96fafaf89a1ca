# sensor: the ReSkin board's serial stream (reader, emulator, recorder core).
# Depends on src only; infer/ never links it (a controller brings its own I/O).
plies_add_library(sensor
  SOURCES packet_parser.cpp serial_reader.cpp board_emulator.cpp recorder.cpp contact.cpp drift.cpp
  PUBLIC_DEPS plies::core)
