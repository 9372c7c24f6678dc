//! The model benchmark (`suction-train bench`, `make bench-train`): training throughput and
//! the time to score 2,000 candidates (what the planner needs: the network alone, in the
//! planner's chunks and layout) for one width, on random inputs.

use crate::ModelConfig;
use crate::model::{GraspNet, parameter_count};
use std::time::Instant;
use tch::nn::{Module, VarStore};

/// One width's numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WidthResult {
    /// Trainable parameters.
    pub parameters: i64,
    /// Training examples per second at batch 256 (forward, backward, Adam).
    pub train_examples_per_s: f64,
    /// Median time to score 2,000 patches (ms), over `repeats`.
    pub score_2000_ms: f64,
}

/// Measures the network of width `c` (kernel 3, 2 units): `steps` training steps, then
/// `repeats` scorings of 2,000 random patches.
pub fn width(c: i64, repeats: usize, steps: usize, device: tch::Device) -> WidthResult {
    let vs = VarStore::new(device);
    let net = GraspNet::new(&vs.root(), &ModelConfig::new(c, 3, 2));
    let mut params = vs.trainable_variables();
    let mut adam = crate::adam::Adam::new(&params, [0.9, 0.999]);
    let x = tch::Tensor::randn(suction_schema::patch_shape(256), (tch::Kind::Float, device));
    let y = tch::Tensor::randn([256], (tch::Kind::Float, device));
    let t = Instant::now();
    for _ in 0..steps {
        for p in params.iter_mut() {
            p.zero_grad();
        }
        let loss = net.forward(&x).mse_loss(&y, tch::Reduction::Mean);
        loss.backward();
        adam.step(&mut params, 5e-4);
    }
    let _ = f64::try_from(net.forward(&x).sum(tch::Kind::Float));
    let train_examples_per_s = (steps * 256) as f64 / t.elapsed().as_secs_f64();
    // Random inputs, scored the way the planner scores its candidates (chunks, layout).
    let cand = tch::Tensor::randn(suction_schema::patch_shape(2000), (tch::Kind::Float, device));
    let cand = Vec::<f32>::try_from(cand.reshape([-1])).unwrap_or_default();
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        std::hint::black_box(crate::infer::forward_in_chunks(&net, &cand, device, |_| ()));
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    WidthResult {
        parameters: parameter_count(&vs),
        train_examples_per_s,
        score_2000_ms: times[times.len() / 2],
    }
}

/// The benchmark's table (Markdown) for c = 1, 2, 4, 8 on `device`: parameters, training
/// examples/s and the median time to score 2,000 candidates.
pub fn table(repeats: usize, steps: usize, device: tch::Device) -> String {
    let mut s = format!(
        "suction-train benchmark on {device:?}, {} libtorch threads (k = 3, u = 2; random inputs; \
         scored as the planner scores: the network alone, {} rows a pass, channels-last)\n\n\
         | c | parameters | train examples/s (batch 256) | score 2,000 candidates, median (ms) |\n\
         |---:|---:|---:|---:|\n",
        tch::get_num_threads(),
        crate::infer::SCORE_CHUNK
    );
    for c in [1, 2, 4, 8] {
        let r = width(c, repeats, steps, device);
        s += &format!(
            "| {c} | {} | {:.0} | {:.1} |\n",
            r.parameters, r.train_examples_per_s, r.score_2000_ms
        );
    }
    s
}
