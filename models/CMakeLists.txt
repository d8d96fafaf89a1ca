# models: train side of every classifier (models/classical.hpp is the factory).
plies_add_library(models
  SOURCES spec.cpp scaler.cpp classical.cpp knn.cpp svm.cpp logreg.cpp forest.cpp
  PUBLIC_DEPS plies::infer plies::core)
target_link_libraries(plies_models PRIVATE svm Eigen3::Eigen)  # libsvm (Debian libsvm-dev): models/svm.cpp; Eigen: models/logreg.cpp
# Deep models: spec parsing (no LibTorch) and the LibTorch module. Only
# deep_net.cpp includes LibTorch here.
plies_add_library(deep_net
  SOURCES deep_spec.cpp deep_net.cpp
  PUBLIC_DEPS plies::models plies::infer torch)
# torchvision's ResNet-18 (the image baseline) and the reader of PyTorch
# weight files (state dicts, TorchScript): LibTorch in resnet18.cpp only.
plies_add_library(resnet18
  SOURCES resnet18.cpp
  PUBLIC_DEPS plies::core torch)
