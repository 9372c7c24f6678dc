//! `suction plan`: Algorithm 2 on a point cloud or depth image; `--feedback` records a trial.

use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Path, PathBuf};
use suction_plan::score::{PatchMetric, PlaneFit, RandomScorer, Scorer};
use suction_plan::{
    FeedbackState, ForgetFailures, Input, Outcome, Overrides, PlanConfig, Rigid, Strategy,
};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScorerKind {
    /// The trained CNN of --model (needs the torch-linked build: `make build-torch`).
    Model,
    /// The least-squares plane's tilt: `2 F_N sin(α/2)`, F_N with a hole.
    PlaneFit,
    /// The label's seal test and QP on the observed patch.
    PatchMetric,
    /// Uniform random scores: the floor.
    Random,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Feedback {
    /// The object was picked.
    Success,
    /// The seal did not form or the object dropped: the next plan switches strategy.
    Failed,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ForgetArg {
    /// At the next success anywhere (every failure since the last success is forgotten).
    OnSuccess,
    /// Where the surface at the failed grasp has moved since (no cloud point within 4 mm).
    WhereMoved,
}

impl From<ForgetArg> for ForgetFailures {
    fn from(a: ForgetArg) -> Self {
        match a {
            ForgetArg::OnSuccess => ForgetFailures::OnSuccess,
            ForgetArg::WhereMoved => ForgetFailures::WhereMoved,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// CUDA when libtorch sees a GPU, else the CPU.
    Auto,
    /// The CPU.
    Cpu,
    /// The first CUDA device.
    Cuda,
}

#[derive(clap::Args)]
#[command(group = clap::ArgGroup::new("input").args(["cloud", "depth"]))]
pub struct Args {
    /// A point cloud, camera frame: .ply (ASCII or binary) or .pcd (ASCII or binary).
    #[arg(long, value_name = "FILE", help_heading = "Input")]
    cloud: Option<PathBuf>,
    /// Multiply the cloud's coordinates by this (0.001 for a cloud in mm).
    #[arg(long, default_value_t = 1.0, help_heading = "Input")]
    scale: f64,
    /// A depth image: 16-bit PNG (see --depth-scale) or float32 .npy in metres. Needs --intrinsics.
    #[arg(long, value_name = "FILE", requires = "intrinsics", help_heading = "Input")]
    depth: Option<PathBuf>,
    /// Camera intrinsics JSON {"fx","fy","cx","cy","width","height"} (or autolab `_fx`… keys).
    #[arg(long, value_name = "FILE", help_heading = "Input")]
    intrinsics: Option<PathBuf>,
    /// Metres per PNG depth unit (0.001: the PNG holds millimetres).
    #[arg(long, default_value_t = 0.001, help_heading = "Input")]
    depth_scale: f64,
    /// Keep only the depth pixels where this PNG is nonzero.
    #[arg(long, value_name = "FILE", requires = "depth", help_heading = "Input")]
    mask: Option<PathBuf>,
    /// Camera-to-world 4×4 JSON (rows first; world z up, table at --table-z). Without it the
    /// table plane is found by RANSAC and the frame built from it.
    #[arg(long, value_name = "FILE", help_heading = "Input")]
    extrinsics: Option<PathBuf>,
    /// The table's height in the --extrinsics world frame (metres; default 0, or the
    /// config's `table_z_m`).
    #[arg(long, help_heading = "Input")]
    table_z: Option<f64>,

    /// A training run folder (model.json + model.safetensors from `suction-train train`), or
    /// an ensemble of runs (`suction-train ensemble`).
    #[arg(long, value_name = "RUN", help_heading = "Scoring")]
    model: Option<PathBuf>,
    /// How candidates are scored; default: model with --model, else plane-fit.
    #[arg(long, value_enum, help_heading = "Scoring")]
    scorer: Option<ScorerKind>,
    /// Where the model runs.
    #[arg(long, value_enum, default_value = "auto", help_heading = "Scoring")]
    device: DeviceArg,
    /// Average each candidate's score over this many symmetries of its patch (1, 2, 4 or 8;
    /// the label does not change under them): a steadier ranking for that many times the
    /// scoring time. Default: as the model scores (its `[recipe] score_symmetries`).
    #[arg(
        long,
        value_name = "N",
        value_parser = parse_symmetries,
        requires = "model",
        help_heading = "Scoring"
    )]
    symmetries: Option<u8>,
    /// Score with the network alone, leaving out the trees the run mixes into its scores
    /// (`trees.json`, written by `suction-train trees` and `make train`).
    #[arg(long, requires = "model", help_heading = "Scoring")]
    no_trees: bool,

    /// Settings TOML (the keys of PlanConfig: radius_mm, candidates, voxel_mm, …); flags win.
    #[arg(long, value_name = "FILE", help_heading = "Algorithm")]
    config: Option<PathBuf>,
    /// Cup radius (mm).
    #[arg(long, help_heading = "Algorithm")]
    radius_mm: Option<f64>,
    /// Candidates to sample.
    #[arg(long, help_heading = "Algorithm")]
    candidates: Option<usize>,
    /// Seed of RANSAC, the sampling and the random strategy.
    #[arg(long, help_heading = "Algorithm")]
    seed: Option<u64>,
    /// Smoothing radius (mm; default half the cup radius; 0 disables).
    #[arg(long, help_heading = "Algorithm")]
    smoothing_mm: Option<f64>,
    /// How many top candidates to report and select from.
    #[arg(long, help_heading = "Algorithm")]
    top_k: Option<usize>,
    /// Use this strategy for this plan instead of the state's: nearest-center, highest,
    /// random (the paper's), or surest (the sure pick: among the top-k grasps scored within
    /// --sure-tolerance of the best, the one the model's seal head is surest of; the
    /// best-ranked one for a baseline scorer).
    #[arg(long, value_parser = parse_strategy, help_heading = "Algorithm")]
    strategy: Option<Strategy>,
    /// Check the top k with the analytic metric on their observed patches and choose only
    /// among those it scores below this quality (N): a second opinion on leaks the network
    /// cannot see. With `--strategy surest`, the first of the sure pick's candidates (surest
    /// first) that passes, the measured rule at 3 N. Not the paper's; off by default.
    #[arg(long, value_name = "N", help_heading = "Algorithm")]
    check_below: Option<f64>,
    /// The surest strategy's tolerance (N; default 0.2, the measured one): grasps scored
    /// within it of the best count as equally good. 35 (F_N): the whole top k.
    #[arg(long, value_name = "N", help_heading = "Algorithm")]
    sure_tolerance: Option<f64>,
    /// Centre each patch on the cloud point the candidate was drawn at instead of on the
    /// surface's median height around it (how the training patches are centred, and the
    /// default): for comparing the two on your own data (plan/README.md).
    #[arg(long, help_heading = "Algorithm")]
    centre_on_point: bool,
    /// Estimate each object's mass and centre of mass from its points (a solid under the
    /// visible surface, 400 kg/m³) and rank the grasps the cup would drop in the lift after
    /// all the others (pulled off, slid off a tilted face, or the lip bent past its elastic
    /// limit): the label has no mass in it. `[load_check]` in --config sets the density,
    /// acceleration, limits and margin. Not the paper's; off by default.
    #[arg(long, help_heading = "Algorithm")]
    load_check: bool,
    /// The failure memory's radius (mm; default the cup radius; 0 turns it off): with
    /// --state, candidates this close to a remembered failed grasp (--forget-failures) rank
    /// after the others, so the next try lands elsewhere. Not the paper's.
    #[arg(long, value_name = "MM", help_heading = "Algorithm")]
    avoid_failed_mm: Option<f64>,
    /// With the failure memory: rank the spots near a failure after the other grasps predicted
    /// to seal only, not after every other candidate, so that the planner tries such a spot
    /// again rather than one predicted not to seal (the default ranks them last: in simulated
    /// picking a retry near a failure seldom succeeded; docs/picking.md).
    #[arg(long, help_heading = "Algorithm")]
    retry_near_failure: bool,
    /// When the failure memory forgets a failed grasp: where-moved (the default) keeps it past a
    /// success elsewhere until the surface there moves (in simulated picking 138 of 153 retries at
    /// a spot that failed before a success failed again); on-success forgets every failure at the
    /// next success. Not the paper's.
    #[arg(long, value_enum, value_name = "WHEN", help_heading = "Algorithm")]
    forget_failures: Option<ForgetArg>,
    /// The selected grasp moves onto the crest of the convex surface its points show (a
    /// quadric fitted under the cup) when the crest is at most MM away (default 3; 0 turns
    /// it off): a cup on a lying cylinder seals on a ridge about a millimetre wide, finer than
    /// the patch's cells. plan.json's `crest_step_mm` says how far it moved. Not the paper's.
    #[arg(long, value_name = "MM", help_heading = "Algorithm")]
    refine_crest: Option<f64>,

    /// The feedback state file: the strategy, the attempt and where grasps failed carry over
    /// between calls.
    #[arg(long, value_name = "FILE", help_heading = "Feedback")]
    state: Option<PathBuf>,
    /// Record the last trial's result (at the grasp the last plan selected) in --state and
    /// exit (no planning).
    #[arg(long, value_enum, requires = "state", help_heading = "Feedback")]
    feedback: Option<Feedback>,

    /// Plan this many times on the same input and print the median and p95 of each step
    /// (model loading excluded): the planning benchmark (`make bench-plan`).
    #[arg(long, value_name = "N", help_heading = "Output")]
    repeat: Option<usize>,
    /// Write the plan as JSON.
    #[arg(long, value_name = "FILE", help_heading = "Output")]
    out: Option<PathBuf>,
    /// Draw a top view: height map, candidates by quality, the top k and the selected grasp.
    #[arg(long, value_name = "FILE", help_heading = "Output")]
    png: Option<PathBuf>,
    /// Export every candidate: `--export suctionnet FILE.npz` (N×7 [score, approach, point]).
    #[arg(long, num_args = 2, value_names = ["FORMAT", "FILE"], help_heading = "Output")]
    export: Option<Vec<String>>,
}

fn parse_symmetries(s: &str) -> Result<u8, String> {
    match s.parse::<u8>() {
        Ok(n @ (1 | 2 | 4 | 8)) => Ok(n),
        _ => Err(format!(
            "{s:?}: expected 1 (one view), 2 (and its mirror), 4 (the quarter turns) or 8 (all)"
        )),
    }
}

fn parse_strategy(s: &str) -> Result<Strategy, String> {
    Strategy::ALL
        .into_iter()
        .find(|k| k.name() == s)
        .ok_or_else(|| format!("{s:?}: expected nearest-center, highest, random or surest"))
}

/// The JSON written by --out: the plan and where its scores came from.
#[derive(serde::Serialize)]
struct Output<'a> {
    #[serde(flatten)]
    plan: &'a suction_plan::Plan,
    model: Option<ModelRef>,
    config: &'a PlanConfig,
}

#[derive(serde::Serialize, Clone)]
struct ModelRef {
    run: String,
    /// SHA-256 of the weights (of an ensemble's `ensemble.json`, which holds its members').
    sha256: String,
    /// The views each score was averaged over.
    symmetries: u8,
    /// The network's weight in its mix with the run's trees; absent: the network alone.
    #[serde(skip_serializing_if = "Option::is_none")]
    trees_weight: Option<f32>,
}

impl Args {
    /// The planner settings the flags give, over `--config` (or the defaults).
    fn overrides(&self) -> Overrides {
        Overrides {
            radius_mm: self.radius_mm,
            candidates: self.candidates,
            seed: self.seed,
            smoothing_mm: self.smoothing_mm,
            top_k: self.top_k,
            check_below_n: self.check_below,
            sure_tolerance_n: self.sure_tolerance,
            table_z_m: self.table_z,
            centre_on_point: self.centre_on_point,
            load_check: self.load_check,
            avoid_failed_mm: self.avoid_failed_mm,
            retry_near_failure: self.retry_near_failure,
            forget_failures: self.forget_failures.map(ForgetFailures::from),
            refine_crest_mm: self.refine_crest,
        }
    }

    /// The scene input the flags name.
    fn input(&self) -> Result<Input> {
        match (&self.cloud, &self.depth) {
            (Some(c), None) => Ok(Input::Cloud { path: c.clone(), scale: self.scale }),
            (None, Some(d)) => Ok(Input::Depth {
                path: d.clone(),
                intrinsics: self.intrinsics.clone().expect("clap requires --intrinsics"),
                depth_scale: self.depth_scale,
                mask: self.mask.clone(),
            }),
            _ => bail!("give the scene as --cloud FILE, or as --depth FILE --intrinsics FILE"),
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let cfg = PlanConfig::read(a.config.as_deref())?.with(&a.overrides())?;
    if let Some(fb) = a.feedback {
        let path = a.state.as_deref().expect("clap requires --state");
        let mut state = FeedbackState::load(path, cfg.strategies.clone())?;
        state.record(if fb == Feedback::Success { Outcome::Success } else { Outcome::Failed });
        state.save(path)?;
        writeln!(
            std::io::stdout(),
            "recorded {} for attempt {}; next strategy: {}",
            if fb == Feedback::Success { "success" } else { "failure" },
            state.attempts.saturating_sub(1),
            state.strategy().name()
        )?;
        return Ok(());
    }
    let export = match a.export.as_deref() {
        None => None,
        Some([format, file]) if format == "suctionnet" => Some(PathBuf::from(file)),
        Some([format, _]) => bail!("--export {format:?}: the only export format is suctionnet"),
        Some(_) => unreachable!("clap takes two values"),
    };
    let kind = a.scorer.unwrap_or(if a.model.is_some() {
        ScorerKind::Model
    } else {
        ScorerKind::PlaneFit
    });
    let (mut scorer, model): (Box<dyn Scorer>, Option<ModelRef>) = match kind {
        ScorerKind::Model => {
            let Some(run) = a.model.as_deref() else {
                bail!("--scorer model needs --model RUN (a training run folder)")
            };
            let (s, m) = load_model(run, a.device, a.symmetries, a.no_trees)?;
            (s, Some(m))
        }
        ScorerKind::PlaneFit => (Box::new(PlaneFit { f_n: cfg.f_n }), None),
        ScorerKind::PatchMetric => (Box::new(PatchMetric { metric: Default::default() }), None),
        ScorerKind::Random => (Box::new(RandomScorer::new(cfg.seed, cfg.f_n)), None),
    };
    let cloud = a.input()?.read()?;
    let extrinsics = a.extrinsics.as_deref().map(Rigid::read).transpose()?;
    let mut state = match &a.state {
        Some(p) => FeedbackState::load(p, cfg.strategies.clone())?,
        None => FeedbackState::new(cfg.strategies.clone()),
    };
    // A one-off --strategy plans on a copy: the loop's own order and position stay as saved,
    // only the attempt count moves on.
    let mut planning = state.clone();
    if let Some(s) = a.strategy {
        (planning.order, planning.current) = (vec![s], 0);
    }
    if let Some(n) = a.repeat {
        let r = suction_plan::repeat::repeat(
            n,
            &cloud,
            extrinsics.as_ref(),
            scorer.as_mut(),
            &planning,
            &cfg,
        )?;
        write!(std::io::stdout(), "{}", r.table(&cloud))?;
        return Ok(());
    }
    let planned =
        suction_plan::plan(&cloud, extrinsics.as_ref(), scorer.as_mut(), &mut planning, &cfg)?;
    if let Some(p) = &a.state {
        state.attempts = planning.attempts;
        state.last_selected = planning.last_selected;
        state.save(p)?;
    }
    let plan = &planned.plan;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(out) = &a.out {
        let text = serde_json::to_string_pretty(&Output { plan, model, config: &cfg })? + "\n";
        suction_schema::write_atomic(out, text.as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(png) = &a.png {
        suction_plan::draw::write_top_view(&planned, cfg.radius_mm, cfg.f_n, png)?;
    }
    if let Some(npz) = &export {
        suction_plan::export::write_suctionnet(&planned, cfg.f_n, npz)?;
    }
    writeln!(std::io::stdout(), "{}", plan.summary())?;
    Ok(())
}

/// Checks a run folder without libtorch, so a wrong path fails the same way in every build.
/// Returns the model card and the file that identifies the weights: `model.safetensors`, or
/// an ensemble's `ensemble.json` (which holds the SHA-256 of every member's weights).
fn check_run(run: &Path) -> Result<(PathBuf, PathBuf)> {
    if !run.is_dir() {
        bail!(
            "{}: no such run folder (train one with `make train`, or pass --scorer plane-fit)",
            run.display()
        );
    }
    let ensemble = run.join("ensemble.json");
    if ensemble.is_file() {
        return Ok((ensemble.clone(), ensemble));
    }
    let (card, weights) = (run.join("model.json"), run.join("model.safetensors"));
    for f in [&card, &weights] {
        if !f.is_file() {
            bail!(
                "{}: not a finished training run (no {}); `suction-train train` writes it at the end",
                run.display(),
                f.file_name().unwrap().to_string_lossy()
            );
        }
    }
    Ok((card, weights))
}

#[cfg_attr(not(feature = "torch"), allow(dead_code))]
fn model_ref(
    run: &Path,
    weights: &Path,
    symmetries: u8,
    trees_weight: Option<f32>,
) -> Result<ModelRef> {
    let bytes = std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
    Ok(ModelRef {
        run: run.display().to_string(),
        sha256: suction_mesh::sha256_hex(&bytes),
        symmetries,
        trees_weight,
    })
}

#[cfg(feature = "torch")]
fn load_model(
    run: &Path,
    device: DeviceArg,
    symmetries: Option<u8>,
    no_trees: bool,
) -> Result<(Box<dyn Scorer>, ModelRef)> {
    use suction_train::config::DeviceChoice;
    let (_, weights) = check_run(run)?;
    let choice = match device {
        DeviceArg::Auto => DeviceChoice::Auto,
        DeviceArg::Cpu => DeviceChoice::Cpu,
        DeviceArg::Cuda => DeviceChoice::Cuda,
    };
    let dev = suction_train::infer::device(choice)?;
    let load =
        if no_trees { suction_train::Scorer::load_network } else { suction_train::Scorer::load };
    let scorer = load(run, dev).with_context(|| {
        format!("{}: cannot load the model (trained by an incompatible version?)", run.display())
    })?;
    let scorer = match symmetries {
        Some(n) => scorer.with_symmetries(n),
        None => scorer,
    };
    let (views, trees) = (scorer.symmetries(), scorer.trees_weight());
    Ok((Box::new(scorer), model_ref(run, &weights, views, trees)?))
}

#[cfg(not(feature = "torch"))]
fn load_model(
    run: &Path,
    _device: DeviceArg,
    _symmetries: Option<u8>,
    _no_trees: bool,
) -> Result<(Box<dyn Scorer>, ModelRef)> {
    check_run(run)?;
    bail!(
        "this `suction` was built without libtorch, so it cannot run {}: run `make build-torch` and use \
         target/release/suction-torch (or cargo build --release -p suction-cli --features torch), or plan with --scorer plane-fit|patch-metric",
        run.display()
    )
}

#[cfg(all(test, not(feature = "torch")))]
mod tests {
    use super::*;

    #[test]
    fn a_missing_or_unfinished_run_folder_is_named() {
        let d = tempfile::tempdir().unwrap();
        let e = check_run(&d.path().join("nope")).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("no such run folder"), "{e}");
        let e = check_run(d.path()).unwrap_err().to_string();
        assert!(e.contains("model.json"), "{e}");
        std::fs::write(d.path().join("model.json"), "{}").unwrap();
        std::fs::write(d.path().join("model.safetensors"), "").unwrap();
        let e = load_model(d.path(), DeviceArg::Cpu, None, false).err().unwrap().to_string();
        assert!(e.contains("without libtorch") && e.contains("make build-torch"), "{e}");
    }
    #[test]
    fn symmetries_must_be_a_view_count() {
        assert_eq!(parse_symmetries("4"), Ok(4));
        for bad in ["0", "3", "16", "two"] {
            let e = parse_symmetries(bad).unwrap_err();
            assert!(e.contains(bad) && e.contains("quarter turns"), "{e}");
        }
    }
}

#[cfg(all(test, feature = "torch"))]
mod torch_tests {
    use super::*;

    #[test]
    fn an_incompatible_model_folder_is_named() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("model.json"), r#"{"model": "not a card"}"#).unwrap();
        std::fs::write(d.path().join("model.safetensors"), "junk").unwrap();
        let e = format!("{:#}", load_model(d.path(), DeviceArg::Cpu, None, false).err().unwrap());
        assert!(
            e.contains("cannot load the model") && e.contains(&d.path().display().to_string()),
            "{e}"
        );
    }
}
