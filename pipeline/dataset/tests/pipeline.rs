//! A tiny dataset end to end: generation, determinism across thread counts, resume of
//! corrupt shards, refusal of a mixed folder, verification, and pyarrow reading the shards.

use std::path::{Path, PathBuf};
use suction_dataset::{
    Dataset, DatasetConfig, DatasetError, Manifest, Quiet, VerifyDepth, shard, verify,
};

fn tiny(examples: u64) -> DatasetConfig {
    DatasetConfig { examples, ..DatasetConfig::preset("tiny").unwrap() }
}

fn generate(dir: &Path, cfg: DatasetConfig, threads: usize) -> Manifest {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let ds = Dataset::create(dir, cfg, Path::new(".")).unwrap();
        ds.generate(0..ds.shard_count(), &Quiet).unwrap();
        assert!(ds.finalize().unwrap().is_empty());
    });
    serde_json::from_str(&std::fs::read_to_string(dir.join("_manifest.json")).unwrap()).unwrap()
}

fn shard_path(dir: &Path, m: &Manifest, k: usize) -> PathBuf {
    dir.join(&m.shards[k].file)
}

#[test]
fn shards_are_identical_for_any_thread_count_and_verify() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ma = generate(a.path(), tiny(2_500), 1);
    let mb = generate(b.path(), tiny(2_500), 2);
    assert_eq!(ma, mb);
    assert_eq!(ma.shards.len(), 3);
    assert_eq!(ma.shards.iter().map(|s| s.rows).collect::<Vec<_>>(), [1000, 1000, 500]);
    for s in &ma.shards {
        let x = std::fs::read(a.path().join(&s.file)).unwrap();
        assert_eq!(x, std::fs::read(b.path().join(&s.file)).unwrap(), "{}", s.file);
        assert!((s.bytes as f64) / (s.rows as f64) < 1600.0, "{} bytes per row", s.bytes / s.rows);
    }
    assert!(verify(a.path(), VerifyDepth::Full).unwrap().is_empty());
    // Rows come back as written, in order, with both splits present.
    let rows = shard::read_rows(&shard_path(a.path(), &ma, 1)).unwrap();
    assert_eq!(rows.len(), 1000);
    assert!(rows.iter().enumerate().all(|(i, r)| r.example_id == 1000 + i as u64 && r.shard == 1));
    let test = rows.iter().filter(|r| r.split == suction_schema::Split::Test).count();
    assert!((40..160).contains(&test), "{test} test rows of 1000 (expected about 9 %)");
}

#[test]
fn a_corrupt_or_missing_shard_is_regenerated_identically() {
    let d = tempfile::tempdir().unwrap();
    let m = generate(d.path(), tiny(2_500), 2);
    let original = std::fs::read(shard_path(d.path(), &m, 0)).unwrap();
    let mut bad = original.clone();
    bad[original.len() / 2] ^= 0xff;
    std::fs::write(shard_path(d.path(), &m, 0), &bad).unwrap();
    std::fs::remove_file(shard_path(d.path(), &m, 2)).unwrap();
    std::fs::write(d.path().join(format!(".{}.tmp-99999", m.shards[1].file)), b"partial").unwrap();
    let m2 = generate(d.path(), tiny(2_500), 2);
    assert_eq!(m, m2);
    assert_eq!(std::fs::read(shard_path(d.path(), &m, 0)).unwrap(), original);
    assert!(!d.path().join(format!(".{}.tmp-99999", m.shards[1].file)).exists());
}

#[test]
fn verify_names_truncated_altered_and_missing_shards() {
    let d = tempfile::tempdir().unwrap();
    let m = generate(d.path(), tiny(2_500), 2);
    let p0 = shard_path(d.path(), &m, 0);
    let bytes = std::fs::read(&p0).unwrap();
    std::fs::write(&p0, &bytes[..bytes.len() - 100]).unwrap();
    let p1 = shard_path(d.path(), &m, 1);
    let mut b1 = std::fs::read(&p1).unwrap();
    b1[100] ^= 1;
    std::fs::write(&p1, &b1).unwrap();
    std::fs::remove_file(shard_path(d.path(), &m, 2)).unwrap();
    let problems = verify(d.path(), VerifyDepth::Full).unwrap();
    let text = problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n");
    assert!(text.contains(&format!("{}: {} bytes", p0.display(), bytes.len() - 100)), "{text}");
    assert!(text.contains(&format!("{}: SHA-256", p1.display())), "{text}");
    assert!(
        text.contains(&format!("{}: missing", shard_path(d.path(), &m, 2).display())),
        "{text}"
    );
}

#[test]
fn a_folder_refuses_a_second_config() {
    let d = tempfile::tempdir().unwrap();
    generate(d.path(), tiny(1_000), 2);
    let other = DatasetConfig { seed: 1, ..tiny(1_000) };
    match Dataset::create(d.path(), other, Path::new(".")) {
        Err(DatasetError::Mismatch { what: "config", detail, .. }) => {
            assert!(detail.contains("seed = 0") && detail.contains("seed = 1"), "{detail}")
        }
        other => panic!("expected a config mismatch, got {:?}", other.err()),
    }
}

#[test]
fn holding_out_meshes_puts_whole_meshes_in_test() {
    let d = tempfile::tempdir().unwrap();
    let mut cfg = tiny(1_000);
    cfg.split.by = suction_dataset::SplitBy::Mesh;
    cfg.split.test_meshes = vec!["sphere_r40".into(), "box_60x60x60".into()];
    let m = generate(d.path(), cfg, 2);
    let rows = shard::read_rows(&shard_path(d.path(), &m, 0)).unwrap();
    for r in &rows {
        let held = r.mesh == "sphere_r40" || r.mesh == "box_60x60x60";
        assert_eq!(r.split == suction_schema::Split::Test, held, "{}", r.mesh);
    }
    assert!(m.meshes.iter().filter(|x| x.test).count() == 2);
}

/// The project's Python (the Makefile's `.venv`), or `SUCTION_PYTHON`.
fn python() -> Option<PathBuf> {
    let p = std::env::var_os("SUCTION_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python"));
    let ok = p.exists()
        && std::process::Command::new(&p)
            .args(["-c", "import pyarrow"])
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(p);
    }
    assert!(std::env::var_os("CI").is_none(), "CI must provide pyarrow in .venv (make venv)");
    eprintln!("skipping: no Python with pyarrow at {} (run `make venv`)", p.display());
    None
}

#[test]
fn pyarrow_reads_the_shards_as_the_rust_side_wrote_them() {
    let Some(py) = python() else { return };
    let d = tempfile::tempdir().unwrap();
    let m = generate(d.path(), tiny(1_500), 2);
    let rows = shard::read_rows(&shard_path(d.path(), &m, 1)).unwrap();
    let r = &rows[7];
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_shards.py");
    let out = std::process::Command::new(py).arg(script).arg(d.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["rows"], 1500);
    assert_eq!(v["schema_version"], "1");
    assert_eq!(v["row_1007"]["example_id"], r.example_id);
    assert_eq!(v["row_1007"]["mesh"], r.mesh.as_str());
    assert_eq!(v["row_1007"]["split"], r.split.as_str());
    assert_eq!(v["row_1007"]["noise_seed"], r.noise_seed);
    assert_eq!(v["row_1007"]["quality"].as_f64().unwrap(), r.quality as f64);
    assert_eq!(
        v["row_1007"]["patch_sum"].as_f64().unwrap() as f32,
        r.patch.iter().map(|&x| x as f64).sum::<f64>() as f32
    );
    assert_eq!(v["row_1007"]["pose_quat"][0].as_f64().unwrap(), r.pose_quat[0]);
    assert_eq!(v["patch_shape"], serde_json::json!([1500, 3, 11, 11]));
}

#[test]
fn first_layout_folders_are_read_refused_for_writing_and_migrated() {
    use suction_schema::layout;
    let d = tempfile::tempdir().unwrap();
    let m = generate(d.path(), tiny(1_500), 2);
    assert!(m.metric.is_some(), "the manifest records the label physics");
    assert!(verify(d.path(), VerifyDepth::Quick).unwrap().is_empty());
    // Turn it back into the first layout: side files without `_`, summaries beside the shards.
    for (new, old) in layout::LEGACY {
        std::fs::rename(d.path().join(new), d.path().join(old)).unwrap();
    }
    for s in &m.shards {
        std::fs::rename(
            layout::summary_path(d.path(), &s.file),
            d.path().join(format!("{}.json", s.file)),
        )
        .unwrap();
    }
    assert!(verify(d.path(), VerifyDepth::Full).unwrap().is_empty(), "readers take the old layout");
    let e = Dataset::create(d.path(), tiny(1_500), Path::new(".")).err().unwrap();
    assert!(
        matches!(e, DatasetError::Legacy { .. }) && e.to_string().contains("suction migrate"),
        "{e}"
    );
    assert_eq!(layout::migrate(d.path()).unwrap().len(), 3 + m.shards.len());
    assert!(verify(d.path(), VerifyDepth::Full).unwrap().is_empty());
    let ds = Dataset::create(d.path(), tiny(1_500), Path::new(".")).unwrap();
    assert!(ds.finalize().unwrap().is_empty(), "after migration the folder resumes as before");
}

#[test]
fn quick_verification_still_catches_a_truncated_shard() {
    let d = tempfile::tempdir().unwrap();
    let m = generate(d.path(), tiny(1_500), 2);
    let p = shard_path(d.path(), &m, 0);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let problems = verify(d.path(), VerifyDepth::Quick).unwrap();
    assert!(problems.iter().any(|x| x.path == p), "{problems:?}");
}
