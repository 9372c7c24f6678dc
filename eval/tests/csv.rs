//! Every CSV the toolkit writes, read back by pandas (the project's `.venv`, or
//! `SUCTION_PYTHON`): a run's `metrics.csv`, `suction-train evaluate --predictions`,
//! `suction-train score`, the picking benchmark's `summary.csv` and the ranking study's
//! `scenes.csv` and `candidates.csv`. (The sweep's CSVs are read in `sweep.rs`.)

mod common;

use common::pandas_reads;
use suction_eval::study::{Scenes, picking, ranking};
use suction_picking::PlannerKind;
use suction_train::config::DeviceChoice;

#[test]
fn every_csv_of_training_evaluation_picking_and_ranking_reads_in_pandas() {
    let data = suction_dataset::testing::tiny_dataset(4_000);
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut cfg = suction_train::TrainConfig::preset("tiny").unwrap();
    cfg.epochs = 2;
    let card = suction_train::train(&cfg, &data, &run, Default::default(), |_| {})
        .unwrap()
        .expect("finished");
    let metrics = run.join("metrics.csv");
    let ev = suction_train::evaluation::evaluate_run(
        &run,
        &data,
        suction_train::data::Rows::Test,
        0,
        tch::Device::Cpu,
        None,
        false,
        true,
    )
    .unwrap();
    let predictions = dir.path().join("predictions.csv");
    ev.write_predictions(&predictions).unwrap();
    let shard = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "parquet"))
        .unwrap();
    let scored = dir.path().join("scored.csv");
    let n =
        suction_train::evaluation::score_shard(&run, &shard, &scored, tch::Device::Cpu).unwrap();

    let scenes = Scenes {
        levels: vec![1],
        per_level: 1,
        seed: 3,
        typical_meshes: "absent".into(),
        objects: suction_mesh::split::Half::Benchmark,
        premise: true,
    };
    let new = picking::NewPicking {
        scenes: scenes.clone(),
        planners: vec![PlannerKind::PlaneFit, PlannerKind::CnnbCl],
        all_planners: false,
        model: Some(run.clone()),
        episode: None,
    };
    let bench_dir = dir.path().join("picking");
    let bench = picking::bench(&bench_dir, Some(&new), &mut |_| {}).unwrap();
    picking::run(&bench, picking::Work::All, DeviceChoice::Cpu, &mut |_| {}).unwrap();
    let study = ranking::RankingStudy {
        model: run.clone(),
        out: bench_dir.clone(),
        scenes,
        candidates: true,
        device: DeviceChoice::Cpu,
        robust_offset_mm: 0.0,
        oracles_mm: Some(1.0),
    };
    ranking::run(&study, &mut |_| {}).unwrap();
    // The oracle rows: the exact label ranks itself perfectly wherever a scene has enough
    // sealing candidates to rank.
    let rows = std::fs::read_to_string(bench_dir.join("ranking/scenes.csv")).unwrap();
    let oracle: Vec<&str> = rows.lines().filter(|l| l.contains(",oracle,")).collect();
    assert_eq!(oracle.len(), 1, "{rows}");
    let spearman = oracle[0].split(',').nth(5).unwrap();
    assert!(spearman.is_empty() || spearman == "1.0000", "{spearman}");
    assert!(rows.contains(",oracle-robust-1mm,"), "{rows}");
    // Against the robust label: its own folder, saying so; the exact-label study stays.
    let robust = ranking::RankingStudy {
        robust_offset_mm: 1.0,
        candidates: false,
        oracles_mm: None,
        ..study
    };
    ranking::run(&robust, &mut |_| {}).unwrap();
    let text = std::fs::read_to_string(bench_dir.join("ranking-robust/index.md")).unwrap();
    assert!(text.contains("four points 1 mm from it"), "{text}");
    let exact = std::fs::read_to_string(bench_dir.join("ranking/index.md")).unwrap();
    assert!(exact.contains("each labelled by the metric on the true scene"), "{exact}");
    // Each object of the scenes gets a row under "By object", the scorers as columns.
    let by_object = exact.split("## By object").nth(1).expect("a By object section");
    assert!(by_object.contains("| object | scenes | sealing candidates |"), "{by_object}");
    let object_rows =
        by_object.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| object")).count();
    assert!(object_rows >= 1, "{by_object}");
    assert!(!text.contains("each labelled by the metric on"), "{text}");
    // The tiny preset trains on every built-in shape, so the benchmark's objects are seen.
    let summary = std::fs::read_to_string(bench_dir.join("summary.csv")).unwrap();
    assert!(summary.lines().skip(1).all(|l| l.split(',').nth(2) == Some("seen")), "{summary}");
    let candidates = std::fs::read(bench_dir.join("ranking/camera.f32")).unwrap().len() / (363 * 4);
    pandas_reads(&[
        (&metrics, card.epochs as usize, &["epoch", "validation_loss", "spearman_sealed"]),
        (&predictions, ev.metrics.rows as usize, &["row", "quality", "prediction", "plane_fit"]),
        (&scored, n, &["example_id", "quality", "predicted"]),
        (&bench_dir.join("summary.csv"), 2, &["level", "planner", "objects", "ci_low_pct"]),
        (&bench_dir.join("premise.csv"), 6, &["object", "poses", "passes", "failing_rule"]),
        (&bench_dir.join("ranking/scenes.csv"), 5, &["scorer", "sealed_spearman", "pick_regret"]),
        (
            &bench_dir.join("ranking/candidates.csv"),
            candidates,
            &["object", "label", "sealed_fraction"],
        ),
    ]);
}
