#include "kappa/framework/integrators.h"

#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>

namespace kappa {

namespace {

RungeKuttaIntegrator::Tableau Euler() {
  RungeKuttaIntegrator::Tableau t{"euler", 1, 0, Eigen::MatrixXd::Zero(1, 1), Eigen::VectorXd::Ones(1), {}, Eigen::VectorXd::Zero(1)};
  return t;
}

RungeKuttaIntegrator::Tableau Rk4() {
  RungeKuttaIntegrator::Tableau t{"rk4", 4, 0, Eigen::MatrixXd::Zero(4, 4), Eigen::VectorXd(4), {}, Eigen::VectorXd(4)};
  t.a(1, 0) = 0.5;
  t.a(2, 1) = 0.5;
  t.a(3, 2) = 1.0;
  t.b << 1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6;
  t.c << 0, 0.5, 0.5, 1;
  return t;
}

RungeKuttaIntegrator::Tableau BogackiShampine32() {
  RungeKuttaIntegrator::Tableau t{"bs3", 3, 2, Eigen::MatrixXd::Zero(4, 4), Eigen::VectorXd(4), Eigen::VectorXd(4),
                        Eigen::VectorXd(4)};
  t.a(1, 0) = 0.5;
  t.a(2, 1) = 0.75;
  t.a(3, 0) = 2.0 / 9;
  t.a(3, 1) = 1.0 / 3;
  t.a(3, 2) = 4.0 / 9;
  t.b << 2.0 / 9, 1.0 / 3, 4.0 / 9, 0;
  t.b_hat << 7.0 / 24, 1.0 / 4, 1.0 / 3, 1.0 / 8;
  t.c << 0, 0.5, 0.75, 1;
  return t;
}

RungeKuttaIntegrator::Tableau DormandPrince54() {
  RungeKuttaIntegrator::Tableau t{"dopri5", 5, 4, Eigen::MatrixXd::Zero(7, 7), Eigen::VectorXd(7), Eigen::VectorXd(7),
                        Eigen::VectorXd(7)};
  t.c << 0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1;
  t.a(1, 0) = 1.0 / 5;
  t.a(2, 0) = 3.0 / 40;
  t.a(2, 1) = 9.0 / 40;
  t.a(3, 0) = 44.0 / 45;
  t.a(3, 1) = -56.0 / 15;
  t.a(3, 2) = 32.0 / 9;
  t.a(4, 0) = 19372.0 / 6561;
  t.a(4, 1) = -25360.0 / 2187;
  t.a(4, 2) = 64448.0 / 6561;
  t.a(4, 3) = -212.0 / 729;
  t.a(5, 0) = 9017.0 / 3168;
  t.a(5, 1) = -355.0 / 33;
  t.a(5, 2) = 46732.0 / 5247;
  t.a(5, 3) = 49.0 / 176;
  t.a(5, 4) = -5103.0 / 18656;
  t.a(6, 0) = 35.0 / 384;
  t.a(6, 2) = 500.0 / 1113;
  t.a(6, 3) = 125.0 / 192;
  t.a(6, 4) = -2187.0 / 6784;
  t.a(6, 5) = 11.0 / 84;
  t.b << 35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84, 0;
  t.b_hat << 5179.0 / 57600, 0, 7571.0 / 16695, 393.0 / 640, -92097.0 / 339200, 187.0 / 2100, 1.0 / 40;
  return t;
}

void RequirePositive(const std::string& method, const char* field, double value) {
  if (!(value > 0) || std::isnan(value)) {
    throw std::invalid_argument(fmt::format("integrator '{}': {} must be > 0, got {}", method, field, value));
  }
}

// An infinite tolerance makes every error estimate zero and accepts any step; an infinite minimum step
// refuses all of them.
void RequirePositiveFinite(const std::string& method, const char* field, double value) {
  RequirePositive(method, field, value);
  if (!std::isfinite(value)) {
    throw std::invalid_argument(fmt::format("integrator '{}': {} must be finite, got {}", method, field, value));
  }
}

// The first v > 0 where the polynomial E(v) = Σ_m e[m] v^m (e[0] = 0) turns positive, from below: +∞ if it never
// does, 0 if it is positive right after 0. Each e[m] carries `scale[m]`, the sum of the magnitudes of the terms it
// was summed from: a coefficient within rounding of that (a cancellation the method's order makes exact, such
// as rk4's |R(iy)|² − 1 losing its y² and y⁴ terms) counts as 0. The sign right after 0 is the lowest nonzero
// coefficient's; the crossings are E's positive real roots (the eigenvalues of its companion matrix, each
// refined by bisection on E itself), and a root E only touches (an even one) is passed.
double FirstPositiveCrossing(std::vector<double> e, const std::vector<double>& scale) {
  constexpr double kRounding = 64 * std::numeric_limits<double>::epsilon();
  for (size_t m = 0; m < e.size(); ++m) {
    if (std::abs(e[m]) <= kRounding * scale[m]) e[m] = 0;
  }
  size_t low = 1;
  while (low < e.size() && e[low] == 0) ++low;
  if (low >= e.size()) return std::numeric_limits<double>::infinity();  // |R| = 1 all along the axis
  if (e[low] > 0) return 0.0;
  size_t high = e.size() - 1;
  while (e[high] == 0) --high;
  const auto E = [&](double v) {
    double sum = 0;
    for (size_t m = high + 1; m-- > 1;) sum = (sum + e[m]) * v;
    return sum;
  };
  // E(v) / v^low = Σ_k g_k v^k, k = 0 … high − low, g_0 < 0: its roots are E's positive ones.
  const int degree = static_cast<int>(high - low);
  if (degree == 0) return std::numeric_limits<double>::infinity();  // E = e_low v^low < 0 for every v > 0
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(degree, degree);
  for (int k = 0; k < degree; ++k) companion(0, k) = -e[high - 1 - static_cast<size_t>(k)] / e[high];
  for (int k = 1; k < degree; ++k) companion(k, k - 1) = 1;
  const Eigen::VectorXcd roots = Eigen::EigenSolver<Eigen::MatrixXd>(companion, false).eigenvalues();
  std::vector<double> candidates;
  for (Eigen::Index k = 0; k < roots.size(); ++k) {
    const double re = roots[k].real();
    if (re > 0 && std::abs(roots[k].imag()) <= 1e-6 * re) candidates.push_back(re);
  }
  std::sort(candidates.begin(), candidates.end());
  // Between two sign changes of E lies a crossing: walk out from 0 (E < 0 there) through the candidates.
  double below = 0;  // E < 0 just after here
  for (size_t k = 0; k < candidates.size(); ++k) {
    const double next = k + 1 < candidates.size() ? candidates[k + 1] : 2 * candidates[k] + 1;
    const double after = (candidates[k] + next) / 2;
    if (!(E(after) > 0)) {
      below = after;
      continue;
    }
    // E < 0 at `below`, > 0 at `after`: bisect to the crossing (to the last bits).
    double lo = below, hi = after;
    for (int turn = 0; turn < 200 && hi - lo > 4 * std::numeric_limits<double>::epsilon() * hi; ++turn) {
      const double middle = (lo + hi) / 2;
      (E(middle) > 0 ? hi : lo) = middle;
    }
    return lo;
  }
  return std::numeric_limits<double>::infinity();
}

// The stability polynomial's bounds along the negative real axis and the imaginary axis (see
// real_stability_bound): R(z) = Σ_k c_k z^k, c_0 = 1, c_k = bᵀ A^(k−1) 𝟙 (A is strictly lower, so R has
// degree at most s). Real axis: the first y > 0 with R(−y)² − 1 > 0; imaginary axis: the first u = y² > 0 with
// |R(iy)|² − 1 = (Σ_j (−1)^j c_2j u^j)² + u (Σ_j (−1)^j c_(2j+1) u^j)² − 1 > 0 (FirstPositiveCrossing), y = √u.
// R(z)'s coefficients c_0 = 1, c_k = bᵀ A^(k−1) 𝟙 (k = 1 … s).
std::vector<double> StabilityCoefficients(const Eigen::MatrixXd& a, const Eigen::VectorXd& b) {
  const Eigen::Index s = b.size();
  std::vector<double> c{1.0};
  Eigen::VectorXd power = Eigen::VectorXd::Ones(s);
  for (Eigen::Index k = 1; k <= s; ++k) {
    c.push_back(b.dot(power));
    power = (a * power).eval();
  }
  return c;
}

std::pair<double, double> BoundsOf(const std::vector<double>& c) {
  const size_t d = c.size() - 1;
  // Real axis: R(−y) = Σ_k (−1)^k c_k y^k, squared.
  std::vector<double> real(2 * d + 1, 0.0), real_scale(2 * d + 1, 0.0);
  for (size_t i = 0; i <= d; ++i) {
    for (size_t j = 0; j <= d; ++j) {
      const double term = ((i + j) % 2 ? -1 : 1) * c[i] * c[j];
      real[i + j] += term;
      real_scale[i + j] += std::abs(term);
    }
  }
  real[0] = 0;  // c_0² − 1
  // Imaginary axis, in u = y²: even part A(u) = Σ_j (−1)^j c_2j u^j, odd part B(u) = Σ_j (−1)^j c_(2j+1) u^j.
  std::vector<double> even, odd;
  for (size_t k = 0; k <= d; ++k) (k % 2 ? odd : even).push_back((k / 2) % 2 ? -c[k] : c[k]);
  std::vector<double> imaginary(d + 2, 0.0), imaginary_scale(d + 2, 0.0);
  for (size_t i = 0; i < even.size(); ++i) {
    for (size_t j = 0; j < even.size(); ++j) {
      imaginary[i + j] += even[i] * even[j];
      imaginary_scale[i + j] += std::abs(even[i] * even[j]);
    }
  }
  for (size_t i = 0; i < odd.size(); ++i) {
    for (size_t j = 0; j < odd.size(); ++j) {
      imaginary[i + j + 1] += odd[i] * odd[j];
      imaginary_scale[i + j + 1] += std::abs(odd[i] * odd[j]);
    }
  }
  imaginary[0] = 0;
  return {FirstPositiveCrossing(real, real_scale), std::sqrt(FirstPositiveCrossing(imaginary, imaginary_scale))};
}

}  // namespace

RungeKuttaIntegrator::RungeKuttaIntegrator(Tableau tableau, const IntegratorConfig& config) : tableau_(std::move(tableau)), config_(config) {
  CheckTableau();
  const int s = static_cast<int>(tableau_.b.size());
  if (is_error_controlled()) {
    RequirePositiveFinite(name(), "rtol", config.rtol);
    RequirePositiveFinite(name(), "atol", config.atol);
    RequirePositive(name(), "max_step", config.max_step);  // inf: no limit
    RequirePositiveFinite(name(), "min_step", config.min_step);
    if (config.initial_step < 0 || std::isnan(config.initial_step)) {
      throw std::invalid_argument(
          fmt::format("integrator '{}': initial_step must be >= 0 (0 = automatic), got {}", name(), config.initial_step));
    }
    if (config.min_step > config.max_step) {
      throw std::invalid_argument(fmt::format("integrator '{}': min_step {} exceeds max_step {}", name(),
                                              config.min_step, config.max_step));
    }
  } else {
    RequirePositiveFinite(name(), "fixed_step", config.fixed_step);
  }
  if (s > kMaxStages) {
    throw std::invalid_argument(fmt::format("integrator '{}': at most {} stages, got {}", name(), kMaxStages, s));
  }
  std::vector<std::pair<int, double>> solution, error;
  for (int i = 0; i < s; ++i) {
    std::vector<std::pair<int, double>> row;
    for (int j = 0; j < i; ++j) {
      if (tableau_.a(i, j) != 0.0) row.push_back({j, tableau_.a(i, j)});
    }
    stage_weights_.push_back(MakeWeights(row));
  }
  for (int j = 0; j < s; ++j) {
    if (tableau_.b[j] != 0.0) solution.push_back({j, tableau_.b[j]});
    if (is_error_controlled() && tableau_.b[j] != tableau_.b_hat[j]) error.push_back({j, tableau_.b[j] - tableau_.b_hat[j]});
  }
  solution_weights_ = MakeWeights(solution);
  // The error estimate is a difference of solutions, not a state: its weights need no exact sum.
  error_weights_ = MakeWeights(error, /*as_fractions=*/false);
  stability_coefficients_ = StabilityCoefficients(tableau_.a, tableau_.b);
  // First same as last: the last stage is evaluated at the solution, so it starts the next step.
  fsal_ = s > 1 && tableau_.c[s - 1] == 1.0 && tableau_.a.row(s - 1).head(s - 1).transpose() == tableau_.b.head(s - 1) &&
          tableau_.b[s - 1] == 0.0;
}

const std::pair<double, double>& RungeKuttaIntegrator::StabilityBounds() const {
  if (!stability_bounds_) stability_bounds_ = BoundsOf(stability_coefficients_);
  return *stability_bounds_;
}

std::complex<double> RungeKuttaIntegrator::StabilityFunction(std::complex<double> z) const {
  std::complex<double> r = 0;
  for (auto k = stability_coefficients_.rbegin(); k != stability_coefficients_.rend(); ++k) r = r * z + *k;
  return r;
}

void RungeKuttaIntegrator::CheckTableau() const {
  // A user's tableau of mismatched sizes was read out of bounds: wrong results, or a crash.
  const Tableau& t = tableau_;
  const auto refuse = [&](const std::string& what) {
    throw std::invalid_argument(fmt::format("integrator '{}': the tableau's {}", name(), what));
  };
  const Eigen::Index s = t.b.size();
  if (s < 1) refuse("b is empty (one weight per stage)");
  if (t.a.rows() != s || t.a.cols() != s) refuse(fmt::format("a is {}x{}; b has {} stages, so a must be {}x{}", t.a.rows(), t.a.cols(), s, s, s));
  if (t.c.size() != s) refuse(fmt::format("c has {} entries; b has {} stages", t.c.size(), s));
  if (t.order < 1) refuse(fmt::format("order must be >= 1, got {}", t.order));
  if (t.embedded_order < 0) refuse(fmt::format("embedded_order must be >= 0 (0: no error estimate), got {}", t.embedded_order));
  if (t.embedded_order > 0 && t.b_hat.size() != s) {
    refuse(fmt::format("b_hat has {} entries; with embedded_order {} it needs one per stage ({})", t.b_hat.size(),
                       t.embedded_order, s));
  }
  if (t.embedded_order == 0 && t.b_hat.size() != 0) {
    refuse(fmt::format("b_hat has {} entries but embedded_order is 0 (set it to b_hat's order)", t.b_hat.size()));
  }
  for (Eigen::Index i = 0; i < s; ++i) {
    for (Eigen::Index j = 0; j < s; ++j) {
      if (!std::isfinite(t.a(i, j))) refuse(fmt::format("a({}, {}) is {}", i, j, t.a(i, j)));
      if (j >= i && t.a(i, j) != 0.0) {
        refuse(fmt::format("a({}, {}) is {}: an explicit method's a is strictly lower triangular", i, j, t.a(i, j)));
      }
    }
    if (!std::isfinite(t.b[i])) refuse(fmt::format("b[{}] is {}", i, t.b[i]));
    if (!std::isfinite(t.c[i])) refuse(fmt::format("c[{}] is {}", i, t.c[i]));
    if (t.b_hat.size() == s && !std::isfinite(t.b_hat[i])) refuse(fmt::format("b_hat[{}] is {}", i, t.b_hat[i]));
  }
  if (t.c[0] != 0.0) refuse(fmt::format("c[0] is {}: the first stage is at the step's start (c[0] = 0)", t.c[0]));
  if (t.embedded_order > 0 && t.b_hat == t.b) refuse("b_hat equals b: the error estimate would always be 0");
}

void RungeKuttaIntegrator::Initialize(int n, DerivativeFunction f, double* stage_storage) {
  if (n < 0) throw std::invalid_argument(fmt::format("integrator '{}': Initialize needs a state size >= 0, got {}", name(), n));
  if (!f) throw std::invalid_argument(fmt::format("integrator '{}': Initialize was given an empty derivative function", name()));
  f_ = std::move(f);
  n_ = n;
  k_.assign(tableau_.b.size(), Eigen::VectorXd::Zero(n));
  own_stage_x_ = Eigen::VectorXd::Zero(stage_storage == nullptr ? n : 0);
  stage_x_ = stage_storage == nullptr ? own_stage_x_.data() : stage_storage;
  x_new_ = Eigen::VectorXd::Zero(n);
  error_ = Eigen::VectorXd::Zero(n);
  have_first_derivative_ = false;
  h_next_ = is_error_controlled() ? config_.initial_step : config_.fixed_step;
}

void RungeKuttaIntegrator::Evaluate(double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) {
  ++num_evaluations_;
  f_(t, x, xdot);
}

namespace {

// p/q with q <= max_denominator whose quotient rounds to w exactly (how a literal like 1.0 / 6 made it), from
// the convergents of w's continued fraction; {0, 0} if there is none.
std::pair<double, double> RationalOf(double w, double max_denominator) {
  if (!std::isfinite(w)) return {0, 0};
  double p0 = 0, q0 = 1, p1 = 1, q1 = 0;  // convergents h_{k-2}/k_{k-2}, h_{k-1}/k_{k-1}
  double rest = w;
  for (int turn = 0; turn < 64; ++turn) {
    const double a = std::floor(rest);
    const double p = a * p1 + p0, q = a * q1 + q0;
    if (!(q <= max_denominator) || !(std::abs(p) < 9e15)) break;
    if (p / q == w) return {p, q};
    const double fraction = rest - a;
    if (fraction == 0) break;
    rest = 1 / fraction;
    p0 = p1, q0 = q1, p1 = p, q1 = q;
  }
  return {0, 0};
}

// o = x + h ((Σ_j n_j k_j) / D) (or · 1/D, exact for a power of two) entry by entry, for W = 1..6 terms: the
// increment is summed first and added to x once, as x + h/6 (k1 + 2 k2 + 2 k3 + k4) is written by hand.
// (Adding each term h w_j k_j to x in turn rounded W times at the size of x.) h multiplies last, so that a
// constant rate k1 = … = k4 = 1 steps by exactly h (6 / 6 = 1): x follows the time that passed. Restrict
// parameters (which GCC honours, unlike restrict locals) let the loop vectorize without run-time overlap
// checks.
// How the sum becomes the increment: kPlain, it is the increment (c_j carry h); kScaled, scale · sum with
// scale = h / D exact (D a power of two); kDivided, h (sum / scale) with scale = D.
enum class Increment { kPlain, kScaled, kDivided };

template <int W, Increment kHow, bool kBase>
void WeightedSum(Eigen::Index n, double* __restrict__ o, const double* __restrict__ x, const double* __restrict__ k0,
                 const double* __restrict__ k1, const double* __restrict__ k2, const double* __restrict__ k3,
                 const double* __restrict__ k4, const double* __restrict__ k5, const double* c, double h,
                 double scale) {
  const double c0 = c[0], c1 = c[1], c2 = c[2], c3 = c[3], c4 = c[4], c5 = c[5];
#pragma GCC unroll 4
  for (Eigen::Index i = 0; i < n; ++i) {
    double sum = c0 * k0[i];
    if constexpr (W > 1) sum += c1 * k1[i];
    if constexpr (W > 2) sum += c2 * k2[i];
    if constexpr (W > 3) sum += c3 * k3[i];
    if constexpr (W > 4) sum += c4 * k4[i];
    if constexpr (W > 5) sum += c5 * k5[i];
    double increment = sum;
    if constexpr (kHow == Increment::kScaled) increment = scale * sum;
    if constexpr (kHow == Increment::kDivided) increment = h * (sum / scale);
    if constexpr (kBase) {
      o[i] = x[i] + increment;
    } else {
      o[i] = increment;
    }
  }
}

// o = x + c k: a row of one unit weight (rk4's and most stages'), the same arithmetic as
// WeightedSum<1, kPlain, true> without its set-up (a third of Combine's instructions on rk4's stages).
void AddScaled(Eigen::Index n, double* __restrict__ o, const double* __restrict__ x, const double* __restrict__ k,
               double c) {
#pragma GCC unroll 4
  for (Eigen::Index i = 0; i < n; ++i) o[i] = x[i] + c * k[i];
}

template <Increment kHow, bool kBase>
void WeightedSumOf(int w, Eigen::Index n, double* o, const double* x, const double* const* k, const double* c, double h,
                   double scale) {
  switch (w) {
    case 1: WeightedSum<1, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
    case 2: WeightedSum<2, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
    case 3: WeightedSum<3, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
    case 4: WeightedSum<4, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
    case 5: WeightedSum<5, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
    default: WeightedSum<6, kHow, kBase>(n, o, x, k[0], k[1], k[2], k[3], k[4], k[5], c, h, scale); return;
  }
}

}  // namespace

RungeKuttaIntegrator::Weights RungeKuttaIntegrator::MakeWeights(const std::vector<std::pair<int, double>>& nonzero,
                                                                bool as_fractions) {
  Weights weights;
  for (const auto& [j, w] : nonzero) {
    weights.stage[weights.count] = j;
    weights.numerator[weights.count++] = w;
  }
  if (!as_fractions) return weights;
  // A common denominator of the row's fractions, if each is one with a denominator up to 2^20 and their
  // least common multiple stays below 2^31 (numerators and sums of small multiples then exact in doubles).
  double denominator = 1;
  double p[16], q[16];
  for (int i = 0; i < weights.count; ++i) {
    std::tie(p[i], q[i]) = RationalOf(weights.numerator[i], 1 << 20);
    if (q[i] == 0) return weights;
    const double common =
        denominator / static_cast<double>(std::gcd(static_cast<long long>(denominator), static_cast<long long>(q[i]))) * q[i];
    if (!(common < 2147483648.0)) return weights;
    denominator = common;
  }
  for (int i = 0; i < weights.count; ++i) weights.numerator[i] = p[i] * (denominator / q[i]);
  weights.denominator = denominator;
  int exponent = 0;
  weights.inverse = std::frexp(denominator, &exponent) == 0.5 ? 1 / denominator : 0;
  weights.unit = weights.count == 1 && weights.numerator[0] == 1 && weights.inverse != 0;
  return weights;
}

void RungeKuttaIntegrator::Combine(const double* base, const Weights& weights, double h, double* out) const {
  const Eigen::Index n = n_;
  if (weights.unit && base != nullptr) {
    // x + (h / D) k_j, exact as the scaled sum.
    AddScaled(n, out, base, k_[weights.stage[0]].data(), h * weights.inverse);
    return;
  }
  const int w = weights.count;
  if (w == 0) {
    if (base != nullptr) {
      std::copy(base, base + n, out);
    } else {
      std::fill(out, out + n, 0.0);
    }
    return;
  }
  if (w <= 6) {
    const double* k[6] = {};
    for (int j = 0; j < w; ++j) k[j] = k_[weights.stage[j]].data();
    if (base == nullptr) {
      // The error estimate, a difference of solutions: plain weights (denominator 1), no exact sum needed.
      double c[6] = {};
      for (int j = 0; j < w; ++j) c[j] = h * weights.numerator[j];
      WeightedSumOf<Increment::kPlain, false>(w, n, out, base, k, c, h, 1);
    } else {
      // The numerators as they stand (16 of them, so the 6 read are there): no copy.
      if (weights.inverse == 0) {
        WeightedSumOf<Increment::kDivided, true>(w, n, out, base, k, weights.numerator, h, weights.denominator);
      } else {
        WeightedSumOf<Increment::kScaled, true>(w, n, out, base, k, weights.numerator, h, h * weights.inverse);
      }
    }
    return;
  }
  // Seven or more terms (a tableau of one's own): the same sum, term by term.
  Eigen::Map<Eigen::VectorXd> result(out, n);
  result.setZero();
  for (int j = 0; j < w; ++j) result += weights.numerator[j] * Eigen::Map<const Eigen::VectorXd>(k_[weights.stage[j]].data(), n);
  if (weights.inverse == 0) {
    result = (h * (result.array() / weights.denominator)).matrix();
  } else {
    result *= h * weights.inverse;
  }
  if (base != nullptr) result += Eigen::Map<const Eigen::VectorXd>(base, n);
}

void RungeKuttaIntegrator::Stages(double t, const Eigen::VectorXd& x, double h, Eigen::VectorXd& x_out) {
  const int s = static_cast<int>(tableau_.b.size());
  // One view of the stages' state for every stage (a Ref made per stage cost its construction and the
  // destruction of its unused copy, a call of free, each time).
  const Eigen::Ref<const Eigen::VectorXd> stage_x(Eigen::Map<const Eigen::VectorXd>(stage_x_, n_));
  for (int i = 1; i < s; ++i) {
    Combine(x.data(), stage_weights_[i], h, stage_x_);
    Evaluate(t + tableau_.c[i] * h, stage_x, &k_[i]);
  }
  if (fsal_) {
    x_out = Eigen::Map<const Eigen::VectorXd>(stage_x_, n_);  // the last stage is the solution
  } else {
    Combine(x.data(), solution_weights_, h, x_out.data());
  }
  if (is_error_controlled()) Combine(nullptr, error_weights_, h, error_.data());
}

void RungeKuttaIntegrator::CheckStepVector(const char* method, const Eigen::VectorXd& x) const {
  if (x.size() != n_) {
    throw std::invalid_argument(fmt::format("integrator '{}': {} needs x of the size it was initialized for ({}), got {}",
                                            name(), method, n_, x.size()));
  }
  // The stage sums read x while they write the stages' state (and assume the two apart).
  if (n_ > 0 && x.data() == stage_x_) {
    throw std::invalid_argument(fmt::format(
        "integrator '{}': {} was given the stage storage passed to Initialize as x; keep x elsewhere", name(), method));
  }
}

void RungeKuttaIntegrator::RawStep(double t, const Eigen::VectorXd& x, double h, Eigen::VectorXd& x_out) {
  CheckStepVector("RawStep", x);
  if (x_out.size() != n_) {
    throw std::invalid_argument(fmt::format("integrator '{}': RawStep needs x_out of the size it was initialized for "
                                            "({}), got {}",
                                            name(), n_, x_out.size()));
  }
  // The stage sums read x while they write x_out (and assume the two apart).
  if (&x == &x_out) {
    throw std::invalid_argument(fmt::format("integrator '{}': RawStep needs x_out to be another vector than x", name()));
  }
  Evaluate(t, x, &k_[0]);
  Stages(t, x, h, x_out);
  have_first_derivative_ = false;
}

double RungeKuttaIntegrator::ErrorNorm(const Eigen::VectorXd& x, const Eigen::VectorXd& x_new) const {
  const Eigen::Index n = x.size();
  if (n == 0) return 0.0;
  double sum = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double scale = config_.atol + config_.rtol * std::max(std::abs(x[i]), std::abs(x_new[i]));
    const double e = error_[i] / scale;
    sum += e * e;
  }
  return std::sqrt(sum / static_cast<double>(n));
}

// The step that t + h actually makes: at large t the sum rounds (at t = 1.7e9 the spacing of doubles is
// 2.4e-7 s), and stages taken with h while time moved by another amount drifted the solution silently.
// Throws when t + h rounds back to t, where the simulation could not advance at all.
double RungeKuttaIntegrator::RepresentableStep(double t, double h) const {
  const double step = (t + h) - t;
  if (!(step > 0)) {
    throw std::runtime_error(fmt::format(
        "integrator '{}': a step of {} s at t = {} s does not advance time (doubles there are {} s apart); use a "
        "larger step or start the clock nearer 0",
        name(), h, t, TimeSpacing(t)));
  }
  return step;
}

double RungeKuttaIntegrator::Step(double& t, Eigen::VectorXd& x, double t_limit) {
  CheckStepVector("Step", x);
  if (!have_first_derivative_) {
    Evaluate(t, x, &k_[0]);
    have_first_derivative_ = true;
  }
  const double remaining = t_limit - t;
  if (!(remaining > 0)) {
    throw std::logic_error(fmt::format("integrator '{}': asked to step from t = {} to t_limit = {}, which is not after it",
                                       name(), t, t_limit));
  }
  // A step that would end within this distance of t_limit ends exactly on it, so that no sliver remains: the
  // rounding of t accumulated over many steps, bounded by a thousandth of the step so that a large time (an
  // epoch timestamp) does not stretch it.
  const double snap_base = 1e-10 * std::max(1.0, std::abs(t_limit));
  const auto snap = [snap_base](double h) { return std::min(snap_base, 1e-3 * h); };
  if (!is_error_controlled()) {
    // Steps end on a grid t_j = origin + j h, each time rounded once (t += h rounded at every step, and the
    // step times drifted off j h: 1e-12 s by 10 s at h = 1 ms, 1.6e-6 s by 1e4 s). The grid goes on through
    // a step that ended on t_limit within the snap of a grid time (an event on the grid, an AdvanceTo); a
    // step ended anywhere else (a witness crossing, an event between grid times) starts a new grid there.
    const double h = config_.fixed_step;
    if (grid_index_ < 0 || !(std::abs(t - GridTime(grid_index_, h)) <= snap(h))) {
      grid_origin_ = t;
      grid_index_ = 0;
    }
    const double t_next = GridTime(grid_index_ + 1, h);
    const bool last = t_next >= t_limit - snap(h);
    // Time moves by the step the stages take: t + (t_next − t) is t_next wherever the difference is exact
    // (t ≥ t_next / 2, every step but a first one from near 0, where it is within a rounding of it).
    // Where doubles are not far finer than h (1e-3 h apart: t ≈ 4e12 s at 1 ms), grid times round too far
    // (steps of up to 2 h, or none): such a step is t + h as it rounds, and the grid starts again after it.
    const bool on_grid = last ? std::abs(t_limit - t_next) <= snap(h) : std::abs((t_next - t) - h) <= 1e-3 * h;
    const double step = last ? remaining : on_grid ? t_next - t : RepresentableStep(t, h);
    Stages(t, x, step, x_new_);
    x.swap(x_new_);
    t = last ? t_limit : t + step;
    grid_index_ = on_grid ? grid_index_ + 1 : -1;
    if (fsal_) {
      std::swap(k_[0], k_.back());
    } else {
      have_first_derivative_ = false;
    }
    return step;
  }
  if (h_next_ <= 0) {
    // Start from a step that changes the state by about 1% (Hairer, Nørsett & Wanner, II.4).
    const double d0 = x.norm(), d1 = k_[0].norm();
    h_next_ = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  }
  double h = std::min(h_next_, config_.max_step);
  const double exponent = -1.0 / (std::min(tableau_.order, tableau_.embedded_order) + 1);
  while (true) {
    const bool last = h >= remaining - snap(h);
    const double h_try = last ? remaining : RepresentableStep(t, h);
    Stages(t, x, h_try, x_new_);
    const double err = ErrorNorm(x, x_new_);
    if (err <= 1.0) {
      const double factor = err == 0.0 ? 5.0 : std::clamp(0.9 * std::pow(err, exponent), 0.2, 5.0);
      // A step shortened to land on t_limit says nothing about the next step's size.
      h_next_ = last && h_try < h ? h : std::min(h_try * factor, config_.max_step);
      x.swap(x_new_);
      t = last ? t_limit : t + h_try;
      if (fsal_) {
        std::swap(k_[0], k_.back());
      } else {
        have_first_derivative_ = false;
      }
      return h_try;
    }
    ++num_rejected_;
    const double factor = std::isfinite(err) ? std::clamp(0.9 * std::pow(err, exponent), 0.2, 1.0) : 0.2;
    h = h_try * factor;
    if (h < config_.min_step) {
      throw std::runtime_error(fmt::format(
          "integrator '{}' cannot meet its tolerance (rtol {}, atol {}) at t = {}: error control needs a step of {} s, "
          "below min_step {} s",
          name(), config_.rtol, config_.atol, t, h, config_.min_step));
    }
  }
}

std::vector<std::string> IntegratorNames() { return {"euler", "rk4", "bs3", "dopri5"}; }

std::string ThreeDigitsPassing(double x, bool up, const std::function<bool(double)>& passes) {
  const double unit = std::pow(10.0, std::floor(std::log10(x)) - 2);
  double digits = up ? std::ceil(x / unit) : std::floor(x / unit);
  std::string text;
  for (int turn = 0; turn < 100 && digits > 0; ++turn, digits += up ? 1 : -1) {
    text = fmt::format("{:.3g}", digits * unit);
    if (passes(std::strtod(text.c_str(), nullptr))) break;
  }
  return text;
}

std::unique_ptr<RungeKuttaIntegrator> MakeIntegrator(const std::string& name, const IntegratorConfig& config) {
  if (name == "euler") return std::make_unique<RungeKuttaIntegrator>(Euler(), config);
  if (name == "rk4") return std::make_unique<RungeKuttaIntegrator>(Rk4(), config);
  if (name == "bs3") return std::make_unique<RungeKuttaIntegrator>(BogackiShampine32(), config);
  if (name == "dopri5") return std::make_unique<RungeKuttaIntegrator>(DormandPrince54(), config);
  std::string names;
  for (const auto& n : IntegratorNames()) names += (names.empty() ? "" : ", ") + n;
  throw std::invalid_argument(fmt::format("unknown integrator '{}' (known: {})", name, names));
}

}  // namespace kappa
