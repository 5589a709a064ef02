# Every dependency comes from a Debian package; a missing one stops the
# configure step with the name of the package that provides it.
function(slugflow_require pkg debian_pkg)
  find_package(${pkg} ${ARGN} QUIET)
  if(NOT ${pkg}_FOUND)
    message(FATAL_ERROR
      "slugflow needs ${pkg}, which was not found.\n"
      "Install it with:  apt-get install -y ${debian_pkg}")
  endif()
endfunction()

slugflow_require(Eigen3 libeigen3-dev NO_MODULE)
slugflow_require(xsimd libxsimd-dev)
slugflow_require(TBB libtbb-dev)
slugflow_require(tomlplusplus libtomlplusplus-dev)
slugflow_require(CLI11 libcli11-dev)
slugflow_require(fmt libfmt-dev)
slugflow_require(nlohmann_json nlohmann-json3-dev)
if(SLUGFLOW_BUILD_TESTS)
  slugflow_require(GTest libgtest-dev)
endif()
if(SLUGFLOW_BUILD_BENCH)
  slugflow_require(benchmark libbenchmark-dev)
endif()

# Debian's xsimd 8 exports a link to "xtl" without defining that target; xsimd
# needs xtl only for its optional xtl::xcomplex support, which slugflow does not use.
if(TARGET xsimd)
  set_target_properties(xsimd PROPERTIES INTERFACE_LINK_LIBRARIES "")
endif()
