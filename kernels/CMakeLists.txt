# Header-only: stateless physics arithmetic over SoA spans (STYLE §1-2).
add_library(slugflow_kernels INTERFACE)
target_include_directories(slugflow_kernels INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(slugflow_kernels INTERFACE xsimd slugflow_options)
