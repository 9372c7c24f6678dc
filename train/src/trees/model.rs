//! A fitted pair of tree models (a seal classifier and a sealed-quality regressor), their mix
//! with the network's predictions, and their file (`trees.json`).

use super::features::{FEATURES, feature_columns, feature_rows};
use crate::TrainError;
use crate::config::TreeSettings;
use crate::data::{Examples, seal_probability, sealed_quality};
use forust_ml::gradientbooster::GrowPolicy;
use forust_ml::objective::ObjectiveType;
use forust_ml::{GradientBooster, Matrix};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The file in a run folder that holds a model's trees.
pub const TREES_FILE: &str = "trees.json";

/// What `trees.json` says it is (checked on load).
const FORMAT: &str = "suction-trees/1";

/// The serialised form (`trees.json`).
#[derive(Serialize, Deserialize)]
struct TreesFile {
    format: String,
    settings: TreeSettings,
    /// `F_N` of the training data (N): what a leak costs.
    f_n: f32,
    /// The dataset the trees were fitted on.
    dataset: String,
    /// SHA-256 of its manifest.
    dataset_manifest_sha256: String,
    seal: GradientBooster,
    quality: GradientBooster,
}

/// A fitted pair of tree models (seal classifier, sealed-quality regressor).
pub struct Trees {
    file: TreesFile,
    /// `file.seal` and `file.quality` laid out for scoring ([`Flat`]).
    flat: [Flat; 2],
}

/// A booster's trees laid out for scoring a batch, with the booster's own arithmetic.
///
/// forust's `predict` walks its 80-byte nodes one tree at a time, handing every tree's rows
/// to rayon and collecting them into a vector of its own: with the `default` preset's 2 × 150
/// trees of up to 255 leaves (paths of up to 32 splits), the trees added 70–80 ms to the
/// scoring of a 2,000-candidate plan. Here a node is 16 bytes in one array, each rayon task
/// walks every tree over a block of rows that stays in cache, and eight rows walk a tree side
/// by side without a branch per step (a leaf is its own child, so a row that has reached one
/// stays there until the slowest of the eight has), so that their loads overlap and no
/// mispredicted branch stalls them.
///
/// A row's sum is the booster's to the last bit (tested): its base score, then each tree's
/// leaf (`f32` widened) in the trees' order, with the same comparisons. forust compares the
/// feature widened to `f64` with its `f64` split (`v < split` goes left); for an `f32` value
/// that is exactly `v < t` with `t` the smallest `f32` not below the split, which is what a
/// node keeps. A row with a missing value (a NaN; the features never are one, proptested in
/// `features`) is scored by forust itself, which sends it down the missing branches.
struct Flat {
    base_score: f64,
    /// Each tree's root in `nodes`.
    roots: Vec<u32>,
    nodes: Vec<FlatNode>,
    /// The leaf value of each node of `nodes` (0 for a split).
    leaves: Vec<f32>,
}

/// A split, or a leaf: then both children are the node itself and the threshold is never
/// reached (+∞), so that a walk that reached it stays.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct FlatNode {
    /// The row goes right when its feature is at least this.
    threshold: f32,
    feature: u32,
    left: u32,
    right: u32,
}

/// Rows one rayon task scores through every tree.
const FLAT_BLOCK: usize = 64;

/// Rows that walk a tree side by side.
const LANES: usize = 8;

/// The smallest `f32` `t` with `t as f64 >= split`: for every `f32` `v`, `(v as f64) < split`
/// exactly when `v < t` (an `f32` below `t` is below the split, or `t` would not be the
/// smallest).
fn f32_threshold(split: f64) -> f32 {
    let t = split as f32; // round to nearest: at most one step either side
    if f64::from(t) >= split { t } else { t.next_up() }
}

impl Flat {
    fn new(b: &GradientBooster) -> Self {
        let trees = &b.trees[..b.prediction_iteration.unwrap_or(b.trees.len()).min(b.trees.len())];
        let (mut roots, mut nodes, mut leaves) = (Vec::with_capacity(trees.len()), vec![], vec![]);
        for t in trees {
            let at = nodes.len() as u32;
            roots.push(at);
            for (i, n) in t.nodes.iter().enumerate() {
                let me = at + i as u32;
                nodes.push(if n.is_leaf {
                    FlatNode { threshold: f32::INFINITY, feature: 0, left: me, right: me }
                } else {
                    FlatNode {
                        threshold: f32_threshold(n.split_value),
                        feature: n.split_feature as u32,
                        left: at + n.left_child as u32,
                        right: at + n.right_child as u32,
                    }
                });
                leaves.push(if n.is_leaf { n.weight_value } else { 0.0 });
            }
        }
        Self { base_score: b.base_score, roots, nodes, leaves }
    }

    /// The sums of `rows` (none with a missing value) through every tree.
    fn predict_block(&self, rows: &[[f32; FEATURES]]) -> Vec<f64> {
        let mut sum = vec![self.base_score; rows.len()];
        for &root in &self.roots {
            for (sums, rows) in sum.chunks_mut(LANES).zip(rows.chunks(LANES)) {
                let mut at = [root; LANES];
                loop {
                    let mut moved = false;
                    for (a, row) in at.iter_mut().zip(rows) {
                        let n = self.nodes[*a as usize];
                        let next =
                            if row[n.feature as usize] < n.threshold { n.left } else { n.right };
                        moved |= next != *a;
                        *a = next;
                    }
                    if !moved {
                        break;
                    }
                }
                for (s, &a) in sums.iter_mut().zip(&at) {
                    *s += f64::from(self.leaves[a as usize]);
                }
            }
        }
        sum
    }

    /// The booster `b` (this layout's source) scores `rows`: each row is scored here unless
    /// it holds a missing value, which only `b` knows how to send down.
    fn predict(&self, b: &GradientBooster, rows: &[[f32; FEATURES]]) -> Vec<f64> {
        use rayon::prelude::*;
        rows.par_chunks(FLAT_BLOCK)
            .flat_map_iter(|block| {
                // The missing value is NaN (`Trees::fit`; `Trees::load` checks).
                if !block.iter().flatten().any(|v| v.is_nan()) {
                    return self.predict_block(block);
                }
                block
                    .iter()
                    .map(|r| {
                        let cols: Vec<f64> = r.iter().map(|&v| f64::from(v)).collect();
                        b.predict(&Matrix::new(&cols, 1, FEATURES), false)[0]
                    })
                    .collect()
            })
            .collect()
    }
}

/// Refuses trees that would send a row outside its tree or back up it, read a feature the
/// patch does not have, or take another missing value than NaN (a damaged or foreign
/// `trees.json`), before [`Flat`] walks them.
fn check_nodes(b: &GradientBooster) -> Result<(), String> {
    // forust panics on a NaN feature when its missing value is a number; `Trees::fit` never
    // sets one.
    if !b.missing.is_nan() {
        return Err(format!("missing value {} (trees are fitted with NaN)", b.missing));
    }
    for (t, tree) in b.trees.iter().enumerate() {
        let n = tree.nodes.len();
        if n == 0 {
            return Err(format!("tree {t} has no node"));
        }
        for (i, node) in tree.nodes.iter().enumerate() {
            if node.is_leaf {
                continue;
            }
            if node.split_feature >= FEATURES {
                return Err(format!(
                    "tree {t}, node {i}: splits on feature {} of {FEATURES}",
                    node.split_feature
                ));
            }
            // forust numbers a node's children after it: a walk always ends.
            if [node.left_child, node.right_child, node.missing_node]
                .iter()
                .any(|&c| c <= i || c >= n)
            {
                return Err(format!(
                    "tree {t}, node {i}: a child outside nodes {} to {} of the tree",
                    i + 1,
                    n - 1
                ));
            }
        }
    }
    Ok(())
}

fn booster(objective: ObjectiveType, s: &TreeSettings, min_leaf_weight: f32) -> GradientBooster {
    let mut b = GradientBooster::default()
        .set_objective_type(objective)
        .set_iterations(s.iterations)
        .set_learning_rate(s.learning_rate)
        .set_max_leaves(s.max_leaves)
        .set_max_depth(32)
        .set_min_leaf_weight(min_leaf_weight)
        .set_colsample_bytree(0.8)
        .set_seed(0)
        .set_allow_missing_splits(false);
    b.grow_policy = GrowPolicy::LossGuide;
    b
}

fn forust_error(what: &str, e: forust_ml::errors::ForustError) -> TrainError {
    TrainError::Trees(format!("{what}: {e}"))
}

impl Trees {
    /// Fits both models on the rows `ex` (every row; pick them beforehand) whose labels were
    /// made with normal force `f_n` (N).
    pub fn fit(
        ex: &Examples,
        f_n: f32,
        settings: TreeSettings,
        dataset: String,
        dataset_manifest_sha256: String,
    ) -> Result<Self, TrainError> {
        settings.validate()?;
        let (cols, n) = feature_columns(&ex.patches);
        let x = Matrix::new(&cols, n, FEATURES);
        let s: Vec<f64> = ex.sealed_fraction.iter().map(|&v| v as f64).collect();
        // The logistic loss's hessian is p(1 − p) ≤ 1/4 per row; the squared loss's is 1.
        let mut seal = booster(ObjectiveType::LogLoss, &settings, 5.0);
        seal.fit(&x, &s, &vec![1.0; n], None)
            .map_err(|e| forust_error("fitting the seal trees", e))?;
        let sealing: Vec<usize> = (0..n).filter(|&i| s[i] > 0.0).collect();
        if sealing.len() < 2 {
            return Err(TrainError::Trees(format!(
                "{} of {n} training rows seal: too few to fit the quality trees",
                sealing.len()
            )));
        }
        let mut qcols = Vec::with_capacity(sealing.len() * FEATURES);
        for j in 0..FEATURES {
            qcols.extend(sealing.iter().map(|&i| cols[j * n + i]));
        }
        let xq = Matrix::new(&qcols, sealing.len(), FEATURES);
        let yq: Vec<f64> = sealing
            .iter()
            .map(|&i| (sealed_quality(ex.quality[i], ex.sealed_fraction[i], f_n) as f64).ln_1p())
            .collect();
        let wq: Vec<f64> = sealing.iter().map(|&i| s[i]).collect();
        let mut quality = booster(ObjectiveType::SquaredLoss, &settings, 50.0);
        quality
            .fit(&xq, &yq, &wq, None)
            .map_err(|e| forust_error("fitting the quality trees", e))?;
        let format = FORMAT.into();
        Ok(Self::new(TreesFile {
            format,
            settings,
            f_n,
            dataset,
            dataset_manifest_sha256,
            seal,
            quality,
        }))
    }

    fn new(file: TreesFile) -> Self {
        let flat = [Flat::new(&file.seal), Flat::new(&file.quality)];
        Self { file, flat }
    }

    /// The settings they were fitted with.
    pub fn settings(&self) -> &TreeSettings {
        &self.file.settings
    }

    /// Changes the CNN's weight in [`Trees::mix`].
    pub fn set_weight(&mut self, weight: f32) -> Result<(), TrainError> {
        let s = TreeSettings { weight, ..self.file.settings.clone() };
        s.validate()?;
        self.file.settings = s;
        Ok(())
    }

    /// The dataset the trees were fitted on.
    pub fn dataset(&self) -> &str {
        &self.file.dataset
    }

    /// Predicted quality (N) and seal probability of each flattened raw patch.
    pub fn predict(&self, patches: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let rows = feature_rows(patches);
        let logit = self.flat[0].predict(&self.file.seal, &rows);
        let q_s = self.flat[1].predict(&self.file.quality, &rows);
        let f_n = self.file.f_n;
        logit
            .iter()
            .zip(&q_s)
            .map(|(&l, &y)| {
                let p = seal_probability(l as f32);
                let q = (y as f32).exp_m1().clamp(0.0, f_n);
                ((1.0 - p) * f_n + p * q, p)
            })
            .unzip()
    }

    /// Mixes the CNN's (calibrated) predictions `pred` (N) and seal probabilities `seal` of the
    /// same patches with the trees': `exp(w ln(1 + q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, and
    /// `w p_cnn + (1 − w) p_trees`.
    pub fn mix(&self, patches: &[f32], pred: &mut [f32], seal: Option<&mut Vec<f32>>) {
        let w = self.file.settings.weight;
        if w >= 1.0 {
            return;
        }
        let (q, p) = self.predict(patches);
        for (c, t) in pred.iter_mut().zip(&q) {
            *c = (w * c.max(0.0).ln_1p() + (1.0 - w) * t.max(0.0).ln_1p()).exp_m1();
        }
        if let Some(seal) = seal {
            for (c, t) in seal.iter_mut().zip(&p) {
                *c = w * *c + (1.0 - w) * t;
            }
        }
    }

    /// Writes `path` (JSON; through a temporary file).
    pub fn save(&self, path: &Path) -> Result<(), TrainError> {
        let bytes = serde_json::to_vec(&self.file)
            .map_err(|source| TrainError::Json { path: path.into(), source })?;
        suction_schema::write_atomic(path, &bytes).map_err(|e| TrainError::io(path, e))
    }

    /// Reads trees written by [`Trees::save`].
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
        let file: TreesFile = serde_json::from_slice(&text)
            .map_err(|source| TrainError::Json { path: path.into(), source })?;
        if file.format != FORMAT {
            return Err(TrainError::Trees(format!(
                "{}: format {:?}, expected {FORMAT:?}",
                path.display(),
                file.format
            )));
        }
        file.settings.validate()?;
        for (name, b) in [("seal", &file.seal), ("quality", &file.quality)] {
            check_nodes(b).map_err(|why| {
                TrainError::Trees(format!("{}: the {name} trees: {why}", path.display()))
            })?;
        }
        Ok(Self::new(file))
    }

    /// Loads `run/trees.json` if the run folder has one.
    pub fn load_from_run(run: &Path) -> Result<Option<Self>, TrainError> {
        let path = run.join(TREES_FILE);
        if path.exists() { Self::load(&path).map(Some) } else { Ok(None) }
    }
}

/// The trees alone as a planner's scorer (for comparisons: `suction-eval ranking`); the
/// model's `Scorer` mixes them with the network instead.
impl suction_plan::score::Scorer for Trees {
    fn name(&self) -> String {
        "trees alone".into()
    }

    fn score(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<Vec<f32>, suction_plan::PlanError> {
        Ok(self.predict(patches).0)
    }

    fn score_with_seal(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), suction_plan::PlanError> {
        let (q, p) = self.predict(patches);
        Ok((q, Some(p)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::features::tests::patch;
    use super::*;
    use suction_schema::PATCH_LEN;

    /// Rows whose label follows the plane's tilt: sealed below 0.4, the quality rising with it.
    fn tilted_rows(n: usize) -> Examples {
        let mut ex = Examples::default();
        for i in 0..n {
            let t = (i % 97) as f32 / 97.0 * 0.8;
            let phase = (i % 13) as f32 / 13.0;
            let p = patch(10.0, |gx, gy| t * (gx * phase.cos() + gy * phase.sin()));
            let sealed = if t < 0.4 { 1.0 } else { 0.0 };
            ex.patches.extend_from_slice(&p);
            ex.quality.push(if sealed > 0.0 { 10.0 * t } else { 35.0 });
            ex.sealed_fraction.push(sealed);
            ex.radius_mm.push(10.0);
            ex.table_mm.push(-100.0);
        }
        ex
    }

    fn small() -> TreeSettings {
        TreeSettings { rows: 100, iterations: 30, learning_rate: 0.3, max_leaves: 8, weight: 0.5 }
    }

    #[test]
    fn trees_learn_a_tilt_rule_and_survive_a_round_trip() {
        let ex = tilted_rows(600);
        let trees = Trees::fit(&ex, 35.0, small(), "d".into(), "sha".into()).unwrap();
        let (q, p) = trees.predict(&ex.patches);
        let wrong =
            (0..ex.len()).filter(|&i| (p[i] > 0.5) != (ex.sealed_fraction[i] > 0.5)).count();
        assert!(wrong < 12, "{wrong} of 600 seal calls wrong");
        let sealed_err: f32 = (0..ex.len())
            .filter(|&i| ex.sealed_fraction[i] > 0.0)
            .map(|i| (q[i] - ex.quality[i]).abs())
            .fold(0.0, f32::max);
        assert!(sealed_err < 2.0, "largest error on sealed rows {sealed_err} N");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(TREES_FILE);
        trees.save(&path).unwrap();
        let back = Trees::load(&path).unwrap();
        assert_eq!(back.predict(&ex.patches), (q, p));
        assert_eq!(back.settings(), &small());
    }

    #[test]
    fn the_flat_trees_predict_what_the_booster_predicts_to_the_last_bit() {
        // Labels the tilt rule does not explain, so that the trees branch deeply.
        let mut ex = tilted_rows(800);
        for i in 0..ex.len() {
            ex.sealed_fraction[i] = ((i * 31) % 3) as f32 / 2.0;
            ex.quality[i] = ((i * 7919) % 35) as f32;
        }
        let settings = TreeSettings { max_leaves: 32, ..small() };
        let trees = Trees::fit(&ex, 35.0, settings, "d".into(), "s".into()).unwrap();
        // Other patches than the fitted ones: bumps and tilts the fit never saw.
        let mut patches = Vec::new();
        for i in 0..300 {
            let (a, b) = ((i % 17) as f32 / 17.0, (i % 7) as f32 / 7.0);
            patches
                .extend(patch(10.0, |gx, gy| a * gx - b * gy + 0.3 * (gx * gy * (i as f32)).sin()));
        }
        let (cols, n) = feature_columns(&patches);
        let x = Matrix::new(&cols, n, FEATURES);
        let rows = feature_rows(&patches);
        for (b, flat) in [&trees.file.seal, &trees.file.quality].into_iter().zip(&trees.flat) {
            assert!(b.trees.iter().any(|t| t.nodes.len() >= 5), "the trees must branch");
            let want: Vec<u64> = b.predict(&x, true).iter().map(|v| v.to_bits()).collect();
            let got: Vec<u64> = flat.predict(b, &rows).iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, want);
        }
        // Split values that fall between two `f32`s and on one: the node's threshold sends
        // every `f32` the way the `f64` comparison does.
        for split in [0.1f64, -0.3, 1.0 / 3.0, 0.5, 0.0, 1e-40, -1e300, 1e300] {
            let t = f32_threshold(split);
            for v in [t.next_down(), t, t.next_up(), split as f32] {
                assert_eq!(f64::from(v) < split, v < t, "split {split}, value {v}");
            }
        }
        // A row holding a NaN goes down the booster's missing branches.
        let mut odd = rows.clone();
        odd[3][5] = f32::NAN;
        odd[200][30] = f32::NAN;
        let mut cols: Vec<f64> = vec![0.0; odd.len() * FEATURES];
        for (i, r) in odd.iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                cols[j * odd.len() + i] = f64::from(*v);
            }
        }
        let x = Matrix::new(&cols, odd.len(), FEATURES);
        for (b, flat) in [&trees.file.seal, &trees.file.quality].into_iter().zip(&trees.flat) {
            let want: Vec<u64> = b.predict(&x, true).iter().map(|v| v.to_bits()).collect();
            let got: Vec<u64> = flat.predict(b, &odd).iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn the_fit_does_not_depend_on_the_thread_count() {
        let ex = tilted_rows(300);
        let fit = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let t = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
                serde_json::to_string(&t.file).unwrap()
            })
        };
        assert_eq!(fit(1), fit(3));
    }

    #[test]
    fn the_mix_is_a_weighted_mean_on_the_log_scale() {
        let ex = tilted_rows(300);
        let mut trees = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
        let (tq, tp) = trees.predict(&ex.patches[..PATCH_LEN]);
        let (mut pred, mut seal) = (vec![3.0f32], vec![0.9f32]);
        trees.mix(&ex.patches[..PATCH_LEN], &mut pred, Some(&mut seal));
        let want = (0.5 * 4f32.ln() + 0.5 * tq[0].ln_1p()).exp_m1();
        assert!((pred[0] - want).abs() < 1e-4, "{} against {want}", pred[0]);
        assert!((seal[0] - (0.45 + 0.5 * tp[0])).abs() < 1e-6);
        trees.set_weight(1.0).unwrap();
        let mut same = vec![3.0f32];
        trees.mix(&ex.patches[..PATCH_LEN], &mut same, None);
        assert_eq!(same, [3.0]);
        assert!(trees.set_weight(1.5).is_err());
    }

    #[test]
    fn a_file_of_another_format_is_refused_by_name() {
        let ex = tilted_rows(200);
        let mut trees = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
        trees.file.format = "something/9".into();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(TREES_FILE);
        trees.save(&path).unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("trees.json") && err.contains("something/9"), "{err}");
        trees.file.format = FORMAT.into();
        let node = trees.file.seal.trees[0].nodes.iter_mut().find(|n| !n.is_leaf).unwrap();
        node.split_feature = FEATURES + 2;
        trees.save(&path).unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("trees.json") && err.contains("seal trees"), "{err}");
        let mut trees = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
        trees.file.quality.missing = 0.0;
        trees.save(&path).unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("quality trees") && err.contains("missing value 0"), "{err}");
        std::fs::write(&path, b"{not json").unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("trees.json"), "{err}");
    }
}
