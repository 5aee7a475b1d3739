# ctest's install.consumer: installs the build in BUILD_DIR into a fresh prefix under WORK_DIR, then
# configures, builds and runs tests/install/ against it with the build's compiler and flags (the sanitizer
# build's consumer is instrumented too), then once more adding -march=native. Fails naming the stage that
# failed.
#   cmake -DBUILD_DIR=… -DSOURCE_DIR=… -DWORK_DIR=… -DCXX=… -DCXX_FLAGS=… -DBUILD_TYPE=… -P run.cmake
file(REMOVE_RECURSE "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")
function(stage name)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE out)
  message("${out}")
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "install.consumer: ${name} failed (${status})")
  endif()
endfunction()
stage("cmake --install" "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${prefix}")
# Nothing of the source tree may be needed: the consumer sees the prefix alone.
stage("configuring the consumer" "${CMAKE_COMMAND}" -S "${SOURCE_DIR}/tests/install" -B "${WORK_DIR}/build"
      "-DCMAKE_PREFIX_PATH=${prefix}" "-DCMAKE_CXX_COMPILER=${CXX}" "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}"
      "-DCMAKE_BUILD_TYPE=${BUILD_TYPE}")
stage("building the consumer" "${CMAKE_COMMAND}" --build "${WORK_DIR}/build")
stage("running the consumer" "${WORK_DIR}/build/consumer")
# Again with the host's vector extensions (AVX on most machines), which change Eigen's alignment and
# allocator: the package's Eigen settings keep the program's Eigen the library's (it crashed in ~Simulator).
stage("configuring the consumer with -march=native" "${CMAKE_COMMAND}" -S "${SOURCE_DIR}/tests/install"
      -B "${WORK_DIR}/build-native" "-DCMAKE_PREFIX_PATH=${prefix}" "-DCMAKE_CXX_COMPILER=${CXX}"
      "-DCMAKE_CXX_FLAGS=${CXX_FLAGS} -march=native" "-DCMAKE_BUILD_TYPE=${BUILD_TYPE}")
stage("building the consumer with -march=native" "${CMAKE_COMMAND}" --build "${WORK_DIR}/build-native")
stage("running the consumer built with -march=native" "${WORK_DIR}/build-native/consumer")
