#pragma once

// The linearization of a system's continuous dynamics at a context, and its modes against an explicit
// integrator's stability region: a check of the rates of a whole diagram (a closed loop's gains, a stiff
// filter), which no single block can declare (LeafSystem::DeclareFastestRate).

#include <complex>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/context.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/system.h"

namespace kappa {

/// A = ∂ẋ/∂x of `system`'s continuous state at `context` (its root context), time, inputs and every other
/// state held: by central differences, column j from ẋ(x ± δ_j e_j) with δ_j = 6e-6 max(1, |x_j|) (about
/// ε^(1/3), where truncation and rounding balance: entries good to about 1e-10 relative on smooth dynamics).
/// The context's continuous state is restored exactly before returning (or throwing); its caches are not
/// kept. Nonsmooth dynamics give one-sided or averaged slopes where x ± δ straddles a corner (a saturation, a
/// switch of mode): a linearization describes the dynamics near x only. Throws what CalcTimeDerivatives
/// throws (naming the system, entry and time of a NaN).
Eigen::MatrixXd CalcStateJacobian(const System& system, Context& context);

/// One eigenvalue λ of the state Jacobian (1/s; a pair ±iω for an oscillation) and, for a fixed-step
/// integrator of step h, the magnitude |R(h λ)| of its stability function there: the factor a step multiplies
/// that mode by. Above 1 the mode grows step by step, whatever the true dynamics do.
struct LinearizedMode {
  std::complex<double> eigenvalue;
  double amplification = 0;  ///< |R(h λ)|; NaN for an error-controlled integrator (its steps adapt)
};

/// The modes of CalcStateJacobian(system, context), fastest (largest |λ|) first, with their amplifications
/// under `integrator`. Throws as CalcStateJacobian does, and std::runtime_error naming the system if the
/// eigenvalues do not converge (a Jacobian with a NaN or infinite entry).
std::vector<LinearizedMode> CalcLinearizedModes(const System& system, Context& context,
                                                const RungeKuttaIntegrator& integrator);

}  // namespace kappa
