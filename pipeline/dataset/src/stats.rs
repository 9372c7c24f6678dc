//! Dataset statistics: sealed share, quality quantiles and histogram per mesh, weighted by
//! the sampling weights (so they describe the unfiltered grasp distribution).

use crate::DatasetError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use suction_schema::col;

/// Quantile levels reported.
pub const QUANTILES: [f64; 5] = [0.05, 0.25, 0.5, 0.75, 0.95];
/// Histogram bin edges of the quality (N).
pub const BINS: [f64; 9] = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 34.999, 35.001];

/// Statistics of one mesh (or of all).
#[derive(Debug, Clone, Serialize)]
pub struct MeshStats {
    /// Mesh name, or `all`.
    pub mesh: String,
    /// Rows.
    pub rows: u64,
    /// Weighted share of grasps that seal in at least one rotation.
    pub sealed_share: f64,
    /// Weighted quality quantiles at [`QUANTILES`] (N).
    pub quality_quantiles: Vec<f64>,
    /// The same over the grasps that seal in at least one rotation (N).
    pub sealed_quality_quantiles: Vec<f64>,
    /// Weighted share of grasps per [`BINS`] interval (the last bin is "unsealed": 35 N).
    pub histogram: Vec<f64>,
}

/// Weighted quantiles of `(value, weight)` pairs sorted by value (NaN when empty).
fn quantiles<'a>(v: impl Iterator<Item = &'a (f32, f32, bool)> + Clone) -> Vec<f64> {
    let total: f64 = v.clone().map(|x| x.1 as f64).sum();
    QUANTILES
        .iter()
        .map(|q| {
            let mut acc = 0.0;
            for x in v.clone() {
                acc += x.1 as f64;
                if acc >= q * total {
                    return x.0 as f64;
                }
            }
            f64::NAN
        })
        .collect()
}

fn summarize(mesh: String, mut v: Vec<(f32, f32, bool)>) -> MeshStats {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|x| x.1 as f64).sum();
    let sealed: f64 = v.iter().filter(|x| x.2).map(|x| x.1 as f64).sum();
    let quantiles_all = quantiles(v.iter());
    let sealed_quantiles = quantiles(v.iter().filter(|x| x.2));
    let mut hist = vec![0.0; BINS.len() - 1];
    for x in &v {
        let q = x.0 as f64;
        if let Some(b) = (0..hist.len()).find(|&b| q >= BINS[b] && q < BINS[b + 1]) {
            hist[b] += x.1 as f64 / total;
        }
    }
    // `+ 0.0`: an empty float sum is -0.0.
    MeshStats {
        mesh,
        rows: v.len() as u64,
        sealed_share: sealed / total + 0.0,
        quality_quantiles: quantiles_all,
        sealed_quality_quantiles: sealed_quantiles,
        histogram: hist,
    }
}

/// Reads `mesh`, `quality`, `weight` and `sealed_fraction` from every shard in `dir` and
/// returns per-mesh statistics (sorted by name) and the overall ones.
pub fn dataset_stats(dir: &Path) -> Result<(Vec<MeshStats>, MeshStats), DatasetError> {
    // A finished dataset's shards are the manifest's; an unfinished one's, the shard files
    // written so far (hidden temporary files are skipped).
    let files: Vec<_> = match crate::Manifest::read(dir) {
        Ok((m, _)) => m.shards.iter().map(|s| dir.join(&s.file)).collect(),
        Err(_) => {
            let mut files: Vec<_> = std::fs::read_dir(dir)
                .map_err(|e| DatasetError::Io { path: dir.into(), source: e })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().is_some_and(|x| x == "parquet")
                        && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("part-"))
                })
                .collect();
            files.sort();
            files
        }
    };
    let mut per: BTreeMap<String, Vec<(f32, f32, bool)>> = BTreeMap::new();
    let cols = [col::MESH, col::QUALITY, col::WEIGHT, col::SEALED_FRACTION];
    for path in &files {
        for batch in suction_schema::read::ShardReader::open(path, &cols, 8192)? {
            let b = batch?;
            let mesh = b.strings(col::MESH)?;
            let (q, w, s) =
                (b.f32(col::QUALITY)?, b.f32(col::WEIGHT)?, b.f32(col::SEALED_FRACTION)?);
            for i in 0..b.len() {
                per.entry(mesh[i].to_string()).or_default().push((q[i], w[i], s[i] > 0.0));
            }
        }
    }
    let all: Vec<_> = per.values().flatten().copied().collect();
    let overall = summarize("all".into(), all);
    Ok((per.into_iter().map(|(m, v)| summarize(m, v)).collect(), overall))
}
