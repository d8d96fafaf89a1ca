
plies_add_test(test_svm SOURCES test_svm.cpp DEPS plies::models svm)
plies_add_test(test_logreg SOURCES test_logreg.cpp DEPS plies::models)
plies_add_test(test_knn SOURCES test_knn.cpp test_knn_sklearn.cpp DEPS plies::models)
plies_add_test(test_forest SOURCES test_forest.cpp DEPS plies::models)
# ResNet-18 against Debian's python3-torchvision (tests/models/resnet_parity.py).
plies_add_test(test_resnet18 SOURCES test_resnet18.cpp DEPS plies::train_deep)
