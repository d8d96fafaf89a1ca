# reproduce: `plies reproduce`'s pipeline (README.md): every step from the
# simulated data to DIR/report.md, the report's tables, plots and verdicts,
# and the ResNet-18 behind policy/'s FrameClassifier (image_classifier.hpp).
plies_add_library(reproduce
  SOURCES pipeline.cpp report.cpp sweeps.cpp image_classifier.cpp
  PUBLIC_DEPS plies::policy plies::train_deep plies::plot plies::core nlohmann_json::nlohmann_json
  PRIVATE_DEPS plies::sweep plies::train plies::datasets Threads::Threads)
