# A project that builds on an installed kappa, as a user's would: ctest's install.consumer installs this
# build into a fresh prefix, then configures, builds and runs this project against it (tests/CMakeLists.txt).
cmake_minimum_required(VERSION 3.16)
project(kappa_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(kappa 0.1 REQUIRED)

add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE kappa::diagrams)
target_compile_definitions(consumer PRIVATE KAPPA_URDF_DIR="${KAPPA_URDF_DIR}")
