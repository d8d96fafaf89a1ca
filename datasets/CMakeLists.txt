plies_add_library(datasets
  SOURCES importers.cpp
  PUBLIC_DEPS plies::core)
