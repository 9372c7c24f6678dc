//! Adam (Kingma & Ba) with its state as plain tensors, so a checkpoint holds everything and
//! a resumed run continues bit for bit.

use tch::{Kind, Tensor};

/// The optimiser state.
pub struct Adam {
    /// β1, β2.
    pub betas: [f64; 2],
    /// ε.
    pub eps: f64,
    /// Steps taken.
    pub step: i64,
    /// First moments, one per parameter.
    pub m: Vec<Tensor>,
    /// Second moments.
    pub v: Vec<Tensor>,
}

impl Adam {
    /// Fresh state for these parameters.
    pub fn new(params: &[Tensor], betas: [f64; 2]) -> Self {
        let zeros = |p: &Tensor| Tensor::zeros_like(p).to_kind(Kind::Float);
        Self {
            betas,
            eps: 1e-8,
            step: 0,
            m: params.iter().map(zeros).collect(),
            v: params.iter().map(zeros).collect(),
        }
    }

    /// One update with learning rate `lr`, using the parameters' gradients.
    pub fn step(&mut self, params: &mut [Tensor], lr: f64) {
        self.step += 1;
        let [b1, b2] = self.betas;
        let c1 = 1.0 - b1.powi(self.step as i32);
        let c2 = 1.0 - b2.powi(self.step as i32);
        tch::no_grad(|| {
            for ((p, m), v) in params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
                let _ = v.g_mul_scalar_(b2).g_add_(&(&g * &g * (1.0 - b2)));
                let update = (&*m / c1) / ((&*v / c2).sqrt() + self.eps) * lr;
                let _ = p.g_sub_(&update);
            }
        });
    }
}

/// Scales the gradients so that their global L2 norm is at most `max_norm` (no-op for
/// `max_norm <= 0`); returns the norm before scaling. Keeps a bad batch early in training
/// from throwing wide models off (c = 8 blew up in epoch 1 without it).
pub fn clip_grad_norm(params: &[Tensor], max_norm: f64) -> f64 {
    let grads: Vec<Tensor> = params.iter().map(|p| p.grad()).filter(|g| g.defined()).collect();
    if grads.is_empty() {
        return 0.0;
    }
    let norm = tch::no_grad(|| {
        let sq: Vec<Tensor> = grads.iter().map(|g| g.square().sum(Kind::Float)).collect();
        Tensor::stack(&sq, 0).sum(Kind::Float).sqrt().double_value(&[])
    });
    if max_norm > 0.0 && norm > max_norm {
        let scale = max_norm / (norm + 1e-12);
        tch::no_grad(|| {
            for mut g in grads {
                let _ = g.g_mul_scalar_(scale);
            }
        });
    }
    norm
}
