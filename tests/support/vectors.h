#pragma once

// Vectors written out in a test: Vec({1, 2, 3}).

#include <initializer_list>

#include <Eigen/Dense>

namespace kappa::test_support {

inline Eigen::VectorXd Vec(std::initializer_list<double> values) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

}  // namespace kappa::test_support
