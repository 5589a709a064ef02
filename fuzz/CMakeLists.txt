# libFuzzer target over the scene parser (-DSLUGFLOW_FUZZ=ON, clang only).
# The parser and what it needs (scene.cpp, contact_model.cpp) are compiled here
# with clang and the fuzzer's instrumentation rather than linked from the GCC
# engine library, and toml++ is compiled header-only (Debian ships it as a
# shared library, which would be neither instrumented nor seen by ASan).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SLUGFLOW_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++ "
                      "(Debian 12: apt-get install -y clang)")
endif()

set(fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
               -fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/ubsan_ignore.txt)
add_executable(fuzz_scene fuzz_scene.cpp ${PROJECT_SOURCE_DIR}/engine/scene.cpp
                          ${PROJECT_SOURCE_DIR}/engine/contact_model.cpp)
target_include_directories(fuzz_scene PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/engine/generated)
get_target_property(toml_inc tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
if(toml_inc)
  target_include_directories(fuzz_scene PRIVATE ${toml_inc})
endif()
target_compile_definitions(fuzz_scene PRIVATE TOML_HEADER_ONLY=1)
target_compile_options(fuzz_scene PRIVATE -g -O1 ${fuzz_flags})
target_link_options(fuzz_scene PRIVATE ${fuzz_flags})
target_link_libraries(fuzz_scene PRIVATE fmt::fmt)

# Seed corpus: the scenes shipped in scenes/, copied next to the binary at build
# time (libFuzzer adds what it finds to the first corpus directory).
file(GLOB fuzz_seeds CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scenes/*.toml ${CMAKE_CURRENT_SOURCE_DIR}/seeds/*)
add_custom_command(TARGET fuzz_scene POST_BUILD
                   COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/corpus
                   COMMAND ${CMAKE_COMMAND} -E copy ${fuzz_seeds} ${CMAKE_CURRENT_BINARY_DIR}/corpus/)
