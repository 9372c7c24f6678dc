//! A tiny sweep end to end (train, evaluate, report), resume of an interrupted sweep, refusal
//! to mix sweeps, the noise study's re-rendering on real shard rows, and the CLI.

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;
use suction_eval::sweep::MemberState;
use suction_eval::{Sweep, SweepConfig, report};

fn dataset() -> &'static Path {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    DIR.get_or_init(|| suction_dataset::testing::tiny_dataset(4_000))
}

fn tiny() -> SweepConfig {
    SweepConfig::preset("tiny").unwrap()
}

#[test]
fn a_tiny_sweep_trains_evaluates_and_reports() {
    let out = tempfile::tempdir().unwrap();
    let sweep = Sweep::create(out.path(), tiny(), dataset()).unwrap();
    let members = sweep.members();
    assert_eq!(
        members.iter().map(|m| m.id.as_str()).collect::<Vec<_>>(),
        ["c1-k3-u2", "c1-k3-u3", "classifier-c1-k3-u2"]
    );
    // The report refuses to run before the members are done, and names them.
    let e = report::write_report(&sweep).unwrap_err().to_string();
    assert!(e.contains("c1-k3-u2") && e.contains("classifier-c1-k3-u2"), "{e}");

    for (i, m) in members.iter().enumerate() {
        let r = sweep.run_member(i, None, false, |_| {}).unwrap().unwrap();
        assert_eq!(sweep.state(m), MemberState::Done);
        assert!(r.score_ms > 0.0 && r.parameters > 0 && r.eval_rows > 100);
        if r.classifier {
            let acc = r.metrics.accuracy.unwrap();
            assert!((0.0..=1.0).contains(&acc));
        } else {
            assert!(
                r.metrics.mse < r.metrics.mse_of_mean,
                "{}: mse {} vs predicting the mean {}",
                r.id,
                r.metrics.mse,
                r.metrics.mse_of_mean
            );
        }
    }
    let index = report::write_report(&sweep).unwrap();
    let md = std::fs::read_to_string(&index).unwrap();
    for section in [
        "## Baselines",
        "patch-metric",
        "plane-fit",
        "## Width × kernel (Fig. 9)",
        "## Depth (Table 1)",
        "## Noise robustness (Fig. 10)",
        "(Table 5)",
        "What this data shows",
        "```toml",
    ] {
        assert!(md.contains(section), "index.md lacks {section:?}");
    }
    assert!(md.contains(&sweep.data.manifest_sha256), "the dataset hash is recorded");
    assert!(md.contains(&tiny().train.schedule_text()), "the schedule the members used");
    // 6,000 examples per member against `make train`'s millions: the report says so.
    assert!(md.contains("**Short budget.** Each member saw at most 6000 training examples"));
    for png in ["fig9_width_kernel.png", "table1_depth.png", "fig10_noise.png"] {
        let bytes = std::fs::read(out.path().join(png)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{png} is a PNG");
        assert!(md.contains(png), "index.md shows {png}");
    }
    let csv = std::fs::read_to_string(out.path().join("members.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3);
    let noise_rows =
        std::fs::read_to_string(out.path().join("noise.csv")).unwrap().lines().count() - 1;
    let prediction_rows =
        std::fs::read_to_string(out.path().join("noise/predictions.csv")).unwrap().lines().count()
            - 1;
    common::pandas_reads(&[
        (
            &out.path().join("members.csv"),
            3,
            &["id", "width", "last_epoch_gain", "spearman_sealed"],
        ),
        (&out.path().join("noise.csv"), noise_rows, &["sigma", "spearman", "kendall_vs_reference"]),
        (
            &out.path().join("noise/predictions.csv"),
            prediction_rows,
            &["example_id", "sigma", "regression"],
        ),
    ]);
    // Every member's last-epoch validation gain, the number its "converged" cell is judged by.
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col =
        header.iter().position(|&h| h == "last_epoch_gain").expect("a last_epoch_gain column");
    assert_eq!(header[col - 1], "converged");
    for line in csv.lines().skip(1) {
        let gain: f64 = line.split(',').nth(col).unwrap().parse().unwrap();
        assert!(gain.is_finite() && gain != 0.0, "{line}");
    }
    assert!(md.contains("converged (last-epoch gain)"));
    // The planning figures carry their bootstrap interval, which brackets the mean.
    let at = |name: &str| header.iter().position(|&h| h == name).expect(name);
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        for (mean, lo, hi) in [
            ("top10_precision", "top10_ci90_lo", "top10_ci90_hi"),
            ("regret_at_1", "regret_at_1_ci90_lo", "regret_at_1_ci90_hi"),
        ] {
            let (m, l, h) = (v[at(mean)], v[at(lo)], v[at(hi)]);
            assert!(l <= m + 1e-9 && m <= h + 1e-9, "{mean}: {l} {m} {h} in {line}");
        }
    }
    assert!(md.contains("regret@1 (N) [90 % interval]"));
    // Members with a seal head carry the sure pick; a classifier has none (an empty cell).
    let (mut with, mut without) = (0, 0);
    for line in csv.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        let sure = cells[at("sure_pick_regret_at_1")];
        if cells[at("classifier")] == "true" {
            assert_eq!(sure, "", "{line}");
            without += 1;
            continue;
        }
        let v = |name: &str| cells[at(name)].parse::<f64>().unwrap();
        let (m, l, h) = (
            v("sure_pick_regret_at_1"),
            v("sure_pick_regret_at_1_ci90_lo"),
            v("sure_pick_regret_at_1_ci90_hi"),
        );
        assert!(l <= m + 1e-9 && m <= h + 1e-9 && m >= 0.0, "sure pick {l} {m} {h} in {line}");
        assert!(v("checked_sure_pick_regret_at_1") >= 0.0, "the checked sure pick in {line}");
        with += 1;
    }
    assert!(with > 0, "a regressor member has a sure pick");
    assert!(md.contains("regret@1 of the sure pick (N)") && md.contains("; checked "));
    assert!(md.contains("**The sure pick**") && md.contains("of the 2 members with a seal head"));
    assert_eq!(without, 1, "the classifier member");
    let noise = std::fs::read_to_string(out.path().join("noise.csv")).unwrap();
    assert_eq!(noise.lines().count(), 1 + tiny().noise.sigmas.len());
    // The reference σ compares with itself: no level changes, τ = 1, every top-k kept.
    let study: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("noise.json")).unwrap()).unwrap();
    let first = &study["sigmas"][0];
    assert_eq!(first["kendall_vs_reference"], 1.0);
    assert_eq!(first["top_k_kept"], 1.0);
    assert_eq!(first["class_changed"], 0.0);
    let n = study["grasps"].as_u64().unwrap();
    assert_eq!(n, tiny().noise.examples as u64);
    let preds = std::fs::read_to_string(out.path().join("noise/predictions.csv")).unwrap();
    assert_eq!(preds.lines().count() as u64, 1 + n * tiny().noise.sigmas.len() as u64);
}

#[test]
fn an_interrupted_sweep_resumes_without_retraining() {
    let out = tempfile::tempdir().unwrap();
    let cfg = SweepConfig {
        depth: suction_eval::config::DepthConfig { units: vec![], width: 1, kernel: 3 },
        ..tiny()
    };
    let sweep = Sweep::create(out.path(), cfg.clone(), dataset()).unwrap();
    let members = sweep.members();
    assert_eq!(members.len(), 2);
    // Member 0 finishes; member 1 is stopped after its first epoch (as if killed).
    sweep.run_member(0, None, false, |_| {}).unwrap().unwrap();
    assert!(sweep.run_member(1, Some(1), false, |_| {}).unwrap().is_none());
    assert_eq!(sweep.state(&members[1]), MemberState::Training(1));
    let model0 = sweep.member_dir(&members[0]).join("model.safetensors");
    let (bytes0, eval0) = (
        std::fs::read(&model0).unwrap(),
        std::fs::read(sweep.member_dir(&members[0]).join("eval.json")).unwrap(),
    );

    // A new process would open the folder: the same config continues it.
    let again = Sweep::create(out.path(), cfg, dataset()).unwrap();
    let mut lines = Vec::new();
    for i in 0..members.len() {
        again.run_member(i, None, false, |l| lines.push(l.to_string())).unwrap().unwrap();
    }
    assert!(lines.iter().any(|l| l.contains("c1-k3-u2: done, skipped")), "{lines:?}");
    assert!(lines.iter().any(|l| l.contains("resuming")), "{lines:?}");
    assert_eq!(std::fs::read(&model0).unwrap(), bytes0, "finished member not retrained");
    assert_eq!(
        std::fs::read(again.member_dir(&members[0]).join("eval.json")).unwrap(),
        eval0,
        "nor re-evaluated"
    );
    // The resumed member logged each epoch once.
    let log = std::fs::read_to_string(again.member_dir(&members[1]).join("metrics.jsonl")).unwrap();
    assert_eq!(log.lines().count(), tiny().train.epochs as usize);
    assert_eq!(Sweep::open(out.path()).unwrap().results().1, Vec::<String>::new());
}

#[test]
fn a_folder_holds_one_sweep() {
    let out = tempfile::tempdir().unwrap();
    Sweep::create(out.path(), tiny(), dataset()).unwrap();
    let mut other = tiny();
    other.noise.seed = 99;
    let e = Sweep::create(out.path(), other, dataset()).unwrap_err().to_string();
    assert!(e.contains("another config") && e.contains("hint"), "{e}");
    let missing = out.path().join("no-such-dataset");
    let e = Sweep::create(&tempfile::tempdir().unwrap().path().join("s"), tiny(), &missing)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no-such-dataset"), "{e}");
    let e = Sweep::open(&out.path().join("nothing")).unwrap_err().to_string();
    assert!(e.contains("sweep.toml") && e.contains("hint"), "{e}");
    let e = Sweep::open(out.path()).unwrap().run_member(7, None, false, |_| {}).unwrap_err();
    assert!(e.to_string().contains("out of range"), "{e}");
}

#[test]
fn stored_patches_are_re_rendered_exactly_from_their_rows() {
    let files = suction_train::data::ShardSet::open(dataset()).unwrap().files;
    let grasps = suction_eval::noise::read_test_grasps(&files, f32::INFINITY, 300).unwrap();
    assert_eq!(grasps.len(), 300);
    for g in &grasps {
        assert!(g.noise_sigma > 0.0);
        let again = g.with_noise(g.noise_sigma as f64, g.noise_seed);
        for (a, b) in again.iter().zip(&g.patch) {
            assert!((a - b).abs() < 1e-4, "example {}: {a} vs {b}", g.example_id);
        }
        // The clean patch keeps the grid: x and y channels are exact multiples of r/5.
        let clean = g.clean_patch();
        let step = g.radius_mm as f64 / 5.0;
        assert!((clean[0] + 5.0 * step).abs() < 1e-3, "x of the first cell");
    }
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_suction-eval")).args(args).output().unwrap()
}

#[test]
fn the_cli_writes_slurm_scripts_and_reports_status() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("sweep");
    let (d, s) = (dataset().to_str().unwrap(), dir.to_str().unwrap());
    let o = cli(&["slurm", "--preset", "tiny", "--data", d, "--out", s]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let array = std::fs::read_to_string(dir.join("slurm/members.sbatch")).unwrap();
    assert!(array.contains("#SBATCH --array=0-2%16"), "{array}");
    assert!(array.contains("member --out") && array.contains("$SLURM_ARRAY_TASK_ID"));
    let rep = std::fs::read_to_string(dir.join("slurm/report.sbatch")).unwrap();
    assert!(rep.contains("report --out"));
    let o = cli(&["status", "--out", s]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("c1-k3-u3") && text.contains("not started"), "{text}");
    // Bad input: a clear error naming the problem, exit code 1.
    let o = cli(&["sweep", "--preset", "huge", "--data", d, "--out", s]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown preset \"huge\""));
    let o = cli(&["report", "--out", s]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("members not finished"));
}
