#pragma once
// trackbound's own stiff integrator for small systems: the variable-order (1–5) numerical
// differentiation formulas (NDF) of Klopfenstein and Shampine, with the step and order selection
// of Shampine & Reichelt, "The MATLAB ODE Suite" (SIAM J. Sci. Comput. 18, 1997) — the method of
// MATLAB's ode15s and of SciPy's solve_ivp(method="BDF").
//
// Why not CVODE for these loops: the paper's closed loops have 3 or 4 states, and on so small a
// system most of CVODE's time is its bookkeeping (N_Vector operations through function pointers,
// the generic dense linear solver), not the loop. Here the state is a fixed-size Eigen vector
// (the size a template parameter, 1–10, a dynamic size above), the Newton matrix inverted once
// per factorization (Gauss–Jordan with partial pivoting, so each Newton iteration is one
// fixed-size product), and nothing is allocated per step (docs/dependencies.md,
// docs/performance.md).
//
// The method, in the difference form of Shampine & Reichelt (docs/theory.md, "The NDF
// integrator"):
//   - D holds the backward differences ∇^j y_n, j = 0..k+2, of the solution on an equally spaced
//     grid of spacing h; a change of h re-interpolates them (D ← (R U)ᵀ D);
//   - the predictor is y⁰ = Σ_{j≤k} ∇^j y_n; the corrector solves
//       (1 − κ_k) γ_k (y − y⁰) − h F(t + h, y) + Σ_{j=1}^{k} γ_j ∇^j y_n = 0,   γ_j = Σ_{i≤j} 1/i,
//     κ = (0, −0.1850, −1/9, −0.0823, −0.0415) (the NDF; κ = 0 is the BDF), by a modified Newton
//     iteration with the Jacobian kept until the iteration fails to converge;
//   - the local error is estimated as (κ_k γ_k + 1/(k+1)) (y − y⁰) in the weighted RMS norm
//     with weights atol + rtol |y|;
//   - after k + 1 steps of equal size the orders k − 1, k, k + 1 are compared and the one that
//     allows the largest next step is taken.
// Numeric core: no I/O.

#include <Eigen/Dense>

#include "sim/integrator.hpp"

namespace trackbound {

// The Method::kNdf branch of IntegrateSteps (same contract). z0 is finite, t_end > t0 and
// z0.size() == system.size() (checked by the caller).
IntegrationResult IntegrateNdf(const OdeSystem& system, const Eigen::VectorXd& z0, double t0,
                               double t_end, const IntegratorOptions& options,
                               StepObserver& observer);

}  // namespace trackbound
