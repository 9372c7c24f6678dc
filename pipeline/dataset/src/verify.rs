//! Re-checking a finished dataset folder without loading its meshes.

use crate::shard::ShardProblem;
use crate::{DatasetError, Manifest, shard};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use suction_schema::layout;

/// How thoroughly [`verify`] checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VerifyDepth {
    /// The manifest, every shard's size, SHA-256 and Parquet footer: seconds.
    Quick,
    /// Also decode every row and check its example id and shard: minutes on 2.3 M rows.
    Full,
}

/// One thing wrong with a dataset folder: the file it is about, and what.
#[derive(Debug, thiserror::Error)]
#[error("{}: {fault}", path.display())]
pub struct Problem {
    /// The folder, side file or shard.
    pub path: PathBuf,
    /// What is wrong with it.
    pub fault: Fault,
}

/// What [`verify`] found wrong with one file of a dataset folder.
#[derive(Debug, thiserror::Error)]
pub enum Fault {
    /// No manifest: generation or finalizing has not finished.
    #[error(
        "no {}: the dataset is not finished (run generate, or finalize after batch jobs)",
        layout::MANIFEST
    )]
    Unfinished,
    /// The manifest does not parse.
    #[error("unreadable: {0}")]
    BadManifest(#[source] serde_json::Error),
    /// The config beside the shards is not the one the manifest records.
    #[error("does not match the manifest's config hash")]
    ConfigHash,
    /// A side file could not be read.
    #[error("{0}")]
    Io(#[source] std::io::Error),
    /// The `_SUCCESS` marker is missing.
    #[error("missing {}", layout::SUCCESS)]
    NoSuccess,
    /// The manifest's shard list is not in index and example order.
    #[error("manifest entry {0} is out of order")]
    OutOfOrder(usize),
    /// The shards' rows do not add up to the manifest's total.
    #[error("shards hold {rows} rows, manifest says {expected}")]
    RowTotal {
        /// Rows in the shard list.
        rows: u64,
        /// The manifest's total.
        expected: u64,
    },
    /// A shard file's problem.
    #[error(transparent)]
    Shard(ShardProblem),
}

/// Re-checks a finished dataset folder without loading meshes: the manifest, every shard's
/// size, SHA-256, Parquet footer (row count, config hash, shard index) and, at
/// [`VerifyDepth::Full`], row ids. Returns every problem, each naming its file; empty
/// means the dataset is good. Reads either folder layout.
pub fn verify(dir: &Path, depth: VerifyDepth) -> Result<Vec<Problem>, DatasetError> {
    let at = |path: &Path, fault: Fault| Problem { path: path.into(), fault };
    let mpath = layout::side_file(dir, layout::MANIFEST);
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(vec![at(dir, Fault::Unfinished)]);
        }
        Err(e) => return Err(DatasetError::Io { path: mpath, source: e }),
    };
    let manifest: Manifest = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => return Ok(vec![at(&mpath, Fault::BadManifest(e))]),
    };
    let mut problems = Vec::new();
    let cfg_path = layout::side_file(dir, layout::CONFIG);
    match std::fs::read(&cfg_path) {
        Ok(c) if suction_mesh::sha256_hex(&c) == manifest.config_sha256 => {}
        Ok(_) => problems.push(at(&cfg_path, Fault::ConfigHash)),
        Err(e) => problems.push(at(&cfg_path, Fault::Io(e))),
    }
    if !dir.join(layout::SUCCESS).exists() {
        problems.push(at(dir, Fault::NoSuccess));
    }
    let count = manifest.shards.len() as u64;
    let mut expected_first = 0;
    let mut shard_problems: Vec<Vec<Problem>> = manifest
        .shards
        .par_iter()
        .map(|s| {
            let path = dir.join(&s.file);
            let mut p = Vec::new();
            match std::fs::metadata(&path) {
                Err(_) => {
                    return vec![at(&path, Fault::Shard(ShardProblem::Missing))];
                }
                Ok(m) if m.len() != s.bytes => p.push(ShardProblem::Size {
                    bytes: m.len(),
                    expected: s.bytes,
                    source_name: "the manifest",
                }),
                Ok(_) => {}
            }
            match shard::file_sha256(&path) {
                Ok(h) if h == s.sha256 => {}
                Ok(actual) => p.push(ShardProblem::Hash {
                    actual,
                    recorded: s.sha256.clone(),
                    source_name: "the manifest",
                }),
                Err(e) => p.push(ShardProblem::Io(e)),
            }
            match shard::read_footer(&path) {
                Err(e) => p.push(e),
                Ok((rows, kv)) => {
                    if rows != s.rows {
                        p.push(ShardProblem::Rows { rows, expected: s.rows });
                    }
                    let get =
                        |k: &str| kv.iter().find(|x| x.key == k).and_then(|x| x.value.clone());
                    if get(suction_schema::META_CONFIG_SHA256).as_deref()
                        != Some(manifest.config_sha256.as_str())
                    {
                        p.push(ShardProblem::OtherConfig);
                    }
                    if get(suction_schema::META_SHARD) != Some(format!("{}/{count}", s.index)) {
                        p.push(ShardProblem::OtherShard);
                    }
                }
            }
            if p.is_empty() && depth == VerifyDepth::Full {
                match shard::read_rows(&path) {
                    Err(DatasetError::Parquet { source, .. }) => {
                        p.push(ShardProblem::Decode(source.to_string()))
                    }
                    Err(e) => p.push(ShardProblem::Decode(e.to_string())),
                    Ok(rows) => {
                        let ids_ok = rows.iter().enumerate().all(|(i, r)| {
                            r.example_id == s.first_example + i as u64 && r.shard as u64 == s.index
                        });
                        if !ids_ok {
                            p.push(ShardProblem::Ids {
                                first: s.first_example,
                                end: s.first_example + s.rows,
                            });
                        }
                    }
                }
            }
            p.into_iter().map(|x| at(&path, Fault::Shard(x))).collect()
        })
        .collect();
    for (k, s) in manifest.shards.iter().enumerate() {
        if s.index != k as u64 || s.first_example != expected_first {
            problems.push(at(dir, Fault::OutOfOrder(k)));
        }
        expected_first += s.rows;
        problems.append(&mut shard_problems[k]);
    }
    if expected_first != manifest.examples {
        problems.push(at(
            &mpath,
            Fault::RowTotal { rows: expected_first, expected: manifest.examples },
        ));
    }
    Ok(problems)
}
