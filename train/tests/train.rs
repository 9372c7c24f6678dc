//! The model's shapes and sizes, one optimisation step, training on a tiny dataset, and
//! resume after a stop.

use std::path::Path;
use std::sync::OnceLock;
use suction_train::config::{Readout, Recipe};
use suction_train::input::apply_symmetry;
use suction_train::model::{GraspNet, READOUT_SUMMARIES, parameter_count, patch_summaries};
use suction_train::{ModelConfig, TrainConfig, TrainOptions, train};
use tch::nn::{Module, VarStore};
use tch::{Device, Kind, Tensor};

/// Parameters of the architecture, counted by hand from the layer list in `model.rs`.
fn expected_parameters(c: i64, k: i64, u: i64) -> i64 {
    let conv = |i: i64, o: i64, k: i64| i * o * k * k + o;
    let mut n = conv(3, 16 * c, k)
        + conv(16 * c, 16 * c, k)
        + conv(16 * c, 32 * c, k)
        + conv(16 * c, 32 * c, 1);
    n += (u - 1) * 2 * conv(32 * c, 32 * c, k);
    n += (32 * c * 32 * c * 3 + 32 * c) + (32 * c * 16 * c * 3 + 16 * c) + (16 * c + 1);
    n
}

#[test]
fn output_shape_and_parameter_counts() {
    for (c, k, u) in [(1, 3, 2), (2, 5, 2), (4, 3, 2), (1, 7, 3), (2, 3, 5)] {
        let vs = VarStore::new(Device::Cpu);
        let net = GraspNet::new(&vs.root(), &ModelConfig::new(c, k, u));
        let y = net.forward(&Tensor::randn([5, 3, 11, 11], (Kind::Float, Device::Cpu)));
        assert_eq!(y.size(), [5], "c={c} k={k} u={u}");
        assert_eq!(parameter_count(&vs), expected_parameters(c, k, u), "c={c} k={k} u={u}");
    }
    assert_eq!(expected_parameters(1, 3, 2), 31_121);
}

#[test]
fn the_flatten_readout_reads_every_position() {
    // The linear layer sees 16c features at each of the 31 positions the 1D reduction leaves,
    // instead of their mean: 30 × 16c more weights per output.
    for (c, outputs) in [(1, 1), (2, 2)] {
        let vs = VarStore::new(Device::Cpu);
        let cfg = ModelConfig { readout: Readout::Flatten, ..ModelConfig::new(c, 3, 2) };
        let net = GraspNet::with_outputs(&vs.root(), &cfg, outputs);
        let y = net.forward(&Tensor::randn([5, 3, 11, 11], (Kind::Float, Device::Cpu)));
        let shape: Vec<i64> = if outputs == 1 { vec![5] } else { vec![5, outputs] };
        assert_eq!(y.size(), shape, "c={c}");
        let mean_readout = expected_parameters(c, 3, 2) + (outputs - 1) * (16 * c + 1);
        assert_eq!(parameter_count(&vs), mean_readout + outputs * 30 * 16 * c, "c={c}");
    }
}

/// A raw patch on the ideal grid in cup radii (`r` = 1) with height `z(x, y)`.
fn grid_patch(z: impl Fn(f64, f64) -> f64) -> Vec<f32> {
    let mut p = vec![0f32; 363];
    for row in 0..11 {
        for col in 0..11 {
            let (x, y) = ((col as f64 - 5.0) / 5.0, (row as f64 - 5.0) / 5.0);
            p[row * 11 + col] = x as f32;
            p[121 + row * 11 + col] = y as f32;
            p[242 + row * 11 + col] = z(x, y) as f32;
        }
    }
    p
}

/// [`patch_summaries`] of raw patches, one `Vec` per patch.
fn summaries_of(patches: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let flat: Vec<f32> = patches.concat();
    let s = patch_summaries(&Tensor::from_slice(&flat).reshape([patches.len() as i64, 3, 11, 11]));
    (0..patches.len() as i64)
        .map(|i| (0..READOUT_SUMMARIES).map(|j| s.double_value(&[i, j]) as f32).collect())
        .collect()
}

#[test]
fn patch_summaries_read_a_plane_a_quadric_and_a_bump_under_the_lip() {
    let plane = summaries_of(&[grid_patch(|x, y| 0.3 * x - 0.1 * y + 0.2)])[0].clone();
    assert!((plane[0] - 0.1f32.sqrt()).abs() < 1e-4, "slope {}", plane[0]);
    for (j, v) in plane.iter().enumerate().take(7).skip(1) {
        assert!(v.abs() < 1e-3, "a plane leaves no residual: summary {j} = {v}");
    }
    assert!(plane[7] > 0.29 && plane[8] < -0.29 && plane[9] > 0.1, "{plane:?}");
    // A bowl: the plane leaves a residual, the quadratic none.
    let bowl = summaries_of(&[grid_patch(|x, y| 0.2 * (x * x + y * y))])[0].clone();
    assert!(bowl[0] < 1e-3 && bowl[1] > 0.01 && bowl[4] > 0.01, "{bowl:?}");
    assert!(bowl[5] < 1e-3 && bowl[6] < 1e-3, "{bowl:?}");
    // One raised cell on the ring (grid (5, 0), under the lip) against one at the centre.
    let bump = |row: usize, col: usize| {
        let mut p = grid_patch(|_, _| 0.0);
        p[242 + row * 11 + col] = 0.2;
        p
    };
    let s = summaries_of(&[bump(5, 0), bump(5, 5)]);
    assert!(s[0][2] > 0.15 && s[1][2] > 0.15, "{s:?}");
    assert!(s[0][4] > 0.15, "the ring's range sees the lip's bump: {:?}", s[0]);
    assert!(s[1][4] < 0.01, "and not the centre's: {:?}", s[1]);
}

#[test]
fn patch_summaries_are_invariant_under_the_patch_symmetries() {
    // A patch with no symmetry of its own: every summary must come out the same for each of
    // the 8 views augmentation and symmetric scoring use.
    let p = grid_patch(|x, y| 0.3 * x + 0.05 * y * y * y - 0.2 * x * y + 0.1 * (7.0 * x).sin());
    let views: Vec<Vec<f32>> = (0..8).map(|g| apply_symmetry(&p, g).to_vec()).collect();
    let s = summaries_of(&views);
    for (g, v) in s.iter().enumerate() {
        for j in 0..READOUT_SUMMARIES as usize {
            assert!(
                (v[j] - s[0][j]).abs() < 1e-5,
                "symmetry {g}, summary {j}: {v:?} vs {:?}",
                s[0]
            );
        }
    }
}

#[test]
fn the_summaries_add_their_weights_to_the_linear_layer() {
    for (c, outputs) in [(1, 1), (1, 2)] {
        let vs = VarStore::new(Device::Cpu);
        let cfg =
            ModelConfig { readout: Readout::Flatten, summaries: true, ..ModelConfig::new(c, 3, 2) };
        let net = GraspNet::with_outputs(&vs.root(), &cfg, outputs);
        let y = net.forward(&Tensor::randn([4, 3, 11, 11], (Kind::Float, Device::Cpu)));
        assert_eq!(y.size()[0], 4);
        let flatten =
            expected_parameters(c, 3, 2) + (outputs - 1) * (16 * c + 1) + outputs * 30 * 16 * c;
        assert_eq!(parameter_count(&vs), flatten + outputs * READOUT_SUMMARIES, "c={c}");
    }
}

#[test]
fn one_step_lowers_the_loss_on_a_fixed_batch() {
    tch::manual_seed(1);
    let vs = VarStore::new(Device::Cpu);
    let net = GraspNet::new(&vs.root(), &ModelConfig::new(1, 3, 2));
    let x = Tensor::randn([32, 3, 11, 11], (Kind::Float, Device::Cpu));
    let y = Tensor::randn([32], (Kind::Float, Device::Cpu));
    let mut params = vs.trainable_variables();
    let mut adam = suction_train::adam::Adam::new(&params, [0.9, 0.999]);
    let loss = |net: &GraspNet| net.forward(&x).mse_loss(&y, tch::Reduction::Mean);
    let before = loss(&net);
    before.backward();
    adam.step(&mut params, 1e-3);
    let after = tch::no_grad(|| loss(&net).double_value(&[]));
    assert!(after < before.double_value(&[]), "{after} >= {}", before.double_value(&[]));
}

fn dataset() -> &'static Path {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    DIR.get_or_init(|| suction_dataset::testing::tiny_dataset(4_000))
}

/// `suction-train evaluate` on the tiny dataset's test rows (up to `limit`, 0 all), with the
/// run's trees if `trees`, and with `--heads` if `heads`.
fn evaluate_test(
    run: &Path,
    limit: u64,
    heads: bool,
    trees: bool,
) -> suction_train::evaluation::Evaluation {
    suction_train::evaluation::evaluate_run(
        run,
        dataset(),
        suction_train::data::Rows::Test,
        limit,
        Device::Cpu,
        None,
        heads,
        trees,
    )
    .unwrap()
}

fn tiny() -> TrainConfig {
    TrainConfig { threads: 1, ..TrainConfig::preset("tiny").unwrap() }
}

#[test]
fn a_tiny_dataset_trains_clearly_better_than_the_mean() {
    let out = tempfile::tempdir().unwrap();
    let card =
        train(&tiny(), dataset(), out.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let m = &card.metrics;
    assert!(
        m.mse < 0.8 * m.mse_of_mean,
        "test MSE {} vs predicting the mean {}",
        m.mse,
        m.mse_of_mean
    );
    assert!(m.spearman > 0.2, "spearman {}", m.spearman);
    for f in [
        "model.safetensors",
        "model.json",
        "metrics.jsonl",
        "metrics.csv",
        "config.toml",
        "checkpoint/state.json",
    ] {
        assert!(out.path().join(f).exists(), "{f}");
    }
    let logs = suction_train::card::read_logs(out.path()).unwrap();
    let epochs: Vec<u32> = logs.iter().map(|e| e.epoch).collect();
    assert_eq!(epochs, (1..=tiny().epochs).collect::<Vec<_>>());
    assert!(logs.iter().all(|e| e.examples > 0 && e.examples_per_s > 0.0));
    // Every epoch's log has the sure pick of that epoch's (uncalibrated) predictions, checked.
    assert!(logs.iter().all(|e| e.metrics.sure_pick.as_ref().is_some_and(|p| {
        p.regret_at_1 >= 0.0 && p.checked.as_ref().is_some_and(|c| c.regret_at_1 >= 0.0)
    })));
    // The saved model scores the same as the trained one.
    let scorer = suction_train::Scorer::load(out.path(), Device::Cpu).unwrap();
    let shards = suction_train::data::ShardSet::open(dataset()).unwrap();
    let eval = suction_train::data::read_test(&shards.files, 0).unwrap();
    let pred = scorer.score(&eval.patches);
    let opts = tiny().eval_options(35.0);
    let again = suction_train::metrics::evaluate(&pred, &eval.truth(), &opts);
    assert_eq!(again.rows, m.rows);
    assert!((again.mse - m.mse).abs() < 1e-6 * m.mse.max(1.0));
    assert!((again.spearman_fully_sealed - m.spearman_fully_sealed).abs() < 1e-9);
    // The card's sure pick is the one of the saved model's scores and seal probabilities,
    // which come from the same pass as the scores.
    let (scored, seal) = scorer.score_with_seal(&eval.patches);
    assert_eq!(scored, pred);
    let seal = seal.expect("a seal head gives p̂");
    assert!(seal.iter().all(|p| (0.0..=1.0).contains(p)));
    // The card's check is the patch-metric baseline's score of each test row.
    let check =
        suction_train::baselines::baseline_scores("patch-metric", &eval, &shards.metric, 0.0);
    let sure =
        suction_train::metrics::sure_pick(&pred, &seal, check.as_deref(), &eval.truth(), &opts);
    assert_eq!(m.sure_pick.as_ref(), Some(&sure));
    let checked = sure.checked.as_ref().expect("the card checks the sure pick");
    assert!(checked.unchecked_groups <= m.groups && checked.catastrophic <= m.groups);
    assert!(sure.catastrophic <= m.groups && sure.best_ranked_catastrophic <= m.groups);
    // The head diagnostic recombines the heads exactly as the prediction does, and with the
    // true sealed share every row that never seals scores F_N: they separate from the rest.
    let heads = scorer.seal_heads(&eval.patches).expect("the tiny preset has a seal head");
    let norm = &scorer.card.normalization;
    let raw = scorer.score_uncalibrated(&eval.patches);
    for (&(p, y), r) in heads.iter().zip(&raw) {
        assert!((0.0..=1.0).contains(&p));
        assert!((norm.combine(p, y) - r).abs() < 1e-4 * r.abs().max(1.0));
    }
    let oracle = suction_train::evaluation::head_oracle(&heads, norm, &eval, &opts);
    assert_eq!(oracle.true_seal.rows, m.rows);
    assert!(oracle.true_seal.seal_auc > 0.99, "{}", oracle.true_seal.seal_auc);
    // `evaluate --heads --predictions` writes each row's seal probability beside its label and
    // prediction, row for row the seal head's.
    let ev = evaluate_test(out.path(), 0, true, true);
    // The per-object breakdown reads the shards' mesh column in the rows' order: every row
    // and every group's pick belongs to exactly one object, and the seal head's p̂ is there.
    let objects = &ev.objects;
    assert!(!objects.is_empty());
    assert_eq!(objects.iter().map(|o| o.rows).sum::<u64>(), ev.metrics.rows);
    assert_eq!(objects.iter().map(|o| o.picks).sum::<u64>(), ev.metrics.groups);
    assert!(objects.iter().all(|o| o.confident_leaking <= o.confident && !o.mesh.is_empty()));
    assert!(objects.iter().any(|o| o.confident_seal_probability.is_some()), "{objects:?}");
    assert_eq!(ev.metrics.sure_pick, m.sure_pick, "evaluate and the card agree on the sure pick");
    assert_eq!(card.objects, ev.objects, "the card's objects are evaluate's on the test split");
    let csv = out.path().join("predictions.csv");
    ev.write_predictions(&csv).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("row,quality,sealed_fraction,prediction,seal_probability,plane_fit,patch_metric")
    );
    let rows: Vec<Vec<f32>> =
        lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), heads.len());
    for (i, (r, &(p, _))) in rows.iter().zip(&heads).enumerate() {
        assert_eq!((r[0], r[1], r[3], r[4]), (i as f32, eval.quality[i], pred[i], p), "row {i}");
    }
    // The last two columns are the baselines' own scores of each row.
    for (col, name) in [(5, "plane-fit"), (6, "patch-metric")] {
        let scores = suction_train::baselines::baseline_scores(name, &eval, &shards.metric, 0.0)
            .expect("a known baseline");
        let written: Vec<f32> = rows.iter().map(|r| r[col]).collect();
        assert_eq!(written, scores, "{name}");
    }
    // Averaged over the 8 symmetries, the network's score of a patch is the mean of its 8
    // views' plain scores, and the same for every view: the averaged model is exactly
    // invariant. The calibration then maps that mean.
    let per = suction_schema::PATCH_LEN;
    let first = &eval.patches[..4 * per];
    let views: Vec<f32> = (0..8u8)
        .flat_map(|g| first.chunks_exact(per).flat_map(move |p| apply_symmetry(p, g)))
        .collect();
    let plain = scorer.score_uncalibrated(&views);
    let scorer = scorer.with_symmetries(8);
    let averaged = scorer.score_uncalibrated(&views);
    let calibrated = scorer.score(&views);
    let map = scorer.calibration().expect("the tiny preset calibrates");
    for i in 0..4 {
        let mean = (0..8).map(|g| plain[g * 4 + i]).sum::<f32>() / 8.0;
        for g in 0..8 {
            let a = averaged[g * 4 + i];
            assert!(
                (a - mean).abs() < 1e-3 * mean.abs().max(1.0),
                "row {i} view {g}: {a} vs {mean}"
            );
            assert_eq!(calibrated[g * 4 + i], map.apply(a), "row {i} view {g}");
        }
    }
    // The presets calibrate on the validation split, and the map (strictly rising) leaves
    // every ranking metric as the network's own predictions had it; the saved model above
    // scored through the same map.
    assert!(card.calibration.is_some(), "the tiny preset calibrates");
    let raw = card.uncalibrated.as_ref().expect("metrics before calibration");
    for (what, a, b) in [
        ("spearman", raw.spearman, m.spearman),
        ("sealed", raw.spearman_sealed, m.spearman_sealed),
        ("fully sealed", raw.spearman_fully_sealed, m.spearman_fully_sealed),
        ("top-10", raw.top10_precision, m.top10_precision),
        ("regret", raw.regret_at_1, m.regret_at_1),
        ("seal AUC", raw.seal_auc, m.seal_auc),
    ] {
        assert!((a - b).abs() < 1e-3, "{what}: {a} before calibration, {b} after");
    }
    // The card carries the planner metrics, the validation split, convergence and baselines.
    assert!(m.seal_auc > 0.7, "seal AUC {}", m.seal_auc);
    assert!(card.validation.is_some(), "validation metrics");
    assert!(!card.convergence.reason.is_empty());
    assert!((1..=card.epochs).contains(&card.best_epoch));
    let names: Vec<&str> = card.baselines.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["mean", "plane-fit", "patch-metric"]);
    for b in &card.baselines {
        assert_eq!(b.metrics.rows, m.rows, "{} on the same rows", b.name);
    }
    // The validation rows are training rows, never test rows, and never trained on.
    let val = suction_train::data::read_rows(
        &shards.files,
        suction_train::data::Rows::Validation { fraction: tiny().recipe.validation_fraction },
        0,
    )
    .unwrap();
    assert!(!val.is_empty());
}

#[test]
fn the_validation_split_is_carved_from_training_rows_by_id() {
    use suction_train::data::{Rows, is_validation, read_rows};
    let files = suction_train::data::ShardSet::open(dataset()).unwrap().files;
    let all = read_rows(&files, Rows::All, 0).unwrap().len();
    let test = read_rows(&files, Rows::Test, 0).unwrap().len();
    let val = read_rows(&files, Rows::Validation { fraction: 0.1 }, 0).unwrap().len();
    let train = read_rows(&files, Rows::Train { validation_fraction: 0.1 }, 0).unwrap().len();
    assert_eq!(test + val + train, all, "the three splits partition the rows");
    let share = val as f64 / (val + train) as f64;
    assert!((share - 0.1).abs() < 0.03, "validation share {share}");
    let hits = (0..100_000u64).filter(|&i| is_validation(i, 0.02)).count();
    assert!((1_700..2_300).contains(&hits), "{hits} of 100,000 at 2 %");
}

#[test]
fn resume_after_a_stop_gives_the_same_weights() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // With the ranking pool, whose draws must also continue exactly, and two data-parallel
    // workers (the path a CPU run takes by default on 2 cores).
    let cfg = TrainConfig {
        epochs: 3,
        workers: 2,
        recipe: Recipe { rank_pool: 8, ..tiny().recipe },
        ..tiny()
    };
    train(&cfg, dataset(), a.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let stopped = train(
        &cfg,
        dataset(),
        b.path(),
        TrainOptions { stop_after_epoch: Some(1), ..Default::default() },
        |_| {},
    )
    .unwrap();
    assert!(stopped.is_none());
    let e = train(&cfg, dataset(), b.path(), TrainOptions::default(), |_| {}).unwrap_err();
    assert!(e.to_string().contains("--resume"), "{e}");
    train(&cfg, dataset(), b.path(), TrainOptions { resume: true, ..Default::default() }, |_| {})
        .unwrap()
        .unwrap();
    assert_same_weights(a.path(), b.path(), "after resume");
    let log_a = std::fs::read_to_string(a.path().join("metrics.csv")).unwrap();
    let log_b = std::fs::read_to_string(b.path().join("metrics.csv")).unwrap();
    let strip = |s: &str| {
        s.lines()
            .map(|l| {
                let mut f: Vec<_> = l.split(',').collect();
                f.remove(5); // examples_per_s
                f.join(",")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&log_a), strip(&log_b), "metrics (throughput aside) match");
}

#[test]
fn a_classifier_beats_always_guessing_the_commonest_level() {
    let out = tempfile::tempdir().unwrap();
    let cfg = TrainConfig { class_thresholds: vec![3.0, 10.0], ..tiny() };
    assert_eq!(cfg.outputs(), 3);
    let card =
        train(&cfg, dataset(), out.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let eval = suction_train::data::read_test(
        &suction_train::data::ShardSet::open(dataset()).unwrap().files,
        0,
    )
    .unwrap();
    let levels: Vec<usize> = eval
        .quality
        .iter()
        .map(|&q| suction_train::config::quality_class(q, &cfg.class_thresholds))
        .collect();
    let commonest = (0..3)
        .map(|l| levels.iter().filter(|&&v| v == l).count() as f64 / levels.len() as f64)
        .fold(0.0, f64::max);
    let acc = card.metrics.accuracy.expect("a classifier reports accuracy");
    assert!(acc > commonest + 0.05, "accuracy {acc} vs commonest class {commonest}");
    // The saved classifier predicts levels, and the same ones.
    let scorer = suction_train::Scorer::load(out.path(), Device::Cpu).unwrap();
    assert!(scorer.is_classifier());
    let pred = scorer.score(&eval.patches);
    assert!(pred.iter().all(|&p| p == 0.0 || p == 1.0 || p == 2.0));
    let hits = pred.iter().zip(&levels).filter(|(p, l)| **p as usize == **l).count();
    assert!((hits as f64 / levels.len() as f64 - acc).abs() < 1e-9);
    // Regression configs keep their TOML unchanged (no empty thresholds written).
    assert!(!toml::to_string(&tiny()).unwrap().contains("class_thresholds"));
}

#[test]
fn the_ranking_term_is_checked_and_absent_from_older_configs() {
    let cfg = tiny();
    assert!(cfg.recipe.rank_weight > 0.0, "the presets rank");
    // A run folder's config written before the ranking term existed has no such field: it
    // reads back as weight 0, so the run resumes and scores as it was trained.
    let text = toml::to_string(&cfg).unwrap();
    let old: String =
        text.lines().filter(|l| !l.starts_with("rank_")).map(|l| format!("{l}\n")).collect();
    assert_ne!(old, text);
    let parsed: TrainConfig = toml::from_str(&old).unwrap();
    assert_eq!(parsed.recipe.rank_weight, 0.0);
    for (weight, below, field) in [
        (-1.0, 0.5, "recipe.rank_weight"),
        (f64::NAN, 0.5, "recipe.rank_weight"),
        (1.0, 0.0, "recipe.rank_below"),
    ] {
        let mut bad = tiny();
        bad.recipe.rank_weight = weight;
        bad.recipe.rank_below = below;
        assert_eq!(bad.validate().unwrap_err().field, field, "{weight} {below}");
    }
    // The ranking pool feeds the ranking term only, and draws at most a quarter of its rows.
    for (weight, pool) in [(0.0, 32), (1.0, suction_train::config::RANK_POOL_ROWS / 4 + 1)] {
        let mut bad = tiny();
        bad.recipe.rank_weight = weight;
        bad.recipe.rank_pool = pool;
        assert_eq!(bad.validate().unwrap_err().field, "recipe.rank_pool", "{weight} {pool}");
    }
    assert!(!text.contains("rank_pool"), "a config without the pool does not write it");
}

/// Asserts that the run folders `a` and `b` saved the same weights, tensor by tensor.
fn assert_same_weights(a: &Path, b: &Path, what: &str) {
    let wa = Tensor::read_safetensors(a.join("model.safetensors")).unwrap();
    let wb = Tensor::read_safetensors(b.join("model.safetensors")).unwrap();
    assert_eq!(wa.len(), wb.len());
    for (name, t) in &wa {
        let u = &wb.iter().find(|(n, _)| n == name).unwrap().1;
        assert!(t.equal(u), "{name} differs {what}");
    }
}

/// Copies the run folder `from` (files and the checkpoint folder) to `to`.
fn copy_run(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_run(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

#[test]
fn a_model_scores_over_its_recipes_symmetries_everywhere() {
    let (one, four, refit) =
        (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = TrainConfig { epochs: 2, ..tiny() };
    let mut cfg4 = cfg.clone();
    cfg4.recipe.score_symmetries = 4;
    train(&cfg, dataset(), one.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let card4 =
        train(&cfg4, dataset(), four.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    // The loaded model scores as its recipe says, and its card's test metrics are that
    // scoring's: the final report, `evaluate`, the planner and the benchmark agree.
    let scorer = suction_train::Scorer::load(four.path(), Device::Cpu).unwrap();
    assert_eq!(scorer.symmetries(), 4);
    assert_eq!(suction_train::Scorer::load(one.path(), Device::Cpu).unwrap().symmetries(), 1);
    let shards = suction_train::data::ShardSet::open(dataset()).unwrap();
    let eval = suction_train::data::read_test(&shards.files, 0).unwrap();
    let opts = cfg4.eval_options(35.0);
    let m = suction_train::metrics::evaluate(&scorer.score(&eval.patches), &eval.truth(), &opts);
    assert!((m.mse - card4.metrics.mse).abs() < 1e-6 * m.mse.max(1.0), "{m:?}");
    assert_eq!(m.top10_precision, card4.metrics.top10_precision);
    // So is its sure pick: p̂ is averaged over the same 4 views as the score.
    let (s4, p4) = scorer.score_with_seal(&eval.patches);
    let p4 = p4.expect("a seal head");
    let check =
        suction_train::baselines::baseline_scores("patch-metric", &eval, &shards.metric, 0.0);
    let sure = suction_train::metrics::sure_pick(&s4, &p4, check.as_deref(), &eval.truth(), &opts);
    assert_eq!(card4.metrics.sure_pick, Some(sure));
    let one_view = scorer.with_symmetries(1);
    assert_ne!(one_view.score_with_seal(&eval.patches).1, Some(p4), "p̂ of one view differs");
    let m1 = suction_train::metrics::evaluate(&one_view.score(&eval.patches), &eval.truth(), &opts);
    assert_ne!(m1.mse, m.mse, "one view and four score differently");
    // Training is the same whatever the model scores with; so a finished run copied, its
    // config set to 4 views and resumed, re-does only the final report, and gives the model
    // trained with 4 views from the start.
    copy_run(one.path(), refit.path());
    let cfg_path = refit.path().join("config.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg4).unwrap()).unwrap();
    let again = train(
        &cfg4,
        dataset(),
        refit.path(),
        TrainOptions { resume: true, ..Default::default() },
        |_| {},
    )
    .unwrap()
    .unwrap();
    assert_eq!(again.metrics.mse, card4.metrics.mse);
    assert_eq!(again.calibration, card4.calibration);
    assert_same_weights(four.path(), refit.path(), "between the re-finalised and the 4-view run");
}

#[test]
fn trees_fitted_beside_a_model_are_mixed_into_every_score_and_can_be_left_out() {
    let run = tempfile::tempdir().unwrap();
    let cfg = TrainConfig { epochs: 1, ..tiny() };
    train(&cfg, dataset(), run.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let shards = suction_train::data::ShardSet::open(dataset()).unwrap();
    let test = suction_train::data::read_test(&shards.files, 0).unwrap();
    let alone = suction_train::Scorer::load(run.path(), Device::Cpu).unwrap();
    assert_eq!(alone.trees_weight(), None);
    let (cnn, cnn_seal) = alone.score_with_seal(&test.patches);

    let settings =
        suction_train::trees::TreeSettings { rows: 1_000, iterations: 20, ..Default::default() };
    // Only on the model's own training data.
    let other = suction_dataset::testing::tiny_dataset(600);
    let err = suction_train::run::fit_for_run(run.path(), &other, settings.clone())
        .err()
        .expect("another dataset is refused")
        .to_string();
    assert!(err.contains("is not the dataset"), "{err}");
    assert!(!run.path().join(suction_train::trees::TREES_FILE).exists());

    let trees = suction_train::run::fit_for_run(run.path(), dataset(), settings).unwrap();
    assert_eq!(trees.settings().weight, 0.8);
    let (tq, tp) = trees.predict(&test.patches);
    let mixed = suction_train::Scorer::load(run.path(), Device::Cpu).unwrap();
    assert_eq!(mixed.trees_weight(), Some(0.8));
    let (score, seal) = mixed.score_with_seal(&test.patches);
    let seal = seal.expect("a seal head");
    for i in 0..test.len() {
        let want = (0.8 * cnn[i].max(0.0).ln_1p() + 0.2 * tq[i].ln_1p()).exp_m1();
        assert!(
            (score[i] - want).abs() <= 1e-4 * want.max(1.0),
            "row {i}: {} against {want}",
            score[i]
        );
        let p = 0.8 * cnn_seal.as_ref().unwrap()[i] + 0.2 * tp[i];
        assert!((seal[i] - p).abs() < 1e-5);
    }
    assert_eq!(mixed.without_trees().score(&test.patches), cnn);
    let network = suction_train::Scorer::load_network(run.path(), Device::Cpu).unwrap();
    assert_eq!((network.trees_weight(), network.score(&test.patches)), (None, cnn.clone()));

    // `evaluate` scores the mix and the network alone beside it; `--no-trees` the network.
    let eval = |trees| evaluate_test(run.path(), 0, false, trees);
    let (with, without) = (eval(true), eval(false));
    assert_eq!(with.trees_weight, Some(0.8));
    assert_eq!(without.trees_weight, None);
    assert!(without.without_trees.is_none());
    let alone_metrics = with.without_trees.as_ref().expect("the network alone beside the mix");
    assert_eq!(alone_metrics.mse, without.metrics.mse);
    assert_ne!(with.metrics.mse, without.metrics.mse);
}

#[test]
fn a_config_with_trees_fits_them_after_the_network_and_records_the_mix_in_the_card() {
    let run = tempfile::tempdir().unwrap();
    let settings =
        suction_train::trees::TreeSettings { rows: 1_000, iterations: 20, ..Default::default() };
    let cfg = TrainConfig { epochs: 2, trees: Some(settings), ..tiny() };
    // Stopped before the end: no final model, so no trees either.
    let opts = |resume| TrainOptions { resume, stop_after_epoch: Some(1), progress: false };
    assert!(train(&cfg, dataset(), run.path(), opts(false), |_| {}).unwrap().is_none());
    let trees_file = run.path().join(suction_train::trees::TREES_FILE);
    assert!(!trees_file.exists());
    // Resumed to the end: the network's card, then the trees and the mix's metrics in it.
    let card = train(&cfg, dataset(), run.path(), opts(true), |_| {}).unwrap().unwrap();
    assert!(trees_file.exists());
    let mix = card.trees.as_ref().expect("the mix in the card");
    assert_eq!(mix.weight, 0.8);
    assert_eq!(
        suction_train::ModelCard::read(run.path()).unwrap().trees.unwrap().metrics,
        mix.metrics
    );
    // The card's two rows are what scoring the run's test rows gives, with and without them.
    let ev = evaluate_test(run.path(), cfg.eval_examples, false, true);
    assert_eq!(ev.trees_weight, Some(0.8));
    assert_eq!(ev.metrics.mse, mix.metrics.mse);
    assert_eq!(ev.without_trees.unwrap().mse, card.metrics.mse);
    assert_ne!(mix.metrics.mse, card.metrics.mse);
    // The config the run folder records says so, and reads back as itself.
    let saved = std::fs::read_to_string(run.path().join("config.toml")).unwrap();
    assert!(saved.contains("[trees]"), "{saved}");
    assert_eq!(toml::from_str::<TrainConfig>(&saved).unwrap(), cfg);
    // Trees only mix into a regressor's scores.
    let classifier = TrainConfig { class_thresholds: vec![3.0], ..cfg };
    let err = classifier.validate().unwrap_err().to_string();
    assert!(err.contains("trees"), "{err}");
}

#[test]
fn tipped_scene_rows_are_learnt_as_unsealed_and_a_scene_shard_without_tips_is_refused() {
    use suction_train::data::{Labels, Rows, ShardSet, for_each_labelled_row};
    // Piles of the built-in shapes, where some candidates tip the object they land on.
    let mut cfg = suction_dataset::DatasetConfig::preset("scenes").unwrap();
    cfg.name = "tiny-piles".into();
    cfg.meshes = suction_dataset::DatasetConfig::preset("tiny").unwrap().meshes;
    (cfg.examples, cfg.rows_per_shard, cfg.row_group_rows) = (120, 120, 120);
    let scenes = cfg.scenes.as_mut().unwrap();
    (scenes.level_weights, scenes.examples_per_scene) = ([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 60);
    let shards = ShardSet::open(&suction_dataset::testing::cached_dataset(cfg)).unwrap();
    let f_n = shards.metric.normal_force() as f32;
    let rows = |file: &Path, labels| {
        let mut out = Vec::new();
        for_each_labelled_row(file, Rows::All, labels, |r| {
            out.push((r.tips, r.quality, r.sealed_fraction));
            true
        })
        .map(|_| out)
    };
    let file = &shards.files[0];
    let (stored, learnt) =
        (rows(file, Labels::Metric).unwrap(), rows(file, Labels::TippedUnsealed { f_n }).unwrap());
    assert!(stored.iter().any(|r| r.0 && r.2 > 0.0), "no sealed candidate tips: {stored:?}");
    for (s, l) in stored.iter().zip(&learnt) {
        assert_eq!(s.0, l.0);
        assert_eq!((l.1, l.2), if s.0 { (f_n, 0.0) } else { (s.1, s.2) }, "{s:?} → {l:?}");
    }
    // The same shard as a scene dataset made before the column: refused, naming the file.
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        std::fs::File::open(file).unwrap(),
    )
    .unwrap()
    .build()
    .unwrap();
    let older = tempfile::tempdir().unwrap().keep().join("older.parquet");
    let mut writer = None;
    for batch in reader {
        let mut b = batch.unwrap();
        b.remove_column(b.schema().index_of(suction_schema::scene_col::TIPS).unwrap());
        let w = writer.get_or_insert_with(|| {
            parquet::arrow::ArrowWriter::try_new(
                std::fs::File::create(&older).unwrap(),
                b.schema(),
                None,
            )
            .unwrap()
        });
        w.write(&b).unwrap();
    }
    writer.unwrap().close().unwrap();
    let e = rows(&older, Labels::TippedUnsealed { f_n }).unwrap_err().to_string();
    assert!(e.contains("older.parquet") && e.contains("tips"), "{e}");
    assert_eq!(rows(&older, Labels::Metric).unwrap().len(), stored.len());
}

#[test]
fn an_ensemble_scores_the_mean_of_its_members_and_refuses_a_member_trained_again() {
    let (a, b, ens) =
        (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = TrainConfig { epochs: 2, ..tiny() };
    train(&cfg, dataset(), a.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let other = TrainConfig { seed: cfg.seed + 1, ..cfg.clone() };
    train(&other, dataset(), b.path(), TrainOptions::default(), |_| {}).unwrap().unwrap();
    let dir = ens.path().join("ens");
    let runs = [a.path().to_path_buf(), b.path().to_path_buf()];
    let file = suction_train::ensemble::create(&dir, &runs).unwrap();
    assert!(file.members.iter().all(|m| m.run.starts_with("..")), "relative: {file:?}");

    let shards = suction_train::data::ShardSet::open(dataset()).unwrap();
    let eval = suction_train::data::read_test(&shards.files, 0).unwrap();
    let one = |p: &Path| suction_train::Scorer::load(p, Device::Cpu).unwrap();
    let (sa, pa) = one(a.path()).score_with_seal(&eval.patches);
    let (sb, pb) = one(b.path()).score_with_seal(&eval.patches);
    assert_ne!(sa, sb, "two seeds must score differently, or the test tests nothing");
    let ensemble = one(&dir);
    assert_eq!(ensemble.members(), 2);
    let (s, p) = ensemble.score_with_seal(&eval.patches);
    for (i, v) in s.iter().enumerate() {
        assert!((v - 0.5 * (sa[i] + sb[i])).abs() < 1e-5, "row {i}: {v} vs {} {}", sa[i], sb[i]);
    }
    let (p, pa, pb) = (p.unwrap(), pa.unwrap(), pb.unwrap());
    assert!(p.iter().zip(pa.iter().zip(&pb)).all(|(v, (x, y))| (v - 0.5 * (x + y)).abs() < 1e-6));

    // `evaluate` scores it as a whole.
    let ev = evaluate_test(&dir, 0, true, true);
    assert_eq!(ev.members, 2);
    assert!(ev.uncalibrated.is_none() && ev.heads.is_none());
    let direct = suction_train::metrics::evaluate(&s, &eval.truth(), &cfg.eval_options(35.0));
    assert!((ev.metrics.mse - direct.mse).abs() < 1e-6 * direct.mse.max(1.0));
    assert!(ev.report(dataset()).contains("ensemble of 2"));

    // A member trained again (here: given the other's weights) is refused by name, and an
    // ensemble is no member.
    std::fs::copy(a.path().join("model.safetensors"), b.path().join("model.safetensors")).unwrap();
    let e = suction_train::Scorer::load(&dir, Device::Cpu).err().unwrap().to_string();
    assert!(e.contains("weights changed") && e.contains("ens"), "{e}");
    let nested =
        suction_train::ensemble::create(&ens.path().join("x"), &[dir.clone(), runs[0].clone()]);
    assert!(nested.unwrap_err().to_string().contains("an ensemble itself"), "a nested ensemble");
}

#[test]
fn robust_labels_replace_the_metrics_on_scene_rows_and_a_shard_without_them_is_refused() {
    use suction_train::data::{Labels, Rows, ShardSet, for_each_labelled_row};
    let mut cfg = suction_dataset::DatasetConfig::preset("scenes").unwrap();
    cfg.name = "tiny-robust".into();
    cfg.meshes = suction_dataset::DatasetConfig::preset("tiny").unwrap().meshes;
    (cfg.examples, cfg.rows_per_shard, cfg.row_group_rows) = (120, 120, 120);
    let scenes = cfg.scenes.as_mut().unwrap();
    (scenes.level_weights, scenes.examples_per_scene) = ([1.0, 0.0, 1.0, 0.0, 0.0, 0.0], 60);
    scenes.robust_offset_mm = 0.0;
    let plain = ShardSet::open(&suction_dataset::testing::cached_dataset(cfg.clone())).unwrap();
    cfg.scenes.as_mut().unwrap().robust_offset_mm = 1.0;
    cfg.name = "tiny-robust-on".into();
    let robust = ShardSet::open(&suction_dataset::testing::cached_dataset(cfg)).unwrap();
    let rows = |file: &Path, labels| {
        let mut out = Vec::new();
        for_each_labelled_row(file, Rows::All, labels, |r| {
            out.push((r.quality, r.sealed_fraction));
            true
        })
        .map(|_| out)
    };
    let (stored, learnt) = (
        rows(&robust.files[0], Labels::Metric).unwrap(),
        rows(&robust.files[0], Labels::Robust).unwrap(),
    );
    // The metric's columns are those of the dataset made without the offset.
    assert_eq!(stored, rows(&plain.files[0], Labels::Metric).unwrap());
    use suction_schema::scene_col::{ROBUST_QUALITY, ROBUST_SEALED_FRACTION};
    let mut columns = Vec::new();
    let cols = [ROBUST_QUALITY, ROBUST_SEALED_FRACTION];
    for b in suction_schema::read::ShardReader::open(&robust.files[0], &cols, 2048).unwrap() {
        let b = b.unwrap();
        let (q, s) = (b.f32(ROBUST_QUALITY).unwrap(), b.f32(ROBUST_SEALED_FRACTION).unwrap());
        columns.extend(q.iter().copied().zip(s.iter().copied()));
    }
    assert_eq!(learnt, columns);
    assert!(stored.iter().zip(&learnt).any(|(s, l)| s != l), "some candidate lies near an edge");
    let e = rows(&plain.files[0], Labels::Robust).unwrap_err().to_string();
    assert!(e.contains("robust_offset_mm") && e.contains(".parquet"), "{e}");
    // The recipe asks for one label.
    let mut t = tiny();
    (t.recipe.robust_labels, t.recipe.tipped_as_unsealed) = (true, true);
    assert!(t.validate().unwrap_err().to_string().contains("robust_labels"));
}
