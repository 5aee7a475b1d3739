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
# Every page the installed headers cite (docs/paper.md, …) is installed with them.
file(GLOB_RECURSE headers "${prefix}/include/kappa/*.h")
set(cited)
foreach(header IN LISTS headers)
  file(STRINGS "${header}" lines REGEX "docs/[a-z_]+\\.md")
  string(REGEX MATCHALL "docs/[a-z_]+\\.md" pages "${lines}")
  list(APPEND cited ${pages})
endforeach()
list(REMOVE_DUPLICATES cited)
if(NOT cited)
  message(FATAL_ERROR "install.consumer: no installed header cites a docs/ page (the check reads nothing)")
endif()
foreach(page IN LISTS cited)
  string(REPLACE "docs/" "" name "${page}")
  if(NOT EXISTS "${prefix}/share/doc/kappa/${name}")
    message(FATAL_ERROR "install.consumer: the installed headers cite ${page}, not installed as share/doc/kappa/${name}")
  endif()
endforeach()
message("install.consumer: the pages cited by the installed headers are installed: ${cited}")
# Nothing of the source tree may be needed: the consumer sees the prefix alone. It is built twice: with the
# build's flags, then adding the host's vector extensions (AVX on most machines), which change Eigen's
# alignment and allocator: the package's Eigen settings keep the program's Eigen the library's (it crashed in
# ~Simulator).
function(consumer folder flags what)
  stage("configuring the consumer${what}" "${CMAKE_COMMAND}" -S "${SOURCE_DIR}/tests/install" -B "${WORK_DIR}/${folder}"
        "-DCMAKE_PREFIX_PATH=${prefix}" "-DCMAKE_CXX_COMPILER=${CXX}" "-DCMAKE_CXX_FLAGS=${flags}"
        "-DCMAKE_BUILD_TYPE=${BUILD_TYPE}")
  stage("building the consumer${what}" "${CMAKE_COMMAND}" --build "${WORK_DIR}/${folder}")
  stage("running the consumer${what}" "${WORK_DIR}/${folder}/consumer")
endfunction()
consumer(build "${CXX_FLAGS}" "")
consumer(build-native "${CXX_FLAGS} -march=native" " built with -march=native")
