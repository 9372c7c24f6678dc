//! `suction-eval`: architecture sweeps and the noise study, locally or as a Slurm job array.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use suction_batch::SlurmJob;
use suction_eval::sweep::MemberState;
use suction_eval::{Sweep, SweepConfig, report};
use suction_schema::preset::Origin;

/// Architecture sweeps (Fig. 9, Table 1) and the noise-robustness study (Fig. 10, Table 5) of
/// the grasp-quality CNN, written up as reports/<name>/index.md.
///
/// A sweep trains every member (one model each) into OUT/members/<id>/, then scores the
/// noise study and writes the report. Interrupted, it resumes: finished members are skipped,
/// a member killed mid-training continues from its last epoch.
///
/// Examples:
///   suction-eval sweep --preset default --data shards/default --out reports/default
///   suction-eval status --out reports/default
///   suction-eval slurm --preset paper --data shards/paper --out reports/paper --submit
///   suction-eval picking --levels 1-6 --episodes 3 --model runs/default --out reports/picking
#[derive(Parser)]
#[command(name = "suction-eval", version, max_term_width = 100, verbatim_doc_comment)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args)]
struct Which {
    /// paper (200 epochs per member: GPU or cluster), default (under 2 hours on 2 CPU cores)
    /// or tiny (seconds). Ignored when OUT already holds a sweep and neither --preset nor
    /// --config is given.
    #[arg(long, conflicts_with = "config")]
    preset: Option<String>,
    /// A sweep config (TOML; any sweep's sweep.toml is one).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The dataset folder (a finished one, with _manifest.json).
    #[arg(long, default_value = "shards/default")]
    data: PathBuf,
    /// The sweep folder. Default: reports/<name>.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Train and evaluate every member (skipping finished ones), then write the report.
    Sweep {
        #[command(flatten)]
        which: Which,
        /// Only train and evaluate the members, no report.
        #[arg(long)]
        no_report: bool,
    },
    /// Train and evaluate one member of an existing sweep (what a Slurm array task runs).
    Member {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
        /// Member index (see `status`); default $SLURM_ARRAY_TASK_ID.
        #[arg(long, env = "SLURM_ARRAY_TASK_ID")]
        index: usize,
        /// Stop checkpointed after this epoch (resumable).
        #[arg(long)]
        stop_after: Option<u32>,
    },
    /// Write the report of a sweep whose members are all done.
    Report {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// List the members of a sweep and how far each has got.
    Status {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write (and with --submit, submit) a Slurm job array, one task per member, and a
    /// dependent job that writes the report.
    Slurm {
        #[command(flatten)]
        which: Which,
        /// Tasks running at once.
        #[arg(long, default_value_t = 16)]
        parallel: u64,
        /// CPUs per task.
        #[arg(long, default_value_t = 4)]
        cpus_per_task: u32,
        /// Wall-time limit per task (a requeued task resumes from its checkpoint).
        #[arg(long, default_value = "24:00:00")]
        time: String,
        /// Extra #SBATCH lines, e.g. --extra=--partition=gpu --extra=--gres=gpu:1.
        #[arg(long)]
        extra: Vec<String>,
        /// Submit with sbatch.
        #[arg(long)]
        submit: bool,
    },
    /// The simulated random-picking benchmark (the paper's Table 4): every planner at every
    /// clutter level on the same seeded scenes, plan → execute on the true scene until each
    /// scene is clear, then OUT/index.md, summary.csv and success.png. Resumable: finished
    /// episodes are kept; the same command continues.
    ///
    /// Example: suction-eval picking --levels 1-6 --episodes 3 --model runs/default
    Picking(PickingArgs),
    /// How well each scorer ranks the planner's own candidates in rendered picking scenes:
    /// the first view of each benchmark scene, the candidates CNNB-CL draws and crops,
    /// scored by the model (and, when the run has trees.json, the model + trees and the trees
    /// alone), the plane fit and the patch metric, against each candidate's label on the
    /// true scene. Writes OUT/ranking/index.md and scenes.csv (with --candidates, every
    /// candidate's label and scores: candidates.csv). OUT may be a picking benchmark folder:
    /// its scenes are reused.
    ///
    /// Example: suction-eval ranking --model runs/ycb --levels 1-6 --scenes 20 --out reports/picking
    Ranking(RankingArgs),
}

#[derive(Args)]
struct RankingArgs {
    /// The trained model's run folder.
    #[arg(long)]
    model: PathBuf,
    /// Clutter levels: 1-6, 3 or 1,3,6 (4–6 use the YCB meshes).
    #[arg(long, default_value = "1-6")]
    levels: String,
    /// Scenes per level.
    #[arg(long, default_value_t = 10)]
    scenes: u64,
    /// The benchmark folder whose scenes are used (created when absent).
    #[arg(long, default_value = "reports/picking")]
    out: PathBuf,
    /// The YCB mesh folder of the typical levels (a new folder only).
    #[arg(long, default_value = "../shared/meshes/ycb")]
    typical_meshes: PathBuf,
    /// Seed of the scenes (a new folder only).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write every candidate's label and scores (candidates.csv) and both of its patches
    /// (camera.f32: as the planner cropped it; dataset.f32: as the generator renders it), 363
    /// little-endian float32 values each in the dataset's layout, in candidates.csv's order.
    #[arg(long)]
    candidates: bool,
    /// Where the model runs: cpu, cuda or auto.
    #[arg(long, default_value = "cpu")]
    device: suction_train::config::DeviceChoice,
}

#[derive(Args)]
struct PickingArgs {
    /// Clutter levels: 1-6, 3 or 1,3,6 (4–6 use the YCB meshes).
    #[arg(long, default_value = "1-6")]
    levels: String,
    /// Planners, comma-separated, or all: random, highest, pickit, plane-fit, patch-metric,
    /// cnn-no-feedback, cnnb-cl, cnnb-cl-surest (CNNB-CL picking the surest seal of its top
    /// 10 first), cnnb-cl-checked (that, among the top 10 the analytic metric on the observed
    /// patch scores below 3 N), cnnb-cl-load (CNNB-CL whose top 10 are the grasps the cup can
    /// lift the object by, from its estimated mass), oracle. With `all` and no --model the CNN
    /// planners are left out. More planners, levels or episodes may be added to a finished
    /// --out: only the new cells and episodes run.
    #[arg(long, default_value = "all")]
    planners: String,
    /// Episodes per level and planner.
    #[arg(long, default_value_t = 3)]
    episodes: u64,
    /// The benchmark folder.
    #[arg(long, default_value = "reports/picking")]
    out: PathBuf,
    /// The trained model's run folder (for the CNN planners).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The YCB mesh folder of the typical levels.
    #[arg(long, default_value = "../shared/meshes/ycb")]
    typical_meshes: PathBuf,
    /// Seed of the scenes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the model runs: cpu, cuda or auto.
    #[arg(long, default_value = "cpu")]
    device: suction_train::config::DeviceChoice,
    /// Run only this cell (level × planner, see the log) of the folder's benchmark: what a
    /// Slurm array task runs.
    #[arg(long)]
    cell: Option<usize>,
    /// Only (re)write the report of the folder's benchmark.
    #[arg(long)]
    report_only: bool,
    /// Write (with --submit, submit) a Slurm job array, one task per cell, and a report job.
    #[arg(long)]
    slurm: bool,
    /// Submit the Slurm scripts with sbatch.
    #[arg(long, requires = "slurm")]
    submit: bool,
    /// Wall-time limit per Slurm task.
    #[arg(long, default_value = "04:00:00")]
    time: String,
    /// Extra #SBATCH lines.
    #[arg(long)]
    extra: Vec<String>,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", suction_schema::describe_error(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

fn log(line: &str) {
    eprintln!("{line}");
}

impl Which {
    /// Creates or opens the sweep.
    fn open(&self) -> Result<Sweep> {
        let saved = self.out.as_ref().map(|o| o.join(suction_eval::sweep::CONFIG_FILE));
        let (cfg, origin) = suction_schema::preset::resolve::<SweepConfig>(
            self.config.as_deref(),
            self.preset.as_deref(),
            saved.as_deref(),
        )?;
        match (origin, &self.out) {
            // Continuing a sweep: its own record of the dataset, checked against the manifest.
            (Origin::Saved(_), Some(out)) => Ok(Sweep::open(out)?),
            (_, out) => {
                let out = out.clone().unwrap_or_else(|| Path::new("reports").join(&cfg.name));
                Ok(Sweep::create(&out, cfg, &self.data)?)
            }
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Picking(a) => picking(a),
        Command::Ranking(a) => ranking(a),
        Command::Sweep { which, no_report } => {
            let sweep = which.open()?;
            let members = sweep.members();
            log(&format!(
                "sweep {} over {}: {} members into {}",
                sweep.config.name,
                sweep.data.path.display(),
                members.len(),
                sweep.dir.display()
            ));
            for i in 0..members.len() {
                log(&format!("[{}/{}] {}", i + 1, members.len(), members[i].id));
                sweep.run_member(i, None, true, log)?;
            }
            if !no_report {
                let path = report::write_report(&sweep)?;
                log(&format!("wrote {}", path.display()));
                writeln!(std::io::stdout(), "{}", path.display())?;
            }
            Ok(())
        }
        Command::Member { out, index, stop_after } => {
            let sweep = Sweep::open(&out)?;
            match sweep.run_member(index, stop_after, false, log)? {
                Some(_) => Ok(()),
                None => {
                    log("stopped; run the same command again to continue");
                    Ok(())
                }
            }
        }
        Command::Report { out } => {
            let sweep = Sweep::open(&out)?;
            let path = report::write_report(&sweep)?;
            writeln!(std::io::stdout(), "{}", path.display())?;
            Ok(())
        }
        Command::Status { out } => {
            let sweep = Sweep::open(&out)?;
            let mut o = std::io::stdout().lock();
            for (i, m) in sweep.members().iter().enumerate() {
                let state = match sweep.state(m) {
                    MemberState::NotStarted => "not started".to_string(),
                    MemberState::Training(e) => format!("epoch {e}/{}", m.train.epochs),
                    MemberState::Trained => "trained, not evaluated".into(),
                    MemberState::Done => "done".into(),
                };
                writeln!(o, "{i:>3}  {:<24} {state}", m.id)?;
            }
            Ok(())
        }
        Command::Slurm { which, parallel, cpus_per_task, time, extra, submit } => {
            let sweep = which.open()?;
            let exe = std::env::current_exe()?.canonicalize()?;
            let job =
                SlurmJob { name: String::new(), tasks: 0, parallel, cpus_per_task, time, extra };
            if sweep.members().is_empty() {
                bail!("the sweep has no members");
            }
            eprintln!("{} members, one array task each", sweep.members().len());
            let chain = sweep.slurm_chain(&exe, job, submit)?;
            let Some((jid, rid)) = chain.submitted else { return Ok(()) };
            writeln!(std::io::stdout(), "{jid} {rid}")?;
            eprintln!("submitted array job {jid} and report job {rid}");
            Ok(())
        }
    }
}

fn picking(a: PickingArgs) -> Result<()> {
    use suction_picking::{Bench, BenchConfig, ShapeCache};
    let bench = if a.cell.is_some() || a.report_only {
        Bench::open(&a.out).with_context(|| {
            format!(
                "{}: --cell and --report-only need an existing benchmark folder",
                a.out.display()
            )
        })?
    } else {
        let levels = suction_eval::picking::parse_levels(&a.levels)
            .map_err(|e| anyhow::anyhow!("--levels {e}"))?;
        let mut planners = suction_eval::picking::parse_planners(&a.planners)
            .map_err(|e| anyhow::anyhow!("--planners: {e}"))?;
        if a.model.is_none() && planners.iter().any(|p| p.needs_model()) {
            if a.planners.trim() != "all" {
                bail!(
                    "the CNN planners need a trained model: pass --model RUN (make train writes runs/default)"
                );
            }
            eprintln!(
                "no --model: leaving the CNN planners (cnn-no-feedback, cnnb-cl, cnnb-cl-surest, cnnb-cl-checked, cnnb-cl-load) out"
            );
            planners.retain(|p| !p.needs_model());
        }
        if levels.iter().any(|&l| l >= 4) && !a.typical_meshes.is_dir() {
            bail!(
                "levels 4–6 use the YCB meshes at {}, which is absent: run `make meshes` and pass --typical-meshes meshes/ycb, or choose --levels 1-3",
                a.typical_meshes.display()
            );
        }
        let mut cfg = BenchConfig::new(levels, planners, a.episodes);
        cfg.seed = a.seed;
        cfg.typical_meshes = std::fs::canonicalize(&a.typical_meshes)
            .unwrap_or(a.typical_meshes.clone())
            .display()
            .to_string();
        cfg.model = match &a.model {
            Some(m) => Some(
                std::fs::canonicalize(m)
                    .with_context(|| format!("--model {}: no such run folder", m.display()))?
                    .display()
                    .to_string(),
            ),
            None => None,
        };
        Bench::create(&a.out, cfg)?
    };
    let cells = bench.cells();
    if a.slurm {
        let exe = std::env::current_exe()?.canonicalize()?;
        let device = a.device.to_string();
        let chain =
            suction_eval::picking::slurm_chain(&bench, &exe, &device, a.time, a.extra, a.submit)?;
        eprintln!(
            "{} cells (level × planner), one array task each: {}",
            cells.len(),
            chain.array.parent().unwrap_or(&bench.dir).display()
        );
        if let Some((jid, rid)) = chain.submitted {
            writeln!(std::io::stdout(), "{jid} {rid}")?;
        }
        return Ok(());
    }
    let mut model = match &bench.config.model {
        Some(run) if bench.config.planners.iter().any(|p| p.needs_model()) => {
            let dev = suction_train::infer::device(a.device)?;
            Some(suction_train::Scorer::load(Path::new(run), dev).with_context(|| {
                format!("{run}: cannot load the model (trained by an incompatible version?)")
            })?)
        }
        _ => None,
    };
    if !a.report_only {
        let mut shapes = ShapeCache::default();
        let which: Vec<usize> = match a.cell {
            Some(c) => vec![c],
            None => (0..cells.len()).collect(),
        };
        for i in which {
            if let Some((l, p)) = cells.get(i) {
                log(&format!("[cell {i}/{}] level {l}, {}", cells.len(), p.name()));
            }
            let scorer = model.as_mut().map(|m| m as &mut dyn suction_plan::score::Scorer);
            bench.run_cell(i, scorer, &mut shapes, &mut |line| log(line))?;
        }
        if a.cell.is_some() {
            return Ok(());
        }
    }
    let note = model_note(&bench.config, model.as_ref());
    let cells = suction_picking::report::summarize(&bench.records());
    let chart = bench.dir.join("success.png");
    suction_eval::picking::write_chart(&chart, &cells)?;
    let (path, _) = bench.write_report(Some("success.png"), Some(&note))?;
    writeln!(std::io::stdout(), "{}", path.display())?;
    Ok(())
}

fn ranking(a: RankingArgs) -> Result<()> {
    use suction_eval::ranking::{
        SceneScore, candidates_csv, csv, markdown, score_scene, summarize,
    };
    use suction_picking::{Bench, BenchConfig, ShapeCache, rank_scene};
    use suction_plan::score::{PatchMetric, PlaneFit};
    let levels = suction_eval::picking::parse_levels(&a.levels)
        .map_err(|e| anyhow::anyhow!("--levels {e}"))?;
    let dev = suction_train::infer::device(a.device)?;
    let load = |load: fn(&Path, tch::Device) -> Result<suction_train::Scorer, _>| {
        load(&a.model, dev).with_context(|| {
            format!(
                "{}: cannot load the model (trained by an incompatible version?)",
                a.model.display()
            )
        })
    };
    let mut network = load(suction_train::Scorer::load_network)?;
    let mut trees = suction_train::trees::Trees::load_from_run(&a.model)?;
    let mut mixed = match trees {
        Some(_) => Some(load(suction_train::Scorer::load)?),
        None => None,
    };
    let bench = if a.out.join(suction_picking::bench::CONFIG_FILE).exists() {
        Bench::open(&a.out)?
    } else {
        if levels.iter().any(|&l| l >= 4) && !a.typical_meshes.is_dir() {
            bail!(
                "levels 4–6 use the YCB meshes at {}, which is absent: run `make meshes` and pass --typical-meshes meshes/ycb, or choose --levels 1-3",
                a.typical_meshes.display()
            );
        }
        let mut cfg = BenchConfig::new(levels.clone(), Vec::new(), a.scenes);
        cfg.seed = a.seed;
        cfg.typical_meshes = std::fs::canonicalize(&a.typical_meshes)
            .unwrap_or(a.typical_meshes.clone())
            .display()
            .to_string();
        Bench::create(&a.out, cfg)?
    };
    let cfg = bench.config.episode.clone();
    let f_n = cfg.plan.f_n;
    let mut plane = PlaneFit { f_n };
    let mut patch = PatchMetric { metric: cfg.exec.metric.clone() };
    let mut scorers: Vec<&mut dyn suction_plan::score::Scorer> = vec![&mut network];
    if let (Some(m), Some(t)) = (mixed.as_mut(), trees.as_mut()) {
        scorers.push(m);
        scorers.push(t);
    }
    scorers.push(&mut plane);
    scorers.push(&mut patch);
    let names: Vec<String> = scorers.iter().map(|s| s.name()).collect();
    log(&format!("scorers: {}", names.join(", ")));
    let dir = bench.dir.join("ranking");
    let mut shapes = ShapeCache::default();
    let mut scores: Vec<SceneScore> = Vec::new();
    let mut all_candidates = String::new();
    let (mut camera, mut dataset): (Vec<u8>, Vec<u8>) = (Vec::new(), Vec::new());
    for &level in &levels {
        for e in 0..a.scenes {
            let scene = bench.scene(level, e)?;
            let (c, views) = rank_scene(&scene, e, &mut scorers, &mut shapes, &cfg)
                .with_context(|| format!("level {level}, scene {e}"))?;
            let rows: Vec<SceneScore> =
                views.iter().map(|v| score_scene(&c, v, f_n as f32)).collect();
            log(&format!(
                "level {level} scene {e}: {} candidates, {} sealing; pick regret {}",
                c.positions.len(),
                rows.first().map_or(0, |r| r.sealing),
                rows.iter()
                    .map(|r| format!("{:.2}", r.pick_regret))
                    .collect::<Vec<_>>()
                    .join(" / ")
            ));
            if a.candidates {
                all_candidates += &candidates_csv(&c, &views, all_candidates.is_empty());
                camera.extend(c.patches.iter().flat_map(|v| v.to_le_bytes()));
                dataset.extend(c.dataset_patches.iter().flat_map(|v| v.to_le_bytes()));
            }
            scores.extend(rows);
        }
    }
    let summary = summarize(&scores);
    let table = markdown(&summary);
    let text = format!(
        "# Ranking the planner's candidates\n\nModel `{}`; scenes of `{}` (the first view of each, as a picking episode's first attempt sees it: {} per level); candidates drawn and cropped by CNNB-CL's planner, each labelled by the metric on the true scene (neighbours and table included). Mean over scenes; `top-10` tie-aware; `regret@1` the label of the best-scored candidate minus the scene's best; `pick` the grasp the planner selects (smoothed scores, first strategy); confident leak: predicted < 1 N, labelled > 5 N. The *dataset-style* columns score the same candidates, with the same labels, on patches rendered as the dataset generator renders them (Algorithm 1 on the true scene, the generator's noise): the difference to the first columns is what the camera costs the scorer. *First attempt lifts*: the selected grasp executed as the episode's first attempt would be (same wrist rotation, support and lift rules, `docs/picking.md`); it depends on more than the label (support, the lift's load at the object's centre of mass), so a better ranking of the label need not raise it.\n\n{}\n\n{table}",
        a.model.display(),
        bench.dir.display(),
        a.scenes,
        run_note(&a.model.display().to_string(), mixed.as_ref().unwrap_or(&network)),
    );
    let write = |name: &str, body: &[u8]| {
        let path = dir.join(name);
        std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
        suction_schema::write_atomic(&path, body).with_context(|| format!("{}", path.display()))
    };
    write("scenes.csv", csv(&scores).as_bytes())?;
    if a.candidates {
        write("candidates.csv", all_candidates.as_bytes())?;
        write("camera.f32", &camera)?;
        write("dataset.f32", &dataset)?;
    }
    write("index.md", text.as_bytes())?;
    writeln!(std::io::stdout(), "{table}")?;
    Ok(())
}

/// What the report says about the model behind the CNN planners, under-training included.
fn model_note(cfg: &suction_picking::BenchConfig, model: Option<&suction_train::Scorer>) -> String {
    match (&cfg.model, model) {
        (Some(run), Some(m)) => run_note(run, m),
        _ => "The CNN planners did not run (no --model): train one with `make train` and pass MODEL=runs/default.".into(),
    }
}

/// [`model_text`] for the loaded model of `run`, with its evaluation on another dataset when
/// the run folder has one.
fn run_note(run: &str, m: &suction_train::Scorer) -> String {
    let fresh = suction_train::evaluation::other_dataset_evaluations(
        Path::new(run),
        &m.card.dataset_manifest_sha256,
        m.symmetries(),
        m.trees_weight(),
    );
    model_text(run, &m.card, m.trees_weight(), fresh.first())
}

/// Issue 9's ranking target: top-10-of-2,000 precision on a dataset the model never saw.
const TOP10_TARGET: f64 = 0.45;

/// [`model_note`]'s text for the model in `run` with this card and, when the run folder has
/// one, its evaluation on another dataset (`suction-train evaluate`), which is the number the
/// targets are checked on; the card's own numbers come from its training set's test split,
/// which reads higher.
fn model_text(
    run: &str,
    c: &suction_train::ModelCard,
    trees_weight: Option<f32>,
    fresh: Option<&suction_train::evaluation::Evaluation>,
) -> String {
    let mut s = format!(
        "The CNN planners use the model in `{run}` ({} parameters, trained {} epochs on `{}`; {}). \
         On its dataset's held-out test split its sealed Spearman is {:.3} and top-10-of-2,000 precision {:.3}",
        c.parameters,
        c.epochs,
        c.dataset,
        c.convergence.reason,
        c.metrics.spearman_sealed,
        c.metrics.top10_precision,
    );
    if let Some(w) = trees_weight {
        s += &format!(
            " (the network alone); the planners score with it mixed with the gradient-boosted \
             trees fitted beside it (`trees.json`, network weight {w})"
        );
        // Cards written since the trees joined the `default` preset hold the mix's numbers.
        if let Some(t) = c.trees.as_ref().filter(|t| t.weight == w) {
            s += &format!(
                ", which read {:.3} and {:.3} on the same rows",
                t.metrics.spearman_sealed, t.metrics.top10_precision
            );
        }
    }
    if let Some(e) = fresh {
        s += &format!(
            "; on `{}`, a dataset it was not trained on ({} rows, `suction-train evaluate`), {:.3} and {:.3}",
            e.dataset, e.metrics.rows, e.metrics.spearman_sealed, e.metrics.top10_precision
        );
    }
    s += ": ";
    s += &verdict(
        c.convergence.converged,
        fresh.map(|e| e.metrics.top10_precision),
        c.metrics.top10_precision,
    );
    s
}

/// How to read the CNN rows: whether the model converged and, on the unseen dataset when
/// there is one (else on its own test split, which reads higher), whether it reaches the
/// top-10 target.
fn verdict(converged: bool, fresh_top10: Option<f64>, split_top10: f64) -> String {
    if !converged {
        return "**the model did not converge (under-trained)**, so the CNN rows understate the method.".into();
    }
    let below = "so the CNN rows measure this model, not the method's ceiling.";
    let target = format!("issue 9's ranking target (top-10-of-2,000 ≥ {TOP10_TARGET})");
    let on = match fresh_top10 {
        Some(t) if t >= TOP10_TARGET => {
            format!("and on the unseen dataset the network reaches {target}.")
        }
        Some(_) => format!("but on the unseen dataset the network is below {target}, {below}"),
        None if split_top10 < TOP10_TARGET => {
            format!("but on those rows the network is below {target}, {below}")
        }
        None => format!(
            "and on those rows the network reaches {target}. The issue checks it on a fresh dataset made with another seed (`suction-train evaluate --model RUN --data FRESH --rows all`, see train/README.md), which reads lower, so read the CNN rows as this model's, not as the target met."
        ),
    };
    format!("the training converged by its plateau test, {on}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_judges_the_target_on_unseen_rows_first() {
        assert!(verdict(false, Some(0.9), 0.9).contains("did not converge"));
        assert!(verdict(true, Some(0.46), 0.3).contains("unseen dataset the network reaches"));
        // A test split above the target does not count when an unseen dataset is below it.
        assert!(verdict(true, Some(0.40), 0.5).contains("unseen dataset the network is below"));
        assert!(verdict(true, None, 0.40).contains("on those rows the network is below"));
        let split_only = verdict(true, None, 0.5);
        assert!(split_only.contains("not as the target met"), "{split_only}");
    }
}
