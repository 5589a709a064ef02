add_executable(slugflow slugflow.cpp)
target_link_libraries(slugflow PRIVATE slugflow_engine CLI11::CLI11)
