
plies_add_test(test_deep SOURCES test_deep.cpp DEPS plies::train_deep)
plies_add_test(test_sweep SOURCES test_sweep.cpp DEPS plies::sweep)
plies_add_test(test_cv SOURCES test_cv.cpp DEPS plies::train)
# The image baseline (ResNet-18 on synthetic 32 x 32 frames; tests/train/resnet_export_ref.py).
plies_add_test(test_image_trainer SOURCES test_image_trainer.cpp DEPS plies::train_deep)
plies_test_runs_cli(test_image_trainer)  # its SimCli case runs the binary
