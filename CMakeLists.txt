cmake_minimum_required(VERSION 3.16)
project(kappa VERSION 0.1.0 LANGUAGES CXX)

# Built on its own, kappa builds everything; added to another project (add_subdirectory, FetchContent), only
# the libraries, unless that project asks for more, and it leaves that project's settings alone.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(KAPPA_TOP_LEVEL ON)
else()
  set(KAPPA_TOP_LEVEL OFF)
endif()
option(KAPPA_BUILD_TESTS "Build the GoogleTest suites" ${KAPPA_TOP_LEVEL})
option(KAPPA_BUILD_BENCH "Build the benchmarks" ${KAPPA_TOP_LEVEL})
option(KAPPA_BUILD_EXAMPLES "Build the examples" ${KAPPA_TOP_LEVEL})
option(KAPPA_INSTALL "Add kappa's install rules (libraries, headers, URDFs, the CMake package)" ${KAPPA_TOP_LEVEL})

# Simbody 3.7's headers do not compile as C++20 with GCC 12 (docs/simbody.md). (These are
# this folder's settings: a project that adds kappa keeps its own.)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(KAPPA_TOP_LEVEL)
  if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
  endif()
  set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
endif()
option(KAPPA_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)
# Extra compile options for the test sources alone (not the library, examples or fuzzers they exercise).
# ./scripts/test's sanitizer build passes -O0: clang's optimizer takes half the time of a sanitized build of
# the Eigen-heavy test files, while the simulations the tests run stay in the optimized library.
set(KAPPA_TEST_COMPILE_OPTIONS "" CACHE STRING "Extra compile options for the test sources (a ;-list)")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(Simbody REQUIRED)
find_package(urdfdom REQUIRED)
find_package(nlohmann_json REQUIRED)
if(KAPPA_BUILD_EXAMPLES OR KAPPA_BUILD_BENCH)
  find_package(CLI11 REQUIRED)  # their command lines
endif()
find_package(utf8cpp REQUIRED)
# Boost.Math (header-only): Brent's method for the design check's Assumption 1 maxima.
find_package(Boost 1.74 REQUIRED)

include(GNUInstallDirs)

add_compile_options(-Wall -Wextra -Wpedantic)
if(KAPPA_BUILD_TESTS)
  enable_testing()
endif()

# kappa_framework: ports, systems, contexts, diagrams, simulator, integrators, events.
add_library(kappa_framework
  framework/atomic_file.cc
  framework/value.cc
  framework/system.cc
  framework/leaf_system.cc
  framework/context.cc
  framework/diagram.cc
  framework/diagram_builder.cc
  framework/linearization.cc
  framework/integrators.cc
  framework/simulator.cc
)
# Headers are included as "kappa/framework/simulator.h", "kappa/systems/saturation.h", …, in this tree and
# installed, so that a project's own framework/, models/, systems/ or diagrams/ folder cannot stand in for
# kappa's. In the tree, build/include/kappa/<folder> links to each source folder.
file(MAKE_DIRECTORY "${PROJECT_BINARY_DIR}/include/kappa")
foreach(folder framework models systems diagrams)
  file(CREATE_LINK "${PROJECT_SOURCE_DIR}/${folder}" "${PROJECT_BINARY_DIR}/include/kappa/${folder}" SYMBOLIC)
endforeach()
target_include_directories(kappa_framework PUBLIC $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
                                                  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kappa_framework PUBLIC Eigen3::Eigen fmt::fmt)
target_compile_features(kappa_framework PUBLIC cxx_std_17)  # for whoever links kappa as well
include(cmake/eigen_abi.cmake)

# kappa_models: the manipulator-model interface and the analytic arm (no Simbody).
add_library(kappa_models
  models/manipulator_model.cc
  models/two_link_arm.cc
)
target_link_libraries(kappa_models PUBLIC kappa_framework)

# kappa_systems: reusable blocks.
add_library(kappa_systems
  systems/sources.cc
  systems/primitives.cc
  systems/linear_system.cc
  systems/random_source.cc
  systems/saturation.cc
  systems/vector_logger.cc
  systems/norm_monitor.cc
  systems/range_monitor.cc
  systems/manipulator_plant.cc
  systems/blf_adaptive_controller.cc
  systems/classical_adaptive_controller.cc
  systems/design_check.cc
)
target_link_libraries(kappa_systems PUBLIC kappa_framework kappa_models PRIVATE Boost::headers)

# kappa_simbody: everything that includes Simbody headers. Debian's libSimTK* are built without NDEBUG and
# StateImpl.h changes layout with it, so these sources must see NDEBUG undefined; the public headers are
# Simbody-free so that the rest of the library keeps its Release flags.
add_library(kappa_simbody
  models/urdf_loader.cc
  models/simbody_manipulator.cc
  systems/simbody_plant.cc
)
target_compile_options(kappa_simbody PRIVATE -UNDEBUG)
target_link_libraries(kappa_simbody
  PUBLIC kappa_systems kappa_models
  PRIVATE SimTKsimbody SimTKmath SimTKcommon urdfdom::urdfdom_model utf8cpp)

add_subdirectory(diagrams)

# The libraries under the names a project that uses kappa links to, in this tree (add_subdirectory) and
# installed (find_package(kappa)): kappa::framework, kappa::models, kappa::systems, kappa::simbody,
# kappa::diagrams.
set(KAPPA_LIBRARIES framework models systems simbody diagrams)
foreach(library IN LISTS KAPPA_LIBRARIES)
  add_library(kappa::${library} ALIAS kappa_${library})
  set_target_properties(kappa_${library} PROPERTIES EXPORT_NAME ${library})
endforeach()
# The bundled URDFs (the paper's arm: two_link_arm.urdf), for a project that adds kappa with add_subdirectory;
# find_package(kappa) sets the same variable to the installed copies.
set(KAPPA_URDF_DIR "${PROJECT_SOURCE_DIR}/models/urdf" CACHE INTERNAL "kappa's bundled URDFs")
if(KAPPA_INSTALL)
  include(cmake/install.cmake)
endif()

if(KAPPA_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(KAPPA_BUILD_TESTS)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(KAPPA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(KAPPA_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
