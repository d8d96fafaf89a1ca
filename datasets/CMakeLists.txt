plies_add_library(datasets
  SOURCES importers.cpp sequences.cpp simulator.cpp sim_physics.cpp
          frames.cpp   # camera frames: decode, encode, crop (OpenCV; PNGs on import: libpng)
          camera.cpp   # the simulated webcam (OpenCV)
  PUBLIC_DEPS plies::core
  PRIVATE_DEPS nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_imgcodecs PNG::PNG)
# The cloth table the simulator reads unless --cloths names another.
target_compile_definitions(plies_datasets PRIVATE PLIES_CLOTHS_JSON="${PROJECT_SOURCE_DIR}/datasets/cloths.json")
