#pragma once

#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/eigen_settings.h"

namespace kappa {

/// Settings shared by the integrators. Fixed-step methods use `fixed_step`; error-controlled ones the rest.
struct IntegratorConfig {
  double fixed_step = 1e-3;  ///< s, for fixed-step methods
  double rtol = 1e-6;        ///< relative tolerance (error-controlled methods)
  double atol = 1e-9;        ///< absolute tolerance (error-controlled methods)
  double max_step = std::numeric_limits<double>::infinity();  ///< s
  double min_step = 1e-12;   ///< s: error control needing a smaller step is an error
  double initial_step = 0;   ///< s; 0 picks one from the derivative at the start
};

/// An explicit Runge–Kutta method given by its Butcher tableau, with an optional embedded lower-order
/// solution for error control. Integrates ẋ = f(t, x); `Step` takes one accepted step, `RawStep` one step
/// of a given size without error control (used to locate witness crossings inside an accepted step).
/// After Initialize(), neither allocates.
class RungeKuttaIntegrator {
 public:
  using DerivativeFunction =
      std::function<void(double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot)>;

  /// Butcher tableau: a (s×s, strictly lower), b (s), c (s), and b_hat (s, or empty for fixed-step).
  struct Tableau {
    std::string name;
    int order;           ///< order of the propagated solution b
    int embedded_order;  ///< order of b_hat (0 for none)
    Eigen::MatrixXd a;
    Eigen::VectorXd b, b_hat, c;
  };

  /// Throws std::invalid_argument naming the field if `config` is not usable for this method, or if the
  /// tableau is not an explicit one of consistent sizes (a s×s strictly lower, c of s entries with
  /// c[0] = 0, b_hat of s entries other than b exactly when embedded_order > 0, every entry finite).
  RungeKuttaIntegrator(Tableau tableau, const IntegratorConfig& config);

  const std::string& name() const { return tableau_.name; }
  bool is_error_controlled() const { return tableau_.embedded_order > 0; }
  /// The method's linear stability on ẋ = λ x, from its stability polynomial R(z) = 1 + Σ_k (bᵀ A^(k−1) 𝟙) z^k
  /// (z = h λ): the largest y such that |R| <= 1 all along (0, y] of the negative real axis (a decay rate σ,
  /// λ = −σ, is followed stably for h σ below it: 2 for euler, 2.785 for rk4) or of the imaginary axis (an
  /// oscillation ω, λ = ±iω: 0 for euler, which follows none, 2√2 for rk4): the first positive root of
  /// |R|² − 1 where it turns positive, to the last bits; +∞ where |R| <= 1 along the whole axis (a tableau
  /// with b = 0). Computed once, from the tableau.
  double real_stability_bound() const { return StabilityBounds().first; }
  double imaginary_stability_bound() const { return StabilityBounds().second; }
  /// The stability function R(z) = 1 + Σ_k (bᵀ A^(k−1) 𝟙) z^k of the propagated solution: a step of h
  /// multiplies a mode e^(λ t) of a linear system by R(h λ).
  std::complex<double> StabilityFunction(std::complex<double> z) const;
  const IntegratorConfig& config() const { return config_; }

  /// Allocates scratch for a state of size n and sets the right-hand side. The stages' states are
  /// written to `stage_storage` (n doubles that outlive the integrator's use, e.g. a context's continuous
  /// state) when given, so that an `f` which reads its state from there has nothing to copy; otherwise to
  /// scratch of the integrator's own. Throws std::invalid_argument for n < 0 or an empty `f`.
  void Initialize(int n, DerivativeFunction f, double* stage_storage = nullptr);
  /// Takes one accepted step from (t, x), ending exactly at t_limit if it would reach it. Updates t and x;
  /// returns the step taken. A fixed-step method's steps end on the grid origin + j·h (each time rounded
  /// once, not t += h), from the t where the last step did not end on it (a new grid starts there).
  /// Throws std::runtime_error (with t and the step) if error control needs a step below min_step,
  /// std::logic_error if t_limit is not after t, and std::invalid_argument if x is not of the initialized
  /// size or is the stage storage given to Initialize.
  double Step(double& t, Eigen::VectorXd& x, double t_limit);
  /// One step of exactly h from (t, x) into x_out (another vector than x, both of the initialized size, x
  /// not the stage storage: std::invalid_argument otherwise), without error control.
  void RawStep(double t, const Eigen::VectorXd& x, double h, Eigen::VectorXd& x_out);
  /// Forgets the derivative carried from the end of the last step (after an event changed the system).
  void Reset() { have_first_derivative_ = false; }

  long num_derivative_evaluations() const { return num_evaluations_; }
  long num_rejected_steps() const { return num_rejected_; }

 private:
  void CheckTableau() const;
  // Stages from (t, x) with step h; k_[0] must hold f(t, x). Writes the solution and, if error controlled,
  // the error estimate.
  void Stages(double t, const Eigen::VectorXd& x, double h, Eigen::VectorXd& x_out);
  void Evaluate(double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot);
  /// Throws std::invalid_argument naming `method` unless x has the initialized size and is not the stage storage.
  void CheckStepVector(const char* method, const Eigen::VectorXd& x) const;
  /// One row of nonzero weights w_j of the tableau. Where the row is rational (every built-in tableau's
  /// is: 1/6, 1/3, …), w_j = numerator_j / denominator with integer numerators, and a sum is taken as
  /// h ((Σ numerator_j k_j) / denominator): exact whenever the terms are (a constant rate of 1 steps by h,
  /// not 1 ulp short because 1/6 + 1/3 + 1/3 + 1/6 rounds to 1 − 1.1e-16). Otherwise numerator_j = w_j and
  /// denominator = 1.
  struct Weights {
    int count = 0;
    int stage[16] = {};         ///< j: which k_j (kMaxStages)
    double numerator[16] = {};  ///< one per stage
    double denominator = 1;
    double inverse = 1;         ///< 1 / denominator when that is exact (a power of two), else 0
    bool unit = false;          ///< one term, numerator 1: h / denominator · k_j, exact as it stands
  };
  /// The row's weights, as fractions over a common denominator when `as_fractions` and they are ones.
  static Weights MakeWeights(const std::vector<std::pair<int, double>>& nonzero, bool as_fractions = true);
  /// out = base + (h Σ_j w_j k_j): the increment summed over the stages first and added to base once
  /// (base may be null: zero).
  void Combine(const double* base, const Weights& weights, double h, double* out) const;
  double RepresentableStep(double t, double h) const;
  /// Time j of the fixed-step grid: origin + j h, rounded once (fma).
  double GridTime(long j, double h) const { return std::fma(static_cast<double>(j), h, grid_origin_); }
  double ErrorNorm(const Eigen::VectorXd& x, const Eigen::VectorXd& x_new) const;

  Tableau tableau_;
  IntegratorConfig config_;
  // {real, imaginary} stability bounds, computed on first use (a root-finding the integrators of a simulator
  // that checks no rate never need).
  const std::pair<double, double>& StabilityBounds() const;
  mutable std::optional<std::pair<double, double>> stability_bounds_;
  std::vector<double> stability_coefficients_;  // c_k of R(z), from the tableau
  static constexpr int kMaxStages = 16;
  bool fsal_ = false;
  // The tableau's nonzero weights: per stage (a), of the solution (b), of the error estimate (b − b̂).
  std::vector<Weights> stage_weights_;
  Weights solution_weights_, error_weights_;
  DerivativeFunction f_;
  std::vector<Eigen::VectorXd> k_;
  Eigen::VectorXd own_stage_x_, x_new_, error_;
  double* stage_x_ = nullptr;  // n doubles: own_stage_x_'s or the caller's
  int n_ = 0;
  bool have_first_derivative_ = false;
  double h_next_ = 0;
  // The fixed-step grid: its origin, and the index of the grid time the last step ended on (-1: none, a
  // new grid starts at the next step's t).
  double grid_origin_ = 0;
  long grid_index_ = -1;
  long num_evaluations_ = 0;
  long num_rejected_ = 0;
};

/// The distance from |t| to the next larger double: the finest step by which time can move at t (2.4e-7 s
/// at t = 1.7e9 s).
inline double TimeSpacing(double t) { return std::nextafter(std::abs(t), INFINITY) - std::abs(t); }

/// A value to suggest in a message: x to three significant digits, as fmt's {:.3g} prints it, moved a last digit
/// at a time down (or, with `up`, up) until `passes` holds of the value printed (which is what a user types
/// back). Gives up after 100 digits and returns the last tried. x must be finite and > 0.
std::string ThreeDigitsPassing(double x, bool up, const std::function<bool(double)>& passes);

/// The integrators by name: "euler" (1), "rk4" (4), "bs3" (Bogacki–Shampine 3(2)), "dopri5"
/// (Dormand–Prince 5(4)). Throws std::invalid_argument listing the names for an unknown one.
std::unique_ptr<RungeKuttaIntegrator> MakeIntegrator(const std::string& name, const IntegratorConfig& config = {});
/// The names MakeIntegrator accepts.
std::vector<std::string> IntegratorNames();

}  // namespace kappa
