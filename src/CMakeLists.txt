plies_add_library(core
  SOURCES atomic_file.cpp csv.cpp dataset.cpp hdf5_store.cpp progress.cpp metrics.cpp splits.cpp
  PUBLIC_DEPS Threads::Threads
  PRIVATE_DEPS HDF5::HDF5)
plies_add_library(plot SOURCES plot.cpp PUBLIC_DEPS plies::core PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs)
