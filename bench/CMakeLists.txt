add_subdirectory(gas)
