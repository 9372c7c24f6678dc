//! A tiny finished dataset for tests, here and in the crates downstream (training, sweeps).
//! Not for production code: its functions panic on failure.
//!
//! Test runners such as nextest run every test in its own process, so a dataset kept in a
//! `OnceLock` would be generated once per test. This one is generated once per test binary
//! and kept on disk beside it (under `target/…/deps/suction-fixtures/`), keyed by the
//! binary's size and modification time (a rebuilt generator means a rebuilt binary, hence
//! a new dataset) and by the config. A file lock makes concurrent test processes wait for
//! the first; a dataset is reused only after [`crate::verify`] passes and its config is
//! the one asked for.

use crate::{Dataset, DatasetConfig, Quiet, VerifyDepth, read_config, verify};
use std::path::{Path, PathBuf};

/// The `tiny` preset with `examples` rows, generated and finalized: its folder. Panics with
/// a message on any failure (it is a test helper); the folder must be treated as read-only.
pub fn tiny_dataset(examples: u64) -> PathBuf {
    let cfg = DatasetConfig { examples, ..DatasetConfig::preset("tiny").expect("tiny preset") };
    cached_dataset(cfg)
}

/// `cfg` generated and finalized once per test binary: its folder (see the module docs).
pub fn cached_dataset(cfg: DatasetConfig) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let meta = std::fs::metadata(&exe).expect("the test binary's metadata");
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let key_text = format!("{}|{}|{mtime}|{}", exe.display(), meta.len(), cfg.to_toml());
    let key = &suction_schema::sha256_hex(key_text.as_bytes())[..16];
    let root = exe.parent().unwrap_or(Path::new(".")).join("suction-fixtures");
    std::fs::create_dir_all(&root).unwrap_or_else(|e| panic!("{}: {e}", root.display()));
    let dir = root.join(format!("{}-{key}", cfg.name));
    let lock_path = root.join(format!("{}-{key}.lock", cfg.name));
    let lock = std::fs::File::create(&lock_path)
        .unwrap_or_else(|e| panic!("{}: {e}", lock_path.display()));
    lock.lock().unwrap_or_else(|e| panic!("locking {}: {e}", lock_path.display()));
    if !reusable(&dir, &cfg) {
        let _ = std::fs::remove_dir_all(&dir);
        let tmp = root.join(format!(".{}-{key}.tmp-{}", cfg.name, std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        let ds = Dataset::create(&tmp, cfg, Path::new("."))
            .unwrap_or_else(|e| panic!("creating the test dataset: {e}"));
        ds.generate(0..ds.shard_count(), &Quiet)
            .unwrap_or_else(|e| panic!("generating the test dataset: {e}"));
        let problems = ds.finalize().unwrap_or_else(|e| panic!("finalizing: {e}"));
        assert!(problems.is_empty(), "the test dataset did not finalize: {problems:?}");
        std::fs::rename(&tmp, &dir)
            .unwrap_or_else(|e| panic!("{} → {}: {e}", tmp.display(), dir.display()));
    }
    drop(lock);
    dir
}

fn reusable(dir: &Path, cfg: &DatasetConfig) -> bool {
    read_config(dir).is_ok_and(|c| &c == cfg)
        && verify(dir, VerifyDepth::Quick).is_ok_and(|p| p.is_empty())
}

#[cfg(test)]
mod tests {
    #[test]
    fn made_once_then_reused_after_verifying() {
        let a = super::tiny_dataset(1_200);
        let manifest = a.join(suction_schema::layout::MANIFEST);
        let before = std::fs::metadata(&manifest).unwrap().modified().unwrap();
        assert_eq!(super::tiny_dataset(1_200), a);
        assert_eq!(std::fs::metadata(&manifest).unwrap().modified().unwrap(), before, "reused");
        // A damaged copy is not reused: it is made again.
        std::fs::remove_file(a.join(suction_schema::layout::SUCCESS)).unwrap();
        assert_eq!(super::tiny_dataset(1_200), a);
        assert!(crate::verify(&a, crate::VerifyDepth::Quick).unwrap().is_empty());
    }
}
