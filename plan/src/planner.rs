//! Algorithm 2 end to end: [`plan`] runs steps 2.1–2.10 and returns the [`Plan`] a robot
//! acts on, with every candidate for drawing and export.

use crate::camera::Rigid;
use crate::candidates::Candidate;
use crate::cloud::PointCloud;
use crate::config::{ForgetFailures, PlanConfig, Strategy, UNMOVED_TOLERANCE_MM};
use crate::error::PlanError;
use crate::load::{Lift, Load, LoadCheck, estimate};
use crate::preprocess::Preprocessed;
use crate::score::Scorer;
use crate::select::{
    FeedbackState, SureScores, first_passing, near_failure, select, smooth, strategy_pool,
    sure_order, top_k_tiered,
};
use parry3d_f64::glamx::DVec3;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use suction_grasp::Radius;
use suction_grasp::baseline::{Observation, fitted_normal, patch_metric_quality};
use suction_grasp::patch::PATCH_LEN;
use suction_sensor::{Cropped, crop_candidates};

/// One ranked grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// Rank by smoothed quality (1 = best).
    pub rank: usize,
    /// Grasp centre, world frame (m).
    pub position_world: [f64; 3],
    /// Grasp centre, camera frame (m).
    pub position_camera: [f64; 3],
    /// Unit approach direction (the cup moves along it), world frame: straight down.
    pub approach_world: [f64; 3],
    /// The approach direction in the camera frame.
    pub approach_camera: [f64; 3],
    /// Cup radius (mm).
    pub radius_mm: f64,
    /// Predicted quality (N, lower is better).
    pub quality: f32,
    /// The quality smoothed over neighbouring candidates (N), what the ranking uses.
    pub quality_smoothed: f32,
    /// The seal head's probability that the cup seals here, when the scorer has one (the
    /// trained CNN). Among near-equal qualities, the surer seal is the better bet: the
    /// network is calibrated among good grasps but cannot see every leak
    /// (`docs/experiments.md`, "the sure pick").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seal_probability: Option<f32>,
    /// The analytic metric's quality (N) of its observed patch, when the plan checks its
    /// top k ([`PlanConfig::check_below_n`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch_metric: Option<f32>,
    /// The object (cluster) it is on, 0 = largest.
    pub cluster: usize,
    /// The estimated bending torque of lifting its object here (N·m), when the plan checks
    /// the load ([`PlanConfig::load_check`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift_torque_nm: Option<f64>,
    /// The first of the cup's limits the estimated lift here breaks ("vacuum", "friction",
    /// "elastic torque", "torsion"), when the plan checks the load and it does not hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift_breaks: Option<String>,
    /// How far the crest refinement moved this grasp from its candidate's centre (mm), when
    /// the plan refines ([`PlanConfig::refine_crest_mm`]) and it moved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crest_step_mm: Option<f64>,
}

/// How many candidates went where.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    /// Asked for.
    pub requested: usize,
    /// Drawn on the objects (and cropped) until `requested` were valid.
    pub sampled: usize,
    /// Excluded: a hole inside the ring.
    pub leaky: usize,
    /// Scored and ranked.
    pub scored: usize,
    /// Objects (clusters) found.
    pub clusters: usize,
    /// Scene points (world frame, table included) patches were cropped from.
    pub scene_points: usize,
    /// Scored candidates ranked last by the failure memory (near a grasp that failed since the
    /// last success).
    #[serde(default)]
    pub near_failure: usize,
}

/// Milliseconds per step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// 2.1: frame, table removal, downsampling, clustering.
    pub preprocess: f64,
    /// 2.2: candidate sampling.
    pub sample: f64,
    /// 2.4: cropping patches (and excluding leaky ones).
    pub crop: f64,
    /// 2.5–2.6: scoring.
    pub score: f64,
    /// 2.8: smoothing.
    pub smooth: f64,
    /// 2.9–2.10: ranking and selection.
    pub select: f64,
    /// All of it.
    pub total: f64,
}

/// What `suction plan` writes: the selected grasp, the top k, and how it got there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The grasp to execute.
    pub selected: Grasp,
    /// The strategy that chose it.
    pub strategy: Strategy,
    /// Attempt number (from the feedback state).
    pub attempt: u64,
    /// The top k, best first.
    pub top: Vec<Grasp>,
    /// The scorer (`model`, `plane-fit`, `patch-metric`, `random`).
    pub scorer: String,
    /// Candidate counts.
    pub counts: Counts,
    /// Step timings (ms).
    pub timings_ms: Timings,
    /// Camera-to-world 4 × 4, rows first.
    pub camera_to_world: [[f64; 4]; 4],
    /// Whether the table (and so the frame) came from RANSAC rather than `--extrinsics`.
    pub table_fitted: bool,
    /// Things the user should know (fewer candidates than asked, …).
    pub warnings: Vec<String>,
}

impl Plan {
    /// What `suction plan` prints: the selected grasp (rank, strategy, camera position,
    /// cluster, quality, seal probability, patch check), the candidate counts, and each
    /// step's time.
    pub fn summary(&self) -> String {
        let g = &self.selected;
        let c = g.position_camera;
        let t = &self.timings_ms;
        format!(
            "selected #{} ({}) at camera ({:.4}, {:.4}, {:.4}) m, cluster {}: quality {:.3} N (smoothed {:.3}){}; {} of {} candidates scored by {}, {} leaky; {:.1} ms\n\
             timings (ms): preprocess {:.1}, sample {:.1}, crop {:.1}, score {:.1}, smooth {:.1}, select {:.1}, total {:.1}",
            g.rank,
            self.strategy.name(),
            c[0],
            c[1],
            c[2],
            g.cluster,
            g.quality,
            g.quality_smoothed,
            g.seal_probability.map_or(String::new(), |p| format!(", seal probability {p:.3}"))
                + &g.patch_metric.map_or(String::new(), |q| format!(", patch check {q:.2} N")),
            self.counts.scored,
            self.counts.sampled,
            self.scorer,
            self.counts.leaky,
            t.total,
            t.preprocess,
            t.sample,
            t.crop,
            t.score,
            t.smooth,
            t.select,
            t.total
        )
    }
}

/// Every scored candidate, for drawing and export.
#[derive(Debug, Clone)]
pub struct Scored {
    /// The candidates that were scored (leaky ones excluded).
    pub candidates: Vec<Candidate>,
    /// Raw predicted quality of each.
    pub quality: Vec<f32>,
    /// Smoothed quality of each.
    pub smoothed: Vec<f32>,
    /// Indices (into `candidates`) of the top k, best first.
    pub top: Vec<usize>,
    /// Index (into `candidates`) of the selected grasp.
    pub selected: usize,
}

/// A plan with its working data.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The plan.
    pub plan: Plan,
    /// Every scored candidate.
    pub scored: Scored,
    /// Step 2.1's output (world-frame scene, clusters).
    pub pre: Preprocessed,
}

/// The patch check ([`PlanConfig::check_below_n`]): the analytic metric (the label's seal test
/// and QP, with the metric's default constants) on the observed patch of each candidate in
/// `top`, in its order. Only the top k are checked (about 0.05 ms each on one core): all
/// 2,000 would cost about as much as the network's scoring.
fn patch_check(top: &[usize], patches: &[f32], table_mm: &[f32], radius: Radius) -> Vec<f32> {
    let metric = suction_grasp::MetricConfig::default();
    top.iter()
        .map(|&i| {
            let o = Observation {
                patch: &patches[i * PATCH_LEN..(i + 1) * PATCH_LEN],
                radius,
                table_mm: table_mm[i],
            };
            patch_metric_quality(&o, &metric) as f32
        })
        .collect()
}

/// The unit normal of each candidate's surface, from its patch's plane fit (level where the
/// fit is degenerate, which is rare on a patch without a hole).
fn patch_normals(patches: &[f32], table_mm: &[f32], radius: Radius) -> Vec<DVec3> {
    patches
        .chunks(PATCH_LEN)
        .zip(table_mm)
        .map(|(patch, &table_mm)| {
            fitted_normal(&Observation { patch, radius, table_mm }).unwrap_or(DVec3::Z)
        })
        .collect()
}

/// The load check ([`PlanConfig::load_check`]): each candidate's predicted lift of its
/// object (cluster) on its surface (`normals`) at its predicted quality; `None` when its
/// cluster has no points above the table.
fn lifts(
    check: &LoadCheck,
    pre: &Preprocessed,
    candidates: &[Candidate],
    normals: &[DVec3],
    quality: &[f32],
    cfg: &PlanConfig,
) -> Vec<Option<Lift>> {
    let loads: Vec<Option<Load>> =
        pre.clusters.iter().map(|c| estimate(&c.points, check.density_kg_m3)).collect();
    candidates
        .iter()
        .zip(normals.iter().zip(quality))
        .map(|(c, (&n, &q))| {
            let load = loads.get(c.cluster).copied().flatten()?;
            Some(check.lift(&load, c.position, n, f64::from(q), cfg.radius_mm, cfg.f_n))
        })
        .collect()
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// Runs Algorithm 2 on a camera-frame cloud. `extrinsics` (camera to world) replaces the
/// table fit; `state` gives the strategy and attempt number (the caller saves it).
pub fn plan(
    cloud: &PointCloud,
    extrinsics: Option<&Rigid>,
    scorer: &mut dyn Scorer,
    state: &mut FeedbackState,
    cfg: &PlanConfig,
) -> Result<Planned, PlanError> {
    cfg.validate()?;
    let start = Instant::now();
    let mut t = Timings::default();
    let mut warnings = Vec::new();
    let attempt = state.attempts;
    let Cropped {
        pre,
        candidates,
        patches,
        table_mm,
        drawn_positions,
        valid,
        leaky,
        points,
        seed,
        ms: [t_pre, t_sample, t_crop],
    } = crop_candidates(cloud, extrinsics, attempt, &cfg.crop())?;
    [t.preprocess, t.sample, t.crop] = [t_pre, t_sample, t_crop];
    let radius = Radius::from_mm(cfg.radius_mm);
    let drawn = drawn_positions.len();
    if candidates.is_empty() {
        return Err(PlanError::NoCandidates { sampled: drawn, leaky });
    }
    if candidates.len() < cfg.candidates {
        warnings.push(format!(
            "planned with {} candidates, fewer than the {} asked: of the {} drawn from the objects' {points} points, {leaky} were leaky (a hole inside the ring)",
            candidates.len(),
            cfg.candidates,
            drawn
        ));
    }

    let step = Instant::now();
    scorer.prepare(&pre, &candidates);
    let mut quality = Vec::with_capacity(candidates.len());
    let mut seal: Option<Vec<f32>> = None;
    for (p, tm) in patches.chunks(cfg.batch * PATCH_LEN).zip(table_mm.chunks(cfg.batch)) {
        let (q, s) = scorer.score_with_seal(p, radius, tm)?;
        let wrong = |what: &str, n: usize| PlanError::Scorer {
            scorer: scorer.name(),
            problem: format!("returned {n} {what} for {} patches", tm.len()),
        };
        if q.len() != tm.len() {
            return Err(wrong("scores", q.len()));
        }
        match s {
            Some(s) if s.len() != tm.len() => return Err(wrong("seal probabilities", s.len())),
            Some(s) => seal.get_or_insert_with(Vec::new).extend(s),
            None => {}
        }
        quality.extend(q);
    }
    // A scorer gives every batch its seal probabilities or none.
    let seal = seal.filter(|s| s.len() == quality.len());
    t.score = ms(step);

    let step = Instant::now();
    // Leaky candidates take part in the smoothing with the worst quality, F_N (what the label
    // gives a hole): a spot next to a hole is a worse bet than one in the middle of a face.
    let all_positions = drawn_positions;
    let mut all_quality = Vec::with_capacity(drawn);
    let mut next = quality.iter();
    for &ok in &valid {
        all_quality.push(if ok {
            *next.next().expect("one score per valid candidate")
        } else {
            cfg.f_n as f32
        });
    }
    let all_smoothed = smooth(&all_positions, &all_quality, cfg.smoothing_radius_m());
    let smoothed: Vec<f32> =
        all_smoothed.iter().zip(&valid).filter(|(_, ok)| **ok).map(|(s, _)| *s).collect();
    let positions: Vec<DVec3> = candidates.iter().map(|c| c.position).collect();
    t.smooth = ms(step);

    let step = Instant::now();
    let lift = cfg.load_check.map(|check| {
        let normals = patch_normals(&patches, &table_mm, radius);
        lifts(&check, &pre, &candidates, &normals, &quality, cfg)
    });
    // The ranking's gates, each moving a candidate behind those that pass it, in this order:
    // the load check (when some candidate predicted to seal passes it), the seal threshold,
    // and the failure memory (those two swapped with `failed_rank_last`). Without a failure
    // and without the load check this is the plain ranking by smoothed score (the seal
    // threshold is a threshold on that score).
    // A candidate the cup could lift but that is predicted not to seal (a score past F_N / 2,
    // the seal head's even odds) is no better a bet than one it cannot lift.
    let seals = (cfg.f_n / 2.0) as f32;
    let lifts_ok: Option<Vec<bool>> = lift.as_ref().map(|lift| {
        lift.iter()
            .zip(&smoothed)
            .map(|(l, &s)| s < seals && l.is_some_and(|l| l.breaks.is_none()))
            .collect()
    });
    let lifts_ok = match (&cfg.load_check, lifts_ok) {
        (Some(check), Some(ok)) if !ok.iter().any(|&f| f) => {
            warnings.push(format!(
                "no candidate predicted to seal passed the load check (the cup holding the estimated load within {:.0} % of its vacuum, friction and bending limits); ranked without it",
                100.0 * check.margin
            ));
            None
        }
        (_, ok) => ok,
    };
    match cfg.forget_failures {
        ForgetFailures::WhereMoved => state.forget_moved(&pre.scene, UNMOVED_TOLERANCE_MM / 1000.0),
        // Nothing reads them: a long robot session's state file stays small.
        ForgetFailures::OnSuccess => state.failed_before.clear(),
    }
    let memory_m = cfg.avoid_failed_m();
    let mut near = near_failure(&positions, &state.failed_at, memory_m);
    let since = near.iter().filter(|&&n| n).count();
    if since > 0 {
        warnings.push(format!(
            "{since} candidates within {:.0} mm of the {} grasps that failed since the last success ranked after the others",
            1000.0 * memory_m,
            state.failed_at.len()
        ));
    }
    // Empty unless `WhereMoved` (the match above clears it otherwise).
    let before = near_failure(&positions, &state.failed_before, memory_m);
    let mut more = 0;
    for (n, b) in near.iter_mut().zip(before) {
        more += usize::from(b && !*n);
        *n |= b;
    }
    if more > 0 {
        warnings.push(format!(
            "{more} more candidates within {:.0} mm of the {} grasps that failed before the last success, where the surface has not moved, ranked after the others",
            1000.0 * memory_m,
            state.failed_before.len()
        ));
    }
    let avoided = near.iter().filter(|&&n| n).count();
    let heavy: Vec<bool> =
        (0..candidates.len()).map(|i| lifts_ok.as_ref().is_some_and(|ok| !ok[i])).collect();
    let tier: Vec<u8> = (0..candidates.len())
        .map(|i| {
            let (unsealed, near) = (u8::from(smoothed[i] >= seals), u8::from(near[i]));
            let (second, third) =
                if cfg.failed_rank_last { (near, unsealed) } else { (unsealed, near) };
            4 * u8::from(heavy[i]) + 2 * second + third
        })
        .collect();
    let top = top_k_tiered(&smoothed, &quality, &tier, cfg.top_k);
    let pool = strategy_pool(&top, &heavy, &near);
    let strategy = state.strategy();
    let clusters_of: Vec<usize> = candidates.iter().map(|c| c.cluster).collect();
    let check = cfg.check_below_n.map(|_| patch_check(&top, &patches, &table_mm, radius));
    let passes = |i: usize| match (&check, cfg.check_below_n) {
        (Some(scores), Some(bar)) => {
            top.iter().position(|&j| j == i).is_some_and(|r| f64::from(scores[r]) < bar)
        }
        _ => true,
    };
    let sure = seal.as_deref().map(|seal| SureScores {
        score: &smoothed,
        seal,
        tolerance: cfg.sure_tolerance_n as f32,
    });
    let selected = match (strategy, sure, check.is_some()) {
        // The checked sure pick, as `suction-train` measures it: the sure pick's candidates,
        // surest first, and the first that passes the check.
        (Strategy::Surest, Some(s), true) => {
            let order = sure_order(s.score, s.seal, &pool, s.tolerance);
            let (i, passed) = first_passing(&order, passes).expect("top k is not empty");
            if !passed {
                warnings.push(format!(
                    "none of the {} grasps the surest strategy chooses among passed the patch check (analytic quality < {} N); chose the surest",
                    order.len(),
                    cfg.check_below_n.expect("checked")
                ));
            }
            i
        }
        _ => {
            let passed: Vec<usize> = pool.iter().copied().filter(|&i| passes(i)).collect();
            let eligible = if passed.is_empty() {
                warnings.push(format!(
                    "none of the top {} passed the patch check (analytic quality < {} N); chose among all of them",
                    pool.len(),
                    cfg.check_below_n.expect("only a check fails candidates")
                ));
                pool.clone()
            } else {
                passed
            };
            let pick =
                select(strategy, &eligible, &positions, &clusters_of, &pre.clusters, sure, seed);
            eligible[pick]
        }
    };
    let selected_rank = top.iter().position(|&i| i == selected).expect("eligible ⊆ top") + 1;
    // The selected grasp onto the crest its cloud shows (after the ranking: it moves the one
    // grasp the robot executes, by less than a patch cell).
    let crest = cfg
        .crest_fit()
        .and_then(|fit| crate::refine::to_crest(&pre.scene, positions[selected], &fit));
    let aim = |i: usize| match crest {
        Some(p) if i == selected => p,
        _ => positions[i],
    };
    t.select = ms(step);
    t.total = ms(start);
    state.attempts += 1;
    state.last_selected = Some(aim(selected).to_array());

    let world_to_camera = pre.camera_to_world.inverse();
    let grasp = |rank: usize, i: usize| {
        let p = aim(i);
        let down = DVec3::NEG_Z;
        Grasp {
            rank,
            position_world: p.to_array(),
            position_camera: world_to_camera.point(p).to_array(),
            approach_world: down.to_array(),
            approach_camera: world_to_camera.direction(down).to_array(),
            radius_mm: cfg.radius_mm,
            quality: quality[i],
            quality_smoothed: smoothed[i],
            seal_probability: seal.as_ref().map(|s| s[i]),
            patch_metric: check
                .as_ref()
                .and_then(|s| top.iter().position(|&j| j == i).map(|r| s[r])),
            cluster: candidates[i].cluster,
            lift_torque_nm: lift.as_ref().and_then(|l| l[i]).map(|l| l.torque_nm),
            lift_breaks: lift
                .as_ref()
                .and_then(|l| l[i])
                .and_then(|l| l.breaks)
                .map(|b| b.name().into()),
            crest_step_mm: (p != positions[i])
                .then(|| 1000.0 * (p.truncate() - positions[i].truncate()).length()),
        }
    };
    let plan = Plan {
        selected: grasp(selected_rank, selected),
        strategy,
        attempt,
        top: top.iter().enumerate().map(|(r, &i)| grasp(r + 1, i)).collect(),
        scorer: scorer.name(),
        counts: Counts {
            requested: cfg.candidates,
            sampled: drawn,
            leaky,
            scored: candidates.len(),
            clusters: pre.clusters.len(),
            scene_points: pre.scene.len(),
            near_failure: avoided,
        },
        timings_ms: t,
        camera_to_world: pre.camera_to_world.to_rows(),
        table_fitted: pre.table_fitted,
        warnings,
    };
    Ok(Planned { plan, scored: Scored { candidates, quality, smoothed, top, selected }, pre })
}
