#include "kappa/framework/linearization.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>

namespace kappa {

Eigen::MatrixXd CalcStateJacobian(const System& system, Context& context) {
  const int n = system.num_continuous_states();
  const Eigen::VectorXd x = context.get_continuous_state();
  Eigen::MatrixXd A(n, n);
  Eigen::VectorXd plus(n), minus(n), trial = x;
  // Restores the state however the evaluations end.
  struct Restore {
    Context& context;
    const Eigen::VectorXd& x;
    ~Restore() { context.SetContinuousState(x); }
  } restore{context, x};
  for (int j = 0; j < n; ++j) {
    const double delta = 6e-6 * std::max(1.0, std::abs(x[j]));
    // The steps as they round: the difference is divided by the distance actually moved.
    trial[j] = x[j] + delta;
    const double up = trial[j] - x[j];
    context.SetContinuousState(trial);
    system.CalcTimeDerivatives(context, plus);
    trial[j] = x[j] - delta;
    const double down = x[j] - trial[j];
    context.SetContinuousState(trial);
    system.CalcTimeDerivatives(context, minus);
    trial[j] = x[j];
    A.col(j) = (plus - minus) / (up + down);
  }
  return A;
}

std::vector<LinearizedMode> CalcLinearizedModes(const System& system, Context& context,
                                                const RungeKuttaIntegrator& integrator) {
  const Eigen::MatrixXd A = CalcStateJacobian(system, context);
  std::vector<LinearizedMode> modes;
  if (A.size() == 0) return modes;
  const Eigen::EigenSolver<Eigen::MatrixXd> solver(A, false);
  if (solver.info() != Eigen::Success) {
    throw std::runtime_error("CalcLinearizedModes: the eigenvalues of the state Jacobian of system '" +
                             system.GetDescription() + "' did not converge");
  }
  const Eigen::VectorXcd eigenvalues = solver.eigenvalues();
  const double h = integrator.config().fixed_step;
  for (Eigen::Index k = 0; k < eigenvalues.size(); ++k) {
    LinearizedMode mode;
    mode.eigenvalue = eigenvalues[k];
    mode.amplification = integrator.is_error_controlled() ? std::numeric_limits<double>::quiet_NaN()
                                                          : std::abs(integrator.StabilityFunction(h * eigenvalues[k]));
    modes.push_back(mode);
  }
  std::stable_sort(modes.begin(), modes.end(), [](const LinearizedMode& a, const LinearizedMode& b) {
    return std::abs(a.eigenvalue) > std::abs(b.eigenvalue);
  });
  return modes;
}

}  // namespace kappa
