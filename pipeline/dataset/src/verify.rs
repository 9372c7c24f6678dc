//! Re-checking a finished dataset folder without loading its meshes.

use crate::{DatasetError, Manifest, shard};
use rayon::prelude::*;
use std::path::Path;
use suction_schema::layout;

/// How thoroughly [`verify`] checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VerifyDepth {
    /// The manifest, every shard's size, SHA-256 and Parquet footer: seconds.
    Quick,
    /// Also decode every row and check its example id and shard: minutes on 2.3 M rows.
    Full,
}

/// Re-checks a finished dataset folder without loading meshes: the manifest, every shard's
/// size, SHA-256, Parquet footer (row count, config hash, shard index) and, at
/// [`VerifyDepth::Full`], row ids. Returns one line per problem, naming the shard; empty
/// means the dataset is good. Reads either folder layout.
pub fn verify(dir: &Path, depth: VerifyDepth) -> Result<Vec<String>, DatasetError> {
    let mpath = layout::side_file(dir, layout::MANIFEST);
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(vec![format!(
                "{}: no {}: the dataset is not finished (run generate, or finalize after batch jobs)",
                dir.display(),
                layout::MANIFEST
            )]);
        }
        Err(e) => return Err(DatasetError::Io { path: mpath, source: e }),
    };
    let manifest: Manifest = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => return Ok(vec![format!("{}: unreadable: {e}", mpath.display())]),
    };
    let mut problems = Vec::new();
    let cfg_path = layout::side_file(dir, layout::CONFIG);
    match std::fs::read(&cfg_path) {
        Ok(c) if suction_mesh::sha256_hex(&c) == manifest.config_sha256 => {}
        Ok(_) => problems
            .push(format!("{}: does not match the manifest's config hash", cfg_path.display())),
        Err(e) => problems.push(format!("{}: {e}", cfg_path.display())),
    }
    if !dir.join(layout::SUCCESS).exists() {
        problems.push(format!("{}: missing _SUCCESS", dir.display()));
    }
    let count = manifest.shards.len() as u64;
    let mut expected_first = 0;
    let mut shard_problems: Vec<Vec<String>> = manifest
        .shards
        .par_iter()
        .map(|s| {
            let path = dir.join(&s.file);
            let mut p = Vec::new();
            let name = path.display();
            match std::fs::metadata(&path) {
                Err(_) => {
                    p.push(format!("{name}: missing"));
                    return p;
                }
                Ok(m) if m.len() != s.bytes => p.push(format!(
                    "{name}: {} bytes, manifest says {} (truncated or altered)",
                    m.len(),
                    s.bytes
                )),
                Ok(_) => {}
            }
            match shard::file_sha256(&path) {
                Ok(h) if h == s.sha256 => {}
                Ok(h) => p.push(format!(
                    "{name}: SHA-256 {h} does not match the manifest's {}",
                    s.sha256
                )),
                Err(e) => p.push(format!("{name}: {e}")),
            }
            match shard::read_footer(&path) {
                Err(e) => p.push(format!("{name}: {e}")),
                Ok((rows, kv)) => {
                    if rows != s.rows {
                        p.push(format!("{name}: {rows} rows, manifest says {}", s.rows));
                    }
                    let get =
                        |k: &str| kv.iter().find(|x| x.key == k).and_then(|x| x.value.clone());
                    if get(suction_schema::META_CONFIG_SHA256).as_deref()
                        != Some(manifest.config_sha256.as_str())
                    {
                        p.push(format!("{name}: written with another config"));
                    }
                    if get(suction_schema::META_SHARD) != Some(format!("{}/{count}", s.index)) {
                        p.push(format!("{name}: its footer names another shard"));
                    }
                }
            }
            if p.is_empty() && depth == VerifyDepth::Full {
                match shard::read_rows(&path) {
                    Err(e) => p.push(e.to_string()),
                    Ok(rows) => {
                        let ids_ok = rows.iter().enumerate().all(|(i, r)| {
                            r.example_id == s.first_example + i as u64 && r.shard as u64 == s.index
                        });
                        if !ids_ok {
                            p.push(format!(
                                "{name}: example ids are not {}..{}",
                                s.first_example,
                                s.first_example + s.rows
                            ));
                        }
                    }
                }
            }
            p
        })
        .collect();
    for (k, s) in manifest.shards.iter().enumerate() {
        if s.index != k as u64 || s.first_example != expected_first {
            problems.push(format!("{}: manifest entry {k} is out of order", dir.display()));
        }
        expected_first += s.rows;
        problems.append(&mut shard_problems[k]);
    }
    if expected_first != manifest.examples {
        problems.push(format!(
            "{}: shards hold {expected_first} rows, manifest says {}",
            mpath.display(),
            manifest.examples
        ));
    }
    Ok(problems)
}
