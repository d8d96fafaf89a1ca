# train: cross-validation runner, fit/evaluate of the classical models.
plies_add_library(train
  SOURCES cv.cpp baseline.cpp
  PUBLIC_DEPS plies::models plies::infer plies::core)
# Deep training and TorchScript export (the LibTorch translation units of
# train/), and the image baseline (image_trainer.cpp: ResNet-18 on camera
# frames; OpenCV for its augmentation). One library: both trainers share
# train/trainer_detail.hpp.
plies_add_library(train_deep
  SOURCES deep_trainer.cpp deep_eval.cpp fold.cpp torchscript_export.cpp image_trainer.cpp
  PUBLIC_DEPS plies::train plies::deep_net plies::resnet18 plies::datasets plies::core torch
  PRIVATE_DEPS opencv_core)
# Ablation sweeps: threads on one machine, MPI (OpenMPI) across machines.
# MPI headers stay in sweep_mpi.cpp.
find_package(MPI REQUIRED COMPONENTS CXX)
plies_add_library(sweep
  SOURCES sweep.cpp sweep_mpi.cpp
  PUBLIC_DEPS plies::train_deep plies::plot
  PRIVATE_DEPS MPI::MPI_CXX)
