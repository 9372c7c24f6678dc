//! The training loss: the per-row terms of each head, the pairwise ranking term on the best
//! grasps and the pool of good grasps that feeds it, and the loss of held-out rows.

use crate::config::{Head, RANK_POOL_BELOW, RANK_POOL_ROWS, TrainConfig, quality_class};
use crate::data::{Batch, Examples, Normalization};
use crate::model::GraspNet;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use suction_schema::PATCH_LEN;
use tch::{Device, Kind, Tensor};

/// Weight of the seal logit's L2 penalty (see [`loss_of_outputs`]).
const LOGIT_PENALTY: f64 = 1e-4;

/// The per-row terms of the training loss ([`loss_of_outputs`]): the head and the weights
/// the recipe gives the seal head's terms.
pub(super) struct RowLoss {
    head: Head,
    seal_weight: f64,
    combined_weight: f64,
    norm: Normalization,
}

impl RowLoss {
    pub(super) fn for_recipe(r: &crate::config::Recipe, norm: Normalization) -> Self {
        Self { head: r.head, seal_weight: r.seal_weight, combined_weight: r.combined_weight, norm }
    }

    /// The combined term (unweighted): the mean squared error of `ln(1 + q̂)` for the seal
    /// head's outputs `out` (`[rows, 2]`) against the rows' labels, rebuilt from their
    /// targets `y` and sealed shares `s`.
    fn combined(&self, out: &Tensor, y: &Tensor, s: &Tensor) -> Tensor {
        let pred = self.norm.combine_tensor(&out.select(1, 0).sigmoid(), &out.select(1, 1));
        let truth = self.norm.combine_tensor(s, y);
        (pred.log1p() - truth.log1p()).square().mean(Kind::Float)
    }
}

/// The training loss of a batch (mean): MSE of the quality head; for the seal head, BCE of
/// the seal logit on `sealed_fraction` (times the recipe's `seal_weight`) plus the quality
/// head's MSE weighted by it, plus the recipe's combined term (`combined_weight`) and its
/// ranking term ([`RankTerm`]) when it has them; cross entropy for a classifier. `all`
/// holds the network's outputs for a batch.
///
/// The last `extra` rows of `all`, `y`, `s` (the ranking pool's, [`RankPool`]) enter the
/// ranking term only.
pub(super) fn loss_of_outputs(
    all: &Tensor,
    classifier: bool,
    terms: &RowLoss,
    rank: Option<&RankTerm>,
    y: &Tensor,
    s: &Tensor,
    extra: i64,
) -> Tensor {
    let rows = all.size()[0] - extra;
    let (out, y_all, s_all) = (all.narrow(0, 0, rows), y, s);
    let (y, s) = (&y.narrow(0, 0, rows), &s.narrow(0, 0, rows));
    if classifier {
        return out.cross_entropy_for_logits(&y.to_kind(Kind::Int64));
    }
    match terms.head {
        Head::Quality => out.mse_loss(y, tch::Reduction::Mean),
        Head::SealQuality => {
            let logit = out.select(1, 0);
            let q = out.select(1, 1);
            let bce = logit.binary_cross_entropy_with_logits::<Tensor>(
                s,
                None,
                None,
                tch::Reduction::Mean,
            );
            let w = s.sum(Kind::Float).clamp_min(1.0);
            let mse = ((&q - y).square() * s).sum(Kind::Float) / w;
            // Half the rows never seal (s = 0), so BCE alone drives their logits towards −∞:
            // past about −87 the gradients are denormal floats, which the CPU computes many
            // times slower (throughput fell from 2,500 to 1,100 examples/s over a run). A small
            // penalty holds the logits near ±7 (p̂ ≈ 1e-3: under 0.05 N of prediction error).
            let penalty = logit.square().mean(Kind::Float) * LOGIT_PENALTY;
            let mut total = bce * terms.seal_weight + mse + penalty;
            if terms.combined_weight > 0.0 {
                total += terms.combined(&out, y, s) * terms.combined_weight;
            }
            match rank {
                Some(r) => total + r.loss(all, y_all, s_all) * r.weight,
                None => total,
            }
        }
    }
}

/// A pairwise ranking term (RankNet) on the seal head's combined prediction, over the pairs
/// of a batch whose better row is a good grasp.
///
/// A planner executes the best of ~2,000 candidates, so only the order at the good end
/// matters; the per-row losses spend most of their effort elsewhere (the seal, the many
/// mediocre rows). For rows `i`, `j` with true qualities `q_i < q_j`, `ln(1 + q_j) − ln(1 +
/// q_i) ≥ MARGIN` and `q_i < below` (N, the recipe's `rank_below`), the term is
/// `softplus((ẑ_i − ẑ_j) / TAU)` with `ẑ = ln(1 + q̂)`: small when the model orders the pair
/// correctly by a clear gap. Averaged over those pairs, times the recipe's `rank_weight`.
pub(super) struct RankTerm {
    weight: f64,
    below: f64,
    through_seal: bool,
    norm: Normalization,
}

impl RankTerm {
    /// Pairs whose log qualities differ by less than this are not ranked (label ties).
    const MARGIN: f64 = 0.05;
    /// Temperature of the pairwise logistic loss, in `ln(1 + q)` units.
    const TAU: f64 = 0.1;

    pub(super) fn for_recipe(cfg: &TrainConfig, norm: Normalization) -> Option<Self> {
        let r = cfg.recipe;
        (r.rank_weight > 0.0 && r.head == Head::SealQuality && cfg.class_thresholds.is_empty())
            .then_some(Self {
                weight: r.rank_weight,
                below: r.rank_below,
                through_seal: r.rank_through_seal,
                norm,
            })
    }

    fn loss(&self, out: &Tensor, y: &Tensor, s: &Tensor) -> Tensor {
        // By default the seal probability enters the order but takes no gradient from it:
        // ranked through the seal head too, the term made the seal overconfident on the good
        // end (33 partly sealing rows among 500 predicted top-10 rows, against 6 without the
        // term, and picks that leak: regret@1 of 13 and 22 N in 2 of 50 groups).
        let p = out.select(1, 0).sigmoid();
        let p = if self.through_seal { p } else { p.detach() };
        let pred = self.norm.combine_tensor(&p, &out.select(1, 1));
        let truth = self.norm.combine_tensor(s, y);
        let (z, t) = (pred.log1p(), truth.log1p());
        // [i, j]: row i should rank ahead of row j.
        let gap = t.unsqueeze(0) - t.unsqueeze(1);
        let good = truth.lt(self.below).unsqueeze(1);
        let mask = gap.ge(Self::MARGIN).logical_and(&good).to_kind(Kind::Float);
        let pair = ((z.unsqueeze(1) - z.unsqueeze(0)) / Self::TAU).softplus();
        (pair * &mask).sum(Kind::Float) / mask.sum(Kind::Float).clamp_min(1.0)
    }
}

/// The ranking pool ([`crate::config::Recipe::rank_pool`]): a ring of the epoch's most
/// recent training rows whose true quality is below [`RANK_POOL_BELOW`], from which every
/// batch draws extra rows for the ranking term.
///
/// It starts empty each epoch and draws from its own stream of the training seed, so an
/// epoch's batches depend only on (seed, epoch) and a run resumed from a checkpoint (taken
/// between epochs) continues exactly.
pub(super) struct RankPool {
    rows: usize,
    x: Vec<f32>,
    y: Vec<f32>,
    s: Vec<f32>,
    next: usize,
    rng: ChaCha8Rng,
}

impl RankPool {
    pub(super) fn new(rows: usize, seed: u64, epoch: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // The batch stream uses stream `epoch`; this one lies beyond every epoch's.
        rng.set_stream((1 << 32) | u64::from(epoch));
        Self { rows, x: Vec::new(), y: Vec::new(), s: Vec::new(), next: 0, rng }
    }

    /// Keeps the good rows among the first `rows` of the batch (its own, not the pool's),
    /// replacing the oldest once the pool is full.
    pub(super) fn offer(&mut self, batch: &Batch, rows: usize, norm: &Normalization) {
        if self.rows == 0 {
            return;
        }
        for i in 0..rows {
            let s = batch.s[i];
            if f64::from(norm.combine(s, batch.y[i])) >= RANK_POOL_BELOW {
                continue;
            }
            let patch = &batch.x[i * PATCH_LEN..(i + 1) * PATCH_LEN];
            if self.y.len() < RANK_POOL_ROWS {
                self.x.extend_from_slice(patch);
                self.y.push(batch.y[i]);
                self.s.push(s);
            } else {
                let k = self.next;
                self.x[k * PATCH_LEN..(k + 1) * PATCH_LEN].copy_from_slice(patch);
                self.y[k] = batch.y[i];
                self.s[k] = s;
                self.next = (k + 1) % RANK_POOL_ROWS;
            }
        }
    }

    /// Appends `rows` pool rows, drawn with replacement, to `batch`; nothing until the pool
    /// holds at least that many. Returns the number appended.
    pub(super) fn extend(&mut self, batch: &mut Batch) -> usize {
        if self.rows == 0 || self.y.len() < self.rows {
            return 0;
        }
        for _ in 0..self.rows {
            let k = self.rng.random_range(0..self.y.len());
            batch.x.extend_from_slice(&self.x[k * PATCH_LEN..(k + 1) * PATCH_LEN]);
            batch.y.push(self.y[k]);
            batch.s.push(self.s[k]);
        }
        self.rows
    }
}

/// The training targets of in-memory rows, for the validation loss.
pub(super) struct Targets {
    y: Vec<f32>,
    s: Vec<f32>,
}

pub(super) fn targets(ex: &Examples, norm: &Normalization, cfg: &TrainConfig) -> Targets {
    let y = (0..ex.len())
        .map(|i| {
            if cfg.class_thresholds.is_empty() {
                norm.target(ex.quality[i], ex.sealed_fraction[i])
            } else {
                quality_class(ex.quality[i], &cfg.class_thresholds) as f32
            }
        })
        .collect();
    Targets { y, s: ex.sealed_fraction.clone() }
}

/// The mean per-row training loss of the network's raw outputs `out` ([`crate::infer::raw_outputs`]) for
/// rows with targets `t` (without the pairwise ranking term, which depends on how rows are
/// batched). It takes the outputs, not the rows, so that one forward pass over the
/// validation split serves both its loss and its metrics.
pub(super) fn mean_loss(
    net: &GraspNet,
    terms: &RowLoss,
    out: &[f32],
    t: &Targets,
    device: Device,
) -> f64 {
    // Per chunk of scored rows, so the sum matches a chunked forward pass's loss.
    const B: usize = crate::infer::SCORE_CHUNK;
    let k = net.outputs();
    let (mut sum, mut n) = (0.0, 0usize);
    tch::no_grad(|| {
        for (c, o) in out.chunks(B * k as usize).enumerate() {
            let b = o.len() / k as usize;
            let range = c * B..c * B + b;
            let ot = Tensor::from_slice(o).reshape([b as i64, k]).to_device(device);
            let yt = Tensor::from_slice(&t.y[range.clone()]).to_device(device);
            let st = Tensor::from_slice(&t.s[range]).to_device(device);
            let l = loss_of_outputs(&ot, net.is_classifier(), terms, None, &yt, &st, 0);
            sum += l.double_value(&[]) * b as f64;
            n += b;
        }
    });
    sum / n.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{InputMode, Target};
    use crate::infer::raw_outputs;
    use tch::nn::Module;
    use tch::nn::VarStore;

    fn term() -> RankTerm {
        let norm = Normalization {
            patch_mean: [0.0; 3],
            patch_std: [1.0; 3],
            quality_mean: 0.0,
            quality_std: 1.0,
            input: InputMode::CupRadii,
            head: Head::SealQuality,
            target: Target::Log,
            f_n: 35.0,
        };
        RankTerm { weight: 1.0, below: crate::config::RANK_BELOW, through_seal: false, norm }
    }

    /// Network outputs for fully sealed predictions of `q` (N): a confident seal logit and
    /// the log target.
    fn outputs(q: &[f32]) -> Tensor {
        let rows: Vec<f32> = q.iter().flat_map(|&v| [20.0, v.ln_1p()]).collect();
        Tensor::from_slice(&rows).reshape([q.len() as i64, 2])
    }

    fn rank_loss(pred: &[f32], truth: &[f32]) -> f64 {
        let y: Vec<f32> = truth.iter().map(|v| v.ln_1p()).collect();
        let s = vec![1f32; truth.len()];
        term()
            .loss(&outputs(pred), &Tensor::from_slice(&y), &Tensor::from_slice(&s))
            .double_value(&[])
    }

    #[test]
    fn the_validation_loss_of_scored_outputs_equals_the_loss_of_a_forward_pass() {
        // One forward pass serves the validation loss and metrics, so the loss computed from
        // the scored outputs must be the loss of the network on those rows.
        let mut cfg = TrainConfig::preset("default").unwrap();
        cfg.model = crate::config::ModelConfig::new(1, 3, 1);
        let vs = VarStore::new(Device::Cpu);
        tch::manual_seed(3);
        let net = GraspNet::for_config(&vs.root(), &cfg);
        let norm = Normalization { input: InputMode::Mm, ..term().norm };
        let rows = crate::infer::SCORE_CHUNK + 300;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let ex = Examples {
            patches: (0..rows * suction_schema::PATCH_LEN)
                .map(|_| rng.random_range(-10.0f32..10.0))
                .collect(),
            quality: (0..rows).map(|i| if i % 3 == 0 { 35.0 } else { (i % 7) as f32 }).collect(),
            sealed_fraction: (0..rows).map(|i| if i % 3 == 0 { 0.0 } else { 1.0 }).collect(),
            ..Examples::default()
        };
        let terms = RowLoss::for_recipe(&cfg.recipe, norm);
        let t = targets(&ex, &norm, &cfg);
        let out = raw_outputs(&net, &norm, &ex.patches, Device::Cpu);
        let from_outputs = mean_loss(&net, &terms, &out, &t, Device::Cpu);
        let mut x = ex.patches.clone();
        norm.patches(&mut x);
        let direct = tch::no_grad(|| {
            loss_of_outputs(
                &net.forward(
                    &Tensor::from_slice(&x).reshape(suction_schema::patch_shape(rows as i64)),
                ),
                net.is_classifier(),
                &terms,
                None,
                &Tensor::from_slice(&t.y),
                &Tensor::from_slice(&t.s),
                0,
            )
            .double_value(&[])
        });
        assert!((from_outputs - direct).abs() < 1e-5 * direct.abs(), "{from_outputs} vs {direct}");
    }

    #[test]
    fn the_combined_term_weighs_a_seal_error_by_what_it_costs_the_prediction() {
        let terms = RowLoss::for_recipe(&crate::config::Recipe::ranking(), term().norm);
        let combined = |logit: f32, pred: f32, q: f32, s: f32| {
            let out = Tensor::from_slice(&[logit, pred.ln_1p()]).reshape([1, 2]);
            let y = [crate::data::sealed_quality(q, s, 35.0).ln_1p()];
            terms
                .combined(&out, &Tensor::from_slice(&y), &Tensor::from_slice(&[s]))
                .double_value(&[])
        };
        // The exact prediction costs nothing: a full seal, and a half seal with its q_s.
        assert!(combined(20.0, 1.0, 1.0, 1.0) < 1e-6);
        assert!(combined(0.0, 3.0, 19.0, 0.5) < 1e-6);
        // A 1 N grasp predicted to seal with p̂ = 0.5: ln(19) − ln(2) squared.
        let half = combined(0.0, 1.0, 1.0, 1.0);
        assert!((half - (19f64.ln() - 2f64.ln()).powi(2)).abs() < 1e-3, "{half}");
        // The same seal error costs less where the sealed quality is worse anyway.
        assert!(combined(0.0, 20.0, 20.0, 1.0) < half / 10.0);
    }

    #[test]
    fn the_ranking_term_rewards_the_true_order_of_good_grasps() {
        let truth = [0.1, 0.5, 1.0, 2.0];
        let right = rank_loss(&truth, &truth);
        let reversed = rank_loss(&[2.0, 1.0, 0.5, 0.1], &truth);
        assert!(right < 0.1 && reversed > 3.0, "right {right}, reversed {reversed}");
        // Only the order counts, not the values.
        let shifted = rank_loss(&[0.2, 0.8, 1.6, 3.0], &truth);
        assert!(shifted < right, "a wider correct gap ranks better: {shifted} vs {right}");
    }

    /// A batch of rows with these true qualities (N; sealed when below F_N), each patch filled
    /// with its row number so a drawn row can be traced.
    fn batch(q: &[f32], first: usize) -> Batch {
        let norm = term().norm;
        Batch {
            x: (0..q.len()).flat_map(|i| [(first + i) as f32; PATCH_LEN]).collect(),
            y: q.iter().map(|&v| norm.target(v, if v < 35.0 { 1.0 } else { 0.0 })).collect(),
            s: q.iter().map(|&v| if v < 35.0 { 1.0 } else { 0.0 }).collect(),
        }
    }

    #[test]
    fn the_ranking_pool_keeps_good_rows_and_draws_them_reproducibly() {
        let norm = term().norm;
        let mut pool = RankPool::new(2, 7, 3);
        let mut b = batch(&[0.1, 5.0, 1.9, 35.0], 0);
        assert_eq!(pool.extend(&mut b), 0, "an empty pool adds nothing");
        pool.offer(&b, 4, &norm);
        assert_eq!(pool.y.len(), 2, "only the rows below {RANK_POOL_BELOW} N");
        let mut off = RankPool::new(0, 7, 3);
        off.offer(&b, 4, &norm);
        assert!(off.y.is_empty(), "a pool that is off keeps nothing");
        assert_eq!((pool.x[0], pool.x[PATCH_LEN]), (0.0, 2.0));
        let mut b = batch(&[3.0], 4);
        assert_eq!(pool.extend(&mut b), 2);
        assert_eq!((b.y.len(), b.s.len(), b.x.len()), (3, 3, 3 * PATCH_LEN));
        // Rows appended by `extend` are not offered back: only the batch's own rows count.
        pool.offer(&b, 1, &norm);
        assert_eq!(pool.y.len(), 2);
        // The same seed and epoch draw the same rows; another epoch its own.
        let draws = |epoch| {
            let mut p = RankPool::new(2, 7, epoch);
            p.offer(&batch(&(0..64).map(|i| i as f32 * 0.01).collect::<Vec<_>>(), 0), 64, &norm);
            let mut b = batch(&[], 0);
            (0..8).for_each(|_| {
                p.extend(&mut b);
            });
            b.x.iter().step_by(PATCH_LEN).copied().collect::<Vec<_>>()
        };
        assert_eq!(draws(3), draws(3));
        assert_ne!(draws(3), draws(4));
        // Full, the pool replaces its oldest row.
        let mut pool = RankPool::new(1, 0, 1);
        pool.offer(&batch(&vec![0.5; RANK_POOL_ROWS + 1], 0), RANK_POOL_ROWS + 1, &norm);
        assert_eq!(pool.y.len(), RANK_POOL_ROWS);
        assert_eq!(pool.x[0], RANK_POOL_ROWS as f32, "slot 0 holds the newest row");
    }

    #[test]
    fn the_ranking_term_ignores_ties_and_pairs_of_poor_grasps() {
        // Every true quality at or above `below` (N): no pair counts, whatever the prediction.
        assert_eq!(rank_loss(&[30.0, 6.0, 20.0], &[6.0, 10.0, 20.0]), 0.0);
        // Within MARGIN of each other in ln(1 + q): a tie.
        assert_eq!(rank_loss(&[1.0, 0.0], &[0.50, 0.52]), 0.0);
        // An unsealed row (s = 0) is F_N whatever its quality output says.
        let out = Tensor::from_slice(&[20.0f32, 0.0, -20.0, 0.0]).reshape([2, 2]);
        let y = Tensor::from_slice(&[0.1f32.ln_1p(), 0.0]);
        let s = Tensor::from_slice(&[1.0f32, 0.0]);
        let l = term().loss(&out, &y, &s).double_value(&[]);
        assert!(l < 1e-3, "the sealed row already ranks ahead: {l}");
    }
}
