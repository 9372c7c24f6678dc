//! End-to-end dataset throughput: generation + Parquet encoding + hashing, on all cores.
//!
//! `make bench-dataset`; `BENCH_DATASET_EXAMPLES` sets the examples per row (default 40,000).
//! Rows: the `default` preset (built-in meshes), the `paper` preset on the YCB meshes of
//! `../shared/meshes/ycb` when present, and the `scenes` preset (the scene source: rendered
//! scenes at Levels 1–6, the planner's candidates) on the built-in meshes and on YCB, each
//! also with the `scenes-mix` preset's robust labels (for their cost).

#![allow(clippy::print_stdout, missing_docs)]

use std::path::Path;
use std::time::Instant;
use suction_dataset::{Dataset, DatasetConfig, Quiet};

fn row(label: &str, mut cfg: DatasetConfig, n: u64) {
    cfg.examples = n;
    let dir = tempfile::tempdir().unwrap();
    let t_open = Instant::now();
    let ds = Dataset::create(dir.path(), cfg, Path::new(".")).unwrap();
    let open = t_open.elapsed().as_secs_f64();
    let t = Instant::now();
    let shards = ds.generate(0..ds.shard_count(), &Quiet).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let bytes: u64 = shards.iter().map(|s| s.bytes).sum();
    let rate = n as f64 / secs;
    println!(
        "| {label} | {n} | {secs:.1} | {rate:.0} | {:.2} | {:.0} | {:.1} | {open:.1} |",
        bytes as f64 / 1e6 / secs,
        bytes as f64 / n as f64,
        2.3e6 / rate / 60.0
    );
}

/// The scene rows of the `scenes-mix` preset: four more labels per candidate.
fn with_robust_labels(cfg: &DatasetConfig) -> DatasetConfig {
    let mut cfg = cfg.clone();
    cfg.scenes = DatasetConfig::preset("scenes-mix").unwrap().scenes;
    cfg
}

fn main() {
    let n: u64 =
        std::env::var("BENCH_DATASET_EXAMPLES").ok().and_then(|s| s.parse().ok()).unwrap_or(40_000);
    println!("suction-dataset end-to-end benchmark, {} threads", rayon::current_num_threads());
    println!(
        "(generation, Parquet encoding, SHA-256 and summaries; mesh loading is the separate last column)\n"
    );
    println!(
        "| dataset | examples | seconds | examples/s | MB/s | bytes/example | 2.3 M examples (min) | mesh loading (s) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    row("default (built-in meshes)", DatasetConfig::preset("default").unwrap(), n);
    let mut scenes = DatasetConfig::preset("scenes").unwrap();
    scenes.meshes = DatasetConfig::preset("default").unwrap().meshes;
    let robust = with_robust_labels(&scenes);
    row("scenes (built-in meshes)", scenes, n);
    row("scenes with robust labels (built-in meshes)", robust, n);
    let ycb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/meshes/ycb");
    if ycb.is_dir() {
        let mut cfg = DatasetConfig::preset("paper").unwrap();
        cfg.meshes.source = ycb.display().to_string();
        row("paper (30 YCB meshes)", cfg, n);
        let mut cfg = DatasetConfig::preset("scenes").unwrap();
        cfg.meshes.source = ycb.display().to_string();
        let robust = with_robust_labels(&cfg);
        row("scenes (30 YCB meshes)", cfg, n);
        row("scenes with robust labels (30 YCB meshes)", robust, n);
    } else {
        eprintln!("note: {} not found; the YCB row is skipped", ycb.display());
    }
}
