//! The wrench QP (spec §5): `q = sqrt( min_{W, s} ||G W − A||² + ||s||² )` over weights on
//! the simplex (`W >= 0`, `Σ W = 1`) and slacks `s >= 0` with `C G W <= d + s`.
//!
//! For fixed `W` the best slacks are `s = (C G W − d)₊`, so the problem is the convex,
//! piecewise-quadratic `f(W) = ||G W − A||² + ||(K W − d)₊||²` (`K = C G`) on the simplex.
//!
//! Two solvers:
//! - [`solve_active_set`]: a semismooth Newton method. At the current `W` it takes the rows
//!   with positive slack as active, minimises that quadratic model (plus a tiny proximal term,
//!   as `GᵀG` is singular) on the simplex with a primal active-set method, and moves along the
//!   step with an exact line search on the true piecewise quadratic. It stops when the step
//!   vanishes and then certifies the KKT conditions; if they fail it returns `None`.
//! - [`solve_clarabel`]: the same QP in `(W, s)` given to Clarabel's interior-point solver.
//!
//! [`solve`] uses the configured one, and falls back to Clarabel when the active-set method
//! cannot certify its answer. Tests compare the two on random problems.

use crate::config::QpSolverKind;
use crate::wrench::{WrenchProblem, LIMITS};
use nalgebra::{SMatrix, SVector};
use serde::Serialize;

type V8 = SVector<f64, 8>;
type M8 = SMatrix<f64, 8, 8>;

/// The optimum of one rotation's QP.
#[derive(Debug, Clone, Serialize)]
pub struct QpSolution {
    /// Weights `W` (sum 1, non-negative).
    pub weights: [f64; 8],
    /// Slacks `s = (C G W − d)₊` (N), one per limit row.
    pub slacks: [f64; LIMITS],
    /// The wrench `ŵ = G W` (N; torque rows divided by r).
    pub wrench: [f64; 6],
    /// `||G W − A||` (N).
    pub residual: f64,
    /// The quality `q_φ = sqrt(||G W − A||² + ||s||²)` (N).
    pub quality: f64,
    /// Which solver produced it.
    pub solver: QpSolverKind,
}

impl QpSolution {
    fn from_weights(p: &WrenchProblem, w: V8, solver: QpSolverKind) -> Self {
        let wrench = p.g * w;
        let e = wrench - p.target;
        let s = (p.c * wrench - p.d).map(|x| x.max(0.0));
        let residual = e.norm();
        let quality = (e.norm_squared() + s.norm_squared()).sqrt();
        Self {
            weights: w.into(),
            slacks: s.into(),
            wrench: wrench.into(),
            residual,
            quality,
            solver,
        }
    }

    /// Whether every slack is below `tol` newtons.
    pub fn feasible(&self, tol: f64) -> bool {
        self.slacks.iter().all(|&s| s < tol)
    }
}

/// Solves with the configured solver (active set falls back to Clarabel when uncertified).
pub fn solve(p: &WrenchProblem, kind: QpSolverKind) -> QpSolution {
    match kind {
        QpSolverKind::ActiveSet => solve_active_set(p).unwrap_or_else(|| solve_clarabel(p)),
        QpSolverKind::Clarabel => solve_clarabel(p),
    }
}

/// The semismooth Newton / active-set solver. `None` when it cannot certify optimality.
///
/// Optimality is certified by the Frank–Wolfe gap `gᵀW − min_i g_i` (`g = ∇f(W)`), which
/// bounds `f(W) − f*` from above for a convex `f` on the simplex: the solver stops when the
/// gap is below `max(1e-6 · sqrt(f), 1e-12)` N², so `q_φ = sqrt(f)` is within
/// `gap / (2 sqrt f)` <= 5e-7 N (1e-6 N near `f = 0`) of the optimum.
pub fn solve_active_set(p: &WrenchProblem) -> Option<QpSolution> {
    let k = p.c * p.g; // 11 × 8
    let gtg = p.g.transpose() * p.g;
    let gta = p.g.transpose() * p.target;
    let mut w = V8::repeat(1.0 / 8.0);
    for _ in 0..60 {
        let e = p.g * w - p.target;
        let r = k * w - p.d;
        let s = r.map(|x| x.max(0.0));
        let f = e.norm_squared() + s.norm_squared();
        let grad = (p.g.transpose() * e + k.transpose() * s) * 2.0;
        let gap = grad.dot(&w) - grad.min();
        if gap <= (1e-6 * f.sqrt()).max(1e-12) {
            return Some(QpSolution::from_weights(p, w, QpSolverKind::ActiveSet));
        }
        let mut h = gtg;
        let mut b = gta;
        for i in 0..LIMITS {
            if r[i] > 0.0 {
                let ki = k.row(i).transpose();
                h += ki * ki.transpose();
                b += ki * p.d[i];
            }
        }
        // Proximal term: makes the model strictly convex (GᵀG has rank 6 at most) without
        // moving the fixed point.
        let lambda = 1e-7 * (h.trace() / 8.0).max(1e-12);
        let q = (h + M8::identity() * lambda) * 2.0;
        let c = (b + w * lambda) * -2.0;
        let x = simplex_qp(&q, &c, w)?;
        let dir = x - w;
        let t = line_search(p, &k, &w, &dir);
        if t * dir.amax() < 1e-16 {
            break; // stalled short of the certificate: let the caller fall back
        }
        w += dir * t;
        w.iter_mut().for_each(|v| *v = v.max(0.0));
        let sum = w.sum();
        w /= sum;
    }
    None
}

/// Minimises `½ xᵀ Q x + cᵀ x` on the simplex from the feasible point `x0` (primal active set;
/// `Q` positive definite).
fn simplex_qp(q: &M8, c: &V8, x0: V8) -> Option<V8> {
    let mut x = x0;
    let mut fixed = [false; 8];
    for i in 0..8 {
        if x[i] <= 0.0 {
            x[i] = 0.0;
            fixed[i] = true;
        }
    }
    let scale = 1.0 + q.amax();
    for _ in 0..100 {
        let grad = q * x + c;
        // Equality-constrained step on the free set: Q_FF p + ν 1 = −grad_F, Σ p = 0.
        let mut qf = *q;
        let mut rhs = -grad;
        let mut e = V8::repeat(1.0);
        for i in 0..8 {
            if fixed[i] {
                qf.row_mut(i).fill(0.0);
                qf.column_mut(i).fill(0.0);
                qf[(i, i)] = 1.0;
                rhs[i] = 0.0;
                e[i] = 0.0;
            }
        }
        let chol = qf.cholesky()?;
        let y1 = chol.solve(&rhs);
        let y2 = chol.solve(&e);
        let nu = e.dot(&y1) / e.dot(&y2);
        let step = y1 - y2 * nu;
        let mut alpha = 1.0;
        let mut blocking = None;
        for i in 0..8 {
            if !fixed[i] && step[i] < 0.0 {
                let a = -x[i] / step[i];
                if a < alpha {
                    alpha = a;
                    blocking = Some(i);
                }
            }
        }
        x += step * alpha;
        if let Some(i) = blocking {
            x[i] = 0.0;
            fixed[i] = true;
            continue;
        }
        // At the minimum over the working set: a bound held at zero whose multiplier
        // μ_i = grad_i − grad_F is negative is released (the most negative first).
        let grad = q * x + c;
        let free: Vec<usize> = (0..8).filter(|&i| !fixed[i]).collect();
        let g_free = free.iter().map(|&i| grad[i]).sum::<f64>() / free.len() as f64;
        let worst = (0..8)
            .filter(|&i| fixed[i])
            .map(|i| (i, grad[i] - g_free))
            .filter(|&(_, mu)| mu < -1e-12 * scale)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match worst {
            Some((i, _)) => fixed[i] = false,
            None => return Some(x),
        }
    }
    None
}

/// Exact minimiser over `t ∈ [0, 1]` of `f(w + t·dir)` (convex, piecewise quadratic).
fn line_search(p: &WrenchProblem, k: &SMatrix<f64, LIMITS, 8>, w: &V8, dir: &V8) -> f64 {
    let e0 = p.g * w - p.target;
    let e1 = p.g * dir;
    let alpha = k * w - p.d;
    let beta = k * dir;
    let mut breaks: Vec<f64> = (0..LIMITS)
        .filter(|&i| beta[i] != 0.0)
        .map(|i| -alpha[i] / beta[i])
        .filter(|t| *t > 0.0 && *t < 1.0)
        .collect();
    breaks.sort_by(f64::total_cmp);
    breaks.push(1.0);
    let mut lo = 0.0;
    for &hi in &breaks {
        let mid = 0.5 * (lo + hi);
        let (mut a, mut b) = (e0.dot(&e1), e1.norm_squared());
        for i in 0..LIMITS {
            if alpha[i] + mid * beta[i] > 0.0 {
                a += beta[i] * alpha[i];
                b += beta[i] * beta[i];
            }
        }
        // φ'(t)/2 = a + b t on this piece.
        if a + b * hi >= 0.0 {
            return if b > 0.0 { (-a / b).clamp(lo, hi) } else { lo };
        }
        lo = hi;
    }
    1.0
}

/// The reference: the QP in `(W, s)` solved by Clarabel.
pub fn solve_clarabel(p: &WrenchProblem) -> QpSolution {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, ZeroConeT,
    };
    const NV: usize = 8 + LIMITS;
    let k = p.c * p.g;
    let gtg = p.g.transpose() * p.g;
    let gta = p.g.transpose() * p.target;
    // Objective ½ xᵀ P x + qᵀ x with x = (W, s): P = 2·diag(GᵀG, I), q = (−2 GᵀA, 0).
    let mut pm = vec![vec![0.0; NV]; NV];
    for i in 0..8 {
        for j in i..8 {
            pm[i][j] = 2.0 * gtg[(i, j)];
        }
    }
    for (i, row) in pm.iter_mut().enumerate().skip(8) {
        row[i] = 2.0;
    }
    let mut q = vec![0.0; NV];
    for i in 0..8 {
        q[i] = -2.0 * gta[i];
    }
    // Rows: Σ W = 1 (zero cone); −W <= 0, −s <= 0, K W − s <= d (non-negative cone).
    let mut a = vec![vec![0.0; NV]; 1 + NV + LIMITS];
    let mut b = vec![0.0; 1 + NV + LIMITS];
    a[0][..8].fill(1.0);
    b[0] = 1.0;
    for i in 0..NV {
        a[1 + i][i] = -1.0;
    }
    for r in 0..LIMITS {
        for j in 0..8 {
            a[1 + NV + r][j] = k[(r, j)];
        }
        a[1 + NV + r][8 + r] = -1.0;
        b[1 + NV + r] = p.d[r];
    }
    let pm = CscMatrix::from(&pm);
    let am = CscMatrix::from(&a);
    let cones = [ZeroConeT(1), NonnegativeConeT(NV + LIMITS)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .expect("valid Clarabel settings");
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings)
        .expect("the wrench QP is well formed");
    solver.solve();
    let mut w = V8::from_iterator(solver.solution.x[..8].iter().copied());
    w.iter_mut().for_each(|v| *v = v.max(0.0));
    let sum = w.sum();
    w /= sum;
    QpSolution::from_weights(p, w, QpSolverKind::Clarabel)
}
