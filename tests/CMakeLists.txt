include(GoogleTest)
add_subdirectory(gas)
