include(GoogleTest)

# kappa_add_test(<name> SOURCES <files...> LIBS <targets...> [COST <c>]): one GoogleTest binary whose tests
# ctest discovers one by one. COST makes ctest -j start its tests first (a clean build has no timings yet).
function(kappa_add_test name)
  cmake_parse_arguments(ARG "" "COST" "SOURCES;LIBS" ${ARGN})
  if(NOT ARG_COST)
    set(ARG_COST 0)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})  # tests/support/*.h
  target_compile_options(${name} PRIVATE ${KAPPA_TEST_COMPILE_OPTIONS})
  target_compile_definitions(${name} PRIVATE KAPPA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    KAPPA_URDF_DIR="${PROJECT_SOURCE_DIR}/models/urdf")
  # KAPPA_URDF_DIR (an installed kappa's URDFs, read by Scenario::ResolvedUrdf) emptied: the tests use this tree's.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 COST ${ARG_COST} ENVIRONMENT "KAPPA_URDF_DIR=")
endfunction()

kappa_add_test(framework_test
  SOURCES
    framework/atomic_file_test.cc
    framework/context_test.cc
    framework/diagram_test.cc
    framework/integrators_test.cc
    framework/linearization_test.cc
    framework/misuse_test.cc
    framework/output_reuse_test.cc
    framework/simulator_test.cc
  LIBS kappa_framework)

# Counts heap allocations by replacing the global operator new: a binary of its own.
kappa_add_test(framework_allocation_test SOURCES framework/allocation_test.cc LIBS kappa_systems)

kappa_add_test(systems_test
  SOURCES
    systems/primitives_test.cc
    systems/linear_system_test.cc
    systems/random_source_test.cc
    systems/saturation_test.cc
    systems/logger_monitor_test.cc
    systems/controllers_test.cc
    systems/closed_loop_test.cc
  LIBS kappa_systems)

kappa_add_test(models_test
  SOURCES
    models/two_link_arm_test.cc
    models/urdf_loader_test.cc
    models/simbody_manipulator_test.cc
    systems/simbody_plant_test.cc
  LIBS kappa_simbody kappa_diagrams console_bridge::console_bridge)

kappa_add_test(diagrams_test SOURCES diagrams/paper_loop_test.cc LIBS kappa_diagrams)

if(KAPPA_BUILD_EXAMPLES)
  kappa_add_test(examples_test SOURCES examples/paper_comparison_test.cc LIBS nlohmann_json::nlohmann_json fmt::fmt)
  target_compile_definitions(examples_test PRIVATE
    KAPPA_EXAMPLE_BINARY="$<TARGET_FILE:paper_comparison>")
  add_dependencies(examples_test paper_comparison)
endif()

# The catalogue of bad inputs: one ctest test per row (tests/catalogue/bad_inputs_test.cc).
kappa_add_test(catalogue_test SOURCES catalogue/bad_inputs_test.cc LIBS kappa_diagrams nlohmann_json::nlohmann_json)
if(KAPPA_BUILD_EXAMPLES)
  target_compile_definitions(catalogue_test PRIVATE KAPPA_EXAMPLE_BINARY="$<TARGET_FILE:paper_comparison>")
  add_dependencies(catalogue_test paper_comparison)
endif()

# An hour of simulated time: memory bounded by the logging period, not by the number of steps. The longest
# test by far (two minutes under the sanitizers): started first, it runs beside the rest instead of after.
kappa_add_test(long_run_test SOURCES catalogue/long_run_test.cc LIBS kappa_diagrams COST 1000)

# kappa as a dependency: `cmake --install` of this build into a fresh prefix, and a project of its own
# (tests/install/) that finds it with find_package(kappa), builds and runs the paper's loop against it.
if(KAPPA_INSTALL)
  add_test(NAME install.consumer
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_consumer -DCXX=${CMAKE_CXX_COMPILER}
                   "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}" -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install/run.cmake)
  set_tests_properties(install.consumer PROPERTIES TIMEOUT 600 COST 50)
endif()

# Strict warnings as errors on kappa's public headers as a user's code sees them: each header compiled on its
# own (it includes what it uses), and a user's block (headers/user_block.cc) instantiating the templates, then
# run. A project adding kappa with add_subdirectory sees the headers without -isystem, so their warnings
# are the project's.
option(KAPPA_HEADER_CHECKS "compile each public header alone, and a user's block, with strict warnings as errors" ON)
if(KAPPA_HEADER_CHECKS)
  set(KAPPA_STRICT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion -Wold-style-cast
      -Wnon-virtual-dtor -Woverloaded-virtual -Werror)
  file(GLOB kappa_public_headers RELATIVE ${PROJECT_SOURCE_DIR} CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/framework/*.h ${PROJECT_SOURCE_DIR}/models/*.h ${PROJECT_SOURCE_DIR}/systems/*.h
       ${PROJECT_SOURCE_DIR}/diagrams/*.h)
  list(FILTER kappa_public_headers EXCLUDE REGEX "_internal\\.h$")  # includes Simbody, not installed
  set(header_sources)
  foreach(header IN LISTS kappa_public_headers)
    string(REPLACE "/" "__" flat "${header}")
    set(source "${CMAKE_CURRENT_BINARY_DIR}/header_check/${flat}.cc")
    set(content "#include \"kappa/${header}\"\n")
    set(current "")
    if(EXISTS "${source}")
      file(READ "${source}" current)
    endif()
    if(NOT current STREQUAL content)  # rewritten only when it changes (file(CONFIGURE) needs CMake 3.18)
      file(WRITE "${source}" "${content}")
    endif()
    list(APPEND header_sources "${source}")
  endforeach()
  add_library(kappa_header_check OBJECT ${header_sources})
  target_link_libraries(kappa_header_check PRIVATE kappa_diagrams kappa_simbody)
  target_compile_options(kappa_header_check PRIVATE ${KAPPA_STRICT_WARNINGS})
  add_executable(user_block headers/user_block.cc)
  target_link_libraries(user_block PRIVATE kappa_systems)
  target_compile_options(user_block PRIVATE ${KAPPA_STRICT_WARNINGS})
  add_test(NAME headers.user_block COMMAND user_block)
endif()
