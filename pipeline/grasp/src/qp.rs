//! The wrench QP (spec §5): `q = sqrt( min_{W, s} ||G W − A||² + ||s||² )` over weights on
//! the simplex (`W >= 0`, `Σ W = 1`) and slacks `s >= 0` with `C G W <= d + s`.
//!
//! For fixed `W` the best slacks are `s = (C G W − d)₊`, so the problem is the convex,
//! piecewise-quadratic `f(W) = ||G W − A||² + ||(K W − d)₊||²` (`K = C G`) on the simplex.
//!
//! Two solvers:
//! - [`solve_active_set`]: a semismooth Newton method. At the current `W` it takes the rows
//!   with positive slack as active, minimises that quadratic model (a least-squares problem,
//!   rank-deficient since `G` has rank 6 at most) on the simplex with a primal active-set
//!   method, and moves along the step with an exact line search on the true piecewise
//!   quadratic. It returns only once the Frank–Wolfe gap certifies the optimum; else `None`.
//! - [`solve_clarabel`]: the same QP in `(W, s)` given to Clarabel's interior-point solver.
//!
//! [`solve`] uses the configured one, and falls back to Clarabel when the active-set method
//! cannot certify its answer. Tests compare the two on random problems.

use crate::config::QpSolverKind;
use crate::wrench::{LIMITS, WrenchProblem};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use serde::Serialize;

type V8 = SVector<f64, 8>;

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
/// gap is below `1e-10 · f + 1e-15 · F_N²` (N²), so `q_φ = sqrt(f)` is within
/// `gap / (2 sqrt f)` of the optimum: below 1e-9 N once `q_φ > 1e-3` N, and never more
/// than 1.1e-6 N (as `q_φ → 0`).
pub fn solve_active_set(p: &WrenchProblem) -> Option<QpSolution> {
    let k = p.c * p.g; // 11 × 8
    // The gap's rounding noise is about 1e-13 N² (gradients of ~F_N² terms that cancel).
    let floor = 1e-15 * p.target.norm_squared().max(1.0);
    let mut w = V8::repeat(1.0 / 8.0);
    for _ in 0..50 {
        let e = p.g * w - p.target;
        let r = k * w - p.d;
        let s = r.map(|x| x.max(0.0));
        let f = e.norm_squared() + s.norm_squared();
        let grad = (p.g.transpose() * e + k.transpose() * s) * 2.0;
        let gap = grad.dot(&w) - grad.min();
        if gap <= 1e-10 * f + floor {
            return Some(QpSolution::from_weights(p, w, QpSolverKind::ActiveSet));
        }
        // The quadratic model with the rows of positive slack active: ||M W − b||².
        let active: Vec<usize> = (0..LIMITS).filter(|&i| r[i] > 0.0).collect();
        let mut m = DMatrix::<f64>::zeros(6 + active.len(), 8);
        let mut b = DVector::<f64>::zeros(6 + active.len());
        m.view_mut((0, 0), (6, 8)).copy_from(&p.g);
        b.rows_mut(0, 6).copy_from(&p.target);
        for (row, &i) in active.iter().enumerate() {
            m.row_mut(6 + row).copy_from(&k.row(i));
            b[6 + row] = p.d[i];
        }
        let x = simplex_lsq(&m, &b, w)?;
        let dir = x - w;
        let t = line_search(p, &k, &w, &dir);
        if t * dir.amax() < 1e-17 {
            break; // stalled short of the certificate: let the caller fall back
        }
        w += dir * t;
        w.iter_mut().for_each(|v| *v = v.max(0.0));
        let sum = w.sum();
        w /= sum;
    }
    None
}

/// Minimises `||M x − b||²` on the simplex from the feasible point `x0`, by a primal
/// active-set method whose steps are minimum-norm least-squares solutions (SVD), so a
/// rank-deficient `M` (`G` has rank 6 at most, for 8 weights) needs no regularisation.
fn simplex_lsq(m: &DMatrix<f64>, b: &DVector<f64>, x0: V8) -> Option<V8> {
    let mut x = x0;
    let mut fixed = [false; 8];
    for i in 0..8 {
        if x[i] <= 0.0 {
            x[i] = 0.0;
            fixed[i] = true;
        }
    }
    for _ in 0..100 {
        let free: Vec<usize> = (0..8).filter(|&i| !fixed[i]).collect();
        let xv = DVector::from_column_slice(x.as_slice());
        let mut step = V8::zeros();
        if free.len() > 1 {
            // x_F moves in {Σ p = 0}: p_F = Z y with Z an orthonormal basis of that plane
            // (the last columns of the Householder reflector taking 1/√n to e_1).
            let n = free.len();
            let mut v = DVector::<f64>::repeat(n, 1.0 / (n as f64).sqrt());
            v[0] -= 1.0;
            let vv = v.norm_squared();
            let z = DMatrix::<f64>::from_fn(n, n - 1, |i, j| {
                let col = j + 1;
                (if i == col { 1.0 } else { 0.0 }) - 2.0 * v[i] * v[col] / vv
            });
            let mf = DMatrix::<f64>::from_fn(m.nrows(), n, |r, c| m[(r, free[c])]);
            let a = &mf * &z;
            let resid = b - m * &xv;
            let svd = a.svd(true, true);
            let tol = 1e-13 * svd.singular_values.max().max(1e-300);
            let y = svd.solve(&resid, tol).ok()?;
            let pf = z * y;
            for (c, &i) in free.iter().enumerate() {
                step[i] = pf[c];
            }
        }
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
        let xv = DVector::from_column_slice(x.as_slice());
        let grad = m.transpose() * (m * &xv - b) * 2.0;
        let free: Vec<usize> = (0..8).filter(|&i| !fixed[i]).collect();
        let g_free = free.iter().map(|&i| grad[i]).sum::<f64>() / free.len() as f64;
        let tol = 1e-12 * (1.0 + grad.amax());
        let worst = (0..8)
            .filter(|&i| fixed[i])
            .map(|i| (i, grad[i] - g_free))
            .filter(|&(_, mu)| mu < -tol)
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

/// The reference: the QP solved by Clarabel's interior-point method.
///
/// Variables `x = (W, s, e)` with the residual `e = G W − A` as its own variable, so the
/// objective `||e||² + ||s||²` is the optimum itself (expanding `||G W − A||²` would add the
/// constant `F_N²` and cost the solver's relative tolerance most of its digits near 0).
pub fn solve_clarabel(p: &WrenchProblem) -> QpSolution {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, ZeroConeT,
    };
    const NW: usize = 8;
    const NS: usize = LIMITS;
    const NV: usize = NW + NS + 6;
    let k = p.c * p.g;
    // ½ xᵀ P x with P = 2·diag(0, I, I).
    let mut pm = vec![vec![0.0; NV]; NV];
    for (i, row) in pm.iter_mut().enumerate().skip(NW) {
        row[i] = 2.0;
    }
    let q = vec![0.0; NV];
    // Zero cone: Σ W = 1 and G W − e = A. Non-negative cone: −W <= 0, −s <= 0, K W − s <= d.
    let rows = 1 + 6 + NW + NS + NS;
    let mut a = vec![vec![0.0; NV]; rows];
    let mut b = vec![0.0; rows];
    a[0][..NW].fill(1.0);
    b[0] = 1.0;
    for r in 0..6 {
        for (j, v) in a[1 + r][..NW].iter_mut().enumerate() {
            *v = p.g[(r, j)];
        }
        a[1 + r][NW + NS + r] = -1.0;
        b[1 + r] = p.target[r];
    }
    for i in 0..NW + NS {
        a[7 + i][i] = -1.0;
    }
    for r in 0..NS {
        for (j, v) in a[7 + NW + NS + r][..NW].iter_mut().enumerate() {
            *v = k[(r, j)];
        }
        a[7 + NW + NS + r][NW + r] = -1.0;
        b[7 + NW + NS + r] = p.d[r];
    }
    let pm = CscMatrix::from(&pm);
    let am = CscMatrix::from(&a);
    let cones = [ZeroConeT(7), NonnegativeConeT(NW + 2 * NS)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(400)
        .build()
        .expect("valid Clarabel settings");
    let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings)
        .expect("the wrench QP is well formed");
    solver.solve();
    let mut w = V8::from_iterator(solver.solution.x[..NW].iter().copied());
    w.iter_mut().for_each(|v| *v = v.max(0.0));
    let sum = w.sum();
    w /= sum;
    QpSolution::from_weights(p, w, QpSolverKind::Clarabel)
}
