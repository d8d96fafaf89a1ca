add_subdirectory(src)
add_subdirectory(datasets)
add_subdirectory(cli)
