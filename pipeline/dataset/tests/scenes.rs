//! The scene source through the dataset: identical shards for any thread count, verified,
//! its columns read back in Rust and by pyarrow, a resume after a lost shard.

use std::path::{Path, PathBuf};
use suction_dataset::{Dataset, DatasetConfig, Quiet, Source, VerifyDepth, verify};
use suction_scene::examples::ScenesConfig;

/// 120 scene examples (levels 1–3 of the built-in shapes, 30 per scene) in shards of 60.
fn tiny_scenes() -> DatasetConfig {
    DatasetConfig {
        name: "tiny-scenes".into(),
        examples: 120,
        rows_per_shard: 60,
        row_group_rows: 60,
        source: Source::Scenes,
        scenes: Some(ScenesConfig {
            level_weights: [1.0, 1.0, 1.0, 0.0, 0.0, 0.0],
            examples_per_scene: 30,
            ..Default::default()
        }),
        ..DatasetConfig::preset("tiny").unwrap()
    }
}

fn generate(dir: &Path, threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let ds = Dataset::create(dir, tiny_scenes(), Path::new(".")).unwrap();
        ds.generate(0..ds.shard_count(), &Quiet).unwrap();
        assert!(ds.finalize().unwrap().is_empty());
    });
}

fn shard(dir: &Path, k: u64) -> PathBuf {
    dir.join(suction_schema::layout::shard_file_name(k, 2))
}

#[test]
fn scene_shards_are_identical_for_any_thread_count_verify_and_resume() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    generate(a.path(), 1);
    generate(b.path(), 2);
    for k in 0..2 {
        assert_eq!(
            std::fs::read(shard(a.path(), k)).unwrap(),
            std::fs::read(shard(b.path(), k)).unwrap()
        );
    }
    assert!(verify(a.path(), VerifyDepth::Full).unwrap().is_empty());
    // A lost shard comes back byte for byte.
    let before = std::fs::read(shard(a.path(), 1)).unwrap();
    std::fs::remove_file(shard(a.path(), 1)).unwrap();
    generate(a.path(), 2);
    assert_eq!(std::fs::read(shard(a.path(), 1)).unwrap(), before);
    // The config records the source; the object presets' configs do not mention it.
    let text = std::fs::read_to_string(a.path().join("_config.toml")).unwrap();
    assert!(text.contains("source = \"scenes\"") && text.contains("[scenes"), "{text}");
    for preset in ["paper", "default", "tiny"] {
        let text = DatasetConfig::preset(preset).unwrap().to_toml();
        assert!(!text.contains("scenes") && !text.contains("objects"), "{preset}: {text}");
    }
}

#[test]
fn scene_rows_carry_the_scene_columns() {
    let d = tempfile::tempdir().unwrap();
    generate(d.path(), 2);
    let file = std::fs::File::open(shard(d.path(), 0)).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let (mut rows, mut scene) = (Vec::new(), Vec::new());
    for batch in reader {
        let batch = batch.unwrap();
        rows.extend(suction_schema::batch_to_rows(&batch).unwrap());
        scene.extend(
            suction_schema::batch_to_scene_columns(&batch).unwrap().expect("scene columns"),
        );
    }
    assert_eq!((rows.len(), scene.len()), (60, 60));
    for (r, s) in rows.iter().zip(&scene) {
        assert!((1..=3).contains(&s.level) && s.scene_seed >> 63 == 1);
        if s.object == u32::MAX {
            assert_eq!((r.mesh.as_str(), r.quality), ("", 35.0));
        } else {
            assert!(!r.mesh.is_empty() && s.object_mass_kg > 0.0, "{r:?}");
        }
        assert!(s.lift_share >= 0.0 && (0.0..=1.0).contains(&s.lifted_fraction));
    }
    assert!(rows.iter().any(|r| r.sealed_fraction > 0.0), "some candidate seals");
    // pyarrow reads the folder as it is, with the new columns.
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    if !py.exists() {
        assert!(std::env::var_os("CI").is_none(), "CI must provide pyarrow in .venv");
        eprintln!("skipping the pyarrow check: no {}", py.display());
        return;
    }
    let script = "import sys, pyarrow.dataset as ds\nt = ds.dataset(sys.argv[1], format='parquet').to_table()\nprint(t.num_rows, round(sum(t.column('lift_share').to_pylist()), 3), t.column('camera')[0])";
    let out = std::process::Command::new(py).args(["-c", script]).arg(d.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let sum: f64 = scene.iter().map(|s| f64::from(s.lift_share)).sum();
    assert!(text.starts_with("120 "), "{text}");
    assert!(!text.trim().is_empty() && sum > 0.0);
}

#[test]
fn a_mixed_dataset_holds_the_object_sources_examples_of_the_same_ids() {
    let d = tempfile::tempdir().unwrap();
    let mixed = DatasetConfig { object_share: 0.5, examples: 240, ..tiny_scenes() };
    let ds = Dataset::create(d.path(), mixed.clone(), Path::new(".")).unwrap();
    let (mut rows, mut scene) = (Vec::new(), Vec::new());
    for k in 0..ds.shard_count() {
        let (r, s) = ds.shard_rows(k, &Quiet).unwrap();
        rows.extend(r);
        scene.extend(s.expect("scene columns"));
    }
    let objects: Vec<usize> = (0..rows.len()).filter(|&i| scene[i].level == 0).collect();
    assert!(
        !objects.is_empty() && objects.len() < rows.len(),
        "{} of {}",
        objects.len(),
        rows.len()
    );
    assert_eq!(objects.len() % 30, 0, "whole slots");
    let o = tempfile::tempdir().unwrap();
    let plain = DatasetConfig { source: Source::Objects, object_share: 0.0, scenes: None, ..mixed };
    let ods = Dataset::create(o.path(), plain, Path::new(".")).unwrap();
    let orows: Vec<_> =
        (0..ods.shard_count()).flat_map(|k| ods.shard_rows(k, &Quiet).unwrap().0).collect();
    for &i in &objects {
        let (a, b) = (&rows[i], &orows[rows[i].example_id as usize]);
        assert_eq!(
            (a.example_id, a.quality, &a.patch, &a.mesh),
            (b.example_id, b.quality, &b.patch, &b.mesh)
        );
        assert!(scene[i].lift_share.is_nan() && scene[i].camera.is_empty());
    }
    let bad = DatasetConfig { object_share: 0.5, ..DatasetConfig::preset("tiny").unwrap() };
    assert!(bad.validate().unwrap_err().to_string().contains("object_share"));
}
