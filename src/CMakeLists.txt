plies_add_library(core
  SOURCES atomic_file.cpp csv.cpp dataset.cpp hdf5_store.cpp progress.cpp
  PUBLIC_DEPS Threads::Threads
  PRIVATE_DEPS HDF5::HDF5)
