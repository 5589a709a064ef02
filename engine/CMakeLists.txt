include(${PROJECT_SOURCE_DIR}/cmake/EmbedScenes.cmake)
slugflow_embed_scenes(${CMAKE_CURRENT_BINARY_DIR}/generated/engine/builtin_scenes.hpp slug)

add_library(slugflow_engine STATIC
  analysis.cpp
  checkpoint.cpp
  contact_model.cpp
  coupling/coupled.cpp
  coupling/interpolation.cpp
  coupling/porosity.cpp
  dem.cpp
  insertion.cpp
  memory.cpp
  near_list.cpp
  neighbor.cpp
  output.cpp
  particles.cpp
  run.cpp
  scene.cpp
  slug_diagnostics.cpp
  trace.cpp
)
target_include_directories(slugflow_engine PUBLIC ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(slugflow_engine PUBLIC slugflow_kernels slugflow_gas TBB::tbb tomlplusplus::tomlplusplus fmt::fmt Eigen3::Eigen
                      nlohmann_json::nlohmann_json)
add_subdirectory(gas)
