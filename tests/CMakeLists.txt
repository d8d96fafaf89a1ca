# Tests mirror the source tree: tests/<folder> tests <folder>/.
add_subdirectory(src)
add_subdirectory(datasets)
add_subdirectory(models)
add_subdirectory(infer)
add_subdirectory(train)
add_subdirectory(cli)
add_subdirectory(policy)
add_subdirectory(sensor)
