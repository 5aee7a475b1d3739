#pragma once

// Eigen, as every translation unit that uses kappa must compile it: EIGEN_MAX_ALIGN_BYTES=16 and
// EIGEN_MALLOC_ALREADY_ALIGNED=0, whatever the compiler's flags (-mavx, -march=native, -fsanitize=address),
// so that kappa and a program built on it lay Eigen's types out alike and free each other's vectors
// (cmake/eigen_abi.cmake says why these two). kappa's CMake targets define both for whoever links them;
// other values are refused here, before they crash at run time.

#include <Eigen/Core>

#if EIGEN_MAX_ALIGN_BYTES != 16 || EIGEN_MALLOC_ALREADY_ALIGNED != 0
#error "kappa: Eigen must be compiled with EIGEN_MAX_ALIGN_BYTES=16 and EIGEN_MALLOC_ALREADY_ALIGNED=0 in every file that uses kappa (its CMake targets define them; without CMake, pass -DEIGEN_MAX_ALIGN_BYTES=16 -DEIGEN_MALLOC_ALREADY_ALIGNED=0, and do not define them otherwise)"
#endif
