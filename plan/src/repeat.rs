//! The planning benchmark: one input planned `n` times from the same feedback state, and the
//! median and 95th percentile of each step's time (`suction plan --repeat N`, `make
//! bench-plan`).

use crate::camera::Rigid;
use crate::cloud::PointCloud;
use crate::config::PlanConfig;
use crate::error::PlanError;
use crate::planner::{Plan, Timings, plan};
use crate::score::Scorer;
use crate::select::FeedbackState;

/// `n` plans of one input: each run's step times and the last plan.
pub struct Repeated {
    /// Each run's step times, in run order.
    pub runs: Vec<Timings>,
    /// The last run's plan (every run plans the same grasp).
    pub last: Plan,
}

/// Plans `cloud` `n` times (`n` ≥ 1), each from a copy of `state`.
pub fn repeat(
    n: usize,
    cloud: &PointCloud,
    extrinsics: Option<&Rigid>,
    scorer: &mut dyn Scorer,
    state: &FeedbackState,
    cfg: &PlanConfig,
) -> Result<Repeated, PlanError> {
    if n == 0 {
        return Err(PlanError::Setting {
            name: "repeat",
            value: "0".into(),
            problem: "nothing to measure: at least 1 run",
        });
    }
    let mut runs = Vec::with_capacity(n);
    let mut last = None;
    for _ in 0..n {
        let p = plan(cloud, extrinsics, scorer, &mut state.clone(), cfg)?.plan;
        runs.push(p.timings_ms.clone());
        last = Some(p);
    }
    Ok(Repeated { runs, last: last.expect("n > 0") })
}

impl Repeated {
    /// The median and the 95th percentile (nearest rank) of one step's time over the runs.
    pub fn median_p95(&self, step: fn(&Timings) -> f64) -> (f64, f64) {
        let mut v: Vec<f64> = self.runs.iter().map(step).collect();
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1])
    }

    /// The benchmark's report on `cloud`: what was planned, then a Markdown table of each
    /// step's median and p95 (ms).
    pub fn table(&self, cloud: &PointCloud) -> String {
        let p = &self.last;
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut s = format!(
            "{}: {} points, {} clusters, {} candidates scored ({} drawn, {} leaky), scorer {}, {} runs, {threads} cores\n| step | median (ms) | p95 (ms) |\n|---|---:|---:|\n",
            cloud.source,
            cloud.points.len(),
            p.counts.clusters,
            p.counts.scored,
            p.counts.sampled,
            p.counts.leaky,
            p.scorer,
            self.runs.len(),
        );
        type Get = fn(&Timings) -> f64;
        let steps: [(&str, Get); 7] = [
            ("preprocess", |t| t.preprocess),
            ("sample", |t| t.sample),
            ("crop", |t| t.crop),
            ("score", |t| t.score),
            ("smooth", |t| t.smooth),
            ("select", |t| t.select),
            ("total", |t| t.total),
        ];
        for (name, get) in steps {
            let (m, p95) = self.median_p95(get);
            s += &format!("| {name} | {m:.1} | {p95:.1} |\n");
        }
        s
    }
}
