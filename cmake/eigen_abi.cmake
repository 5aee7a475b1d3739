# Eigen's ABI follows the compiler flags: with -mavx (or -march=native on a machine that has it) a fixed-size
# vector is aligned to 32 bytes instead of 16, and a dynamic one is allocated by Eigen's own aligned
# allocator instead of malloc; under -fsanitize=address too. A program whose flags differ from the library's
# then frees the library's vectors the other way (a crash in ~Simulator) and lays out its structs
# otherwise. So the values this build compiles with are probed here and made part of every kappa target's
# interface: a program built on kappa, installed or in this tree, compiles Eigen as kappa did, whatever
# its own -m and -fsanitize flags. (With the default flags they are what Eigen picks anyway: nothing changes
# in kappa's own build.)
include(CheckCXXSourceCompiles)
# The results are cached per set of flags: a build folder reconfigured with other flags probes again.
string(MD5 flags "${CMAKE_CXX_FLAGS}")
string(SUBSTRING "${flags}" 0 12 flags)
set(CMAKE_REQUIRED_LIBRARIES Eigen3::Eigen)
set(CMAKE_REQUIRED_QUIET ON)
set(KAPPA_EIGEN_MAX_ALIGN_BYTES "")
foreach(bytes 16 32 64 0)
  check_cxx_source_compiles("#include <Eigen/Core>
static_assert(EIGEN_MAX_ALIGN_BYTES == ${bytes}, \"\");
int main() {}" KAPPA_EIGEN_MAX_ALIGN_BYTES_IS_${bytes}_${flags})
  if(KAPPA_EIGEN_MAX_ALIGN_BYTES_IS_${bytes}_${flags})
    set(KAPPA_EIGEN_MAX_ALIGN_BYTES ${bytes})
    break()
  endif()
endforeach()
if(KAPPA_EIGEN_MAX_ALIGN_BYTES STREQUAL "")
  message(FATAL_ERROR "kappa: could not tell Eigen's EIGEN_MAX_ALIGN_BYTES under these flags (${CMAKE_CXX_FLAGS})")
endif()
check_cxx_source_compiles("#include <Eigen/Core>
static_assert(EIGEN_MALLOC_ALREADY_ALIGNED == 1, \"\");
int main() {}" KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED_${flags})
if(KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED_${flags})
  set(KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED 1)
else()
  set(KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED 0)
endif()
unset(CMAKE_REQUIRED_LIBRARIES)
unset(CMAKE_REQUIRED_QUIET)
message(STATUS "kappa: Eigen compiled with EIGEN_MAX_ALIGN_BYTES=${KAPPA_EIGEN_MAX_ALIGN_BYTES}, "
               "EIGEN_MALLOC_ALREADY_ALIGNED=${KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED} (exported to programs built on kappa)")
target_compile_definitions(kappa_framework PUBLIC EIGEN_MAX_ALIGN_BYTES=${KAPPA_EIGEN_MAX_ALIGN_BYTES}
                                                  EIGEN_MALLOC_ALREADY_ALIGNED=${KAPPA_EIGEN_MALLOC_ALREADY_ALIGNED})
