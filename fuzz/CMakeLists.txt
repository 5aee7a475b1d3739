# libFuzzer targets (clang only). ./scripts/test builds them in build-asan, with the sanitized tests, using
#   -DCMAKE_CXX_COMPILER=clang++ -DKAPPA_BUILD_FUZZERS=ON
#   -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address,undefined ..."
# so that the library is instrumented for coverage, and links each target with -fsanitize=fuzzer (which
# supplies main). Run one with its seed corpus, e.g.
#   build-asan/fuzz/urdf_fuzzer -dict=fuzz/urdf.dict -max_total_time=60 build-asan/corpus/urdf fuzz/corpus/urdf
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "KAPPA_BUILD_FUZZERS needs clang's libFuzzer: configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

add_executable(urdf_fuzzer urdf_fuzzer.cc)
target_link_libraries(urdf_fuzzer PRIVATE kappa_simbody)

add_executable(scenario_fuzzer scenario_fuzzer.cc)
target_link_libraries(scenario_fuzzer PRIVATE kappa_diagrams)

foreach(fuzzer urdf_fuzzer scenario_fuzzer)
  target_compile_options(${fuzzer} PRIVATE -fsanitize=fuzzer)
  target_link_options(${fuzzer} PRIVATE -fsanitize=fuzzer)
endforeach()
