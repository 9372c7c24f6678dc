//! `suction generate | finalize | verify | stats | slurm`: the dataset commands.

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use suction_dataset::slurm::{self, SlurmJob};
use suction_dataset::stats::{BINS, QUANTILES, dataset_stats};
use suction_dataset::{Dataset, DatasetConfig, Progress, ShardSummary, VerifyDepth};

/// Which dataset: a preset or a config file, with overrides.
#[derive(clap::Args)]
pub struct Which {
    /// A named preset: paper (2.3 M examples, YCB paper list from meshes/ycb), default (2.3 M,
    /// built-in meshes), tiny (3,000 examples, shards of 1,000 rows), scenes (2.3 M scene
    /// examples: the planner's candidates on rendered scenes of the paper's meshes, labelled on
    /// the true scene) or scenes-mix (half scenes, half paper object examples).
    #[arg(long, conflicts_with = "config")]
    preset: Option<String>,
    /// A dataset config file (TOML; `_config.toml` of any dataset is one).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override the mesh source: `builtin` or a folder of meshes (or YCB objects).
    #[arg(long)]
    meshes: Option<String>,
    /// Override the number of examples.
    #[arg(long)]
    examples: Option<u64>,
    /// Output folder. Default: shards/<name>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Leave out the picking benchmark's half of the objects (15 YCB objects and 6 built-in
    /// shapes, listed in `suction_mesh::split`; added to `meshes.exclude`), so that a model
    /// trained on this dataset has never seen the objects `make bench-picking` picks.
    #[arg(long)]
    hold_out_benchmark: bool,
    /// Keep only the picking benchmark's half of the objects (every other mesh of the source is
    /// added to `meshes.exclude`): with another --seed, a fresh dataset of the objects a model
    /// trained with --hold-out-benchmark never saw (`make evaluate-fresh`).
    #[arg(long, conflicts_with = "hold_out_benchmark")]
    benchmark_objects_only: bool,
    /// Override the dataset seed. Every random draw derives from (seed, example index), so
    /// another seed gives fresh rows of the same config.
    #[arg(long)]
    seed: Option<u64>,
}

impl Which {
    /// The resolved config and output folder. With neither a preset nor a config, an
    /// existing `<out>/_config.toml` is used (resuming), else the `default` preset.
    fn resolve(&self) -> Result<(DatasetConfig, PathBuf)> {
        let saved = self.out.as_ref().map(|o| o.join(suction_schema::layout::CONFIG));
        let (mut cfg, _) = suction_schema::preset::resolve::<DatasetConfig>(
            self.config.as_deref(),
            self.preset.as_deref(),
            saved.as_deref(),
        )?;
        if let Some(m) = &self.meshes {
            cfg.meshes.source = m.clone();
        }
        if let Some(n) = self.examples {
            cfg.examples = n;
        }
        if let Some(seed) = self.seed {
            cfg.seed = seed;
        }
        let mut exclude = Vec::new();
        if self.hold_out_benchmark {
            exclude = suction_mesh::split::benchmark_exclusions();
        }
        if self.benchmark_objects_only {
            let set = suction_mesh::MeshSet::parse(&cfg.meshes.source);
            exclude = suction_mesh::split::training_half_exclusions(&set)
                .with_context(|| format!("listing the meshes of {}", cfg.meshes.source))?;
        }
        for name in exclude {
            if !cfg.meshes.exclude.contains(&name) {
                cfg.meshes.exclude.push(name);
            }
        }
        cfg.validate().context("invalid dataset config")?;
        let out = self.out.clone().unwrap_or_else(|| PathBuf::from("shards").join(&cfg.name));
        Ok((cfg, out))
    }
}

#[derive(clap::Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    which: Which,
    /// Only these shards, `A..B` (end exclusive). Default: all.
    #[arg(long, conflicts_with_all = ["task"])]
    shards: Option<String>,
    /// Batch task index: generate the task's share of the shards (with --tasks).
    #[arg(long, requires = "tasks")]
    task: Option<u64>,
    /// Number of batch tasks the shards are split over.
    #[arg(long)]
    tasks: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

struct CliProgress {
    bar: Option<ProgressBar>,
    total: u64,
    done: AtomicU64,
    start: Instant,
    last_log: Mutex<Instant>,
}

impl CliProgress {
    fn new(total: u64, shards: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} examples ({per_sec}, ETA {eta}) {msg}")
                    .expect("valid template"),
            );
            b.set_message(format!("0/{shards} shards"));
            b
        });
        Self {
            bar,
            total,
            done: AtomicU64::new(0),
            start: Instant::now(),
            last_log: Mutex::new(Instant::now()),
        }
    }
    fn tick(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        match &self.bar {
            Some(b) => b.set_position(done),
            None => {
                let mut last = self.last_log.lock().expect("not poisoned");
                if last.elapsed() >= Duration::from_secs(10) || done == self.total {
                    *last = Instant::now();
                    let rate = done as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
                    let eta = (self.total - done) as f64 / rate.max(1e-9);
                    eprintln!(
                        "progress: {done}/{} examples, {rate:.0} examples/s, ETA {eta:.0} s",
                        self.total
                    );
                }
            }
        }
    }
}

impl Progress for CliProgress {
    fn skipped(&self, index: u64, rows: u64) {
        if self.bar.is_none() {
            eprintln!("shard {index}: present and verified, skipped");
        }
        self.tick(rows);
    }
    fn examples(&self, n: u64) {
        self.tick(n);
    }
    fn written(&self, s: &ShardSummary) {
        match &self.bar {
            Some(b) => b.set_message(format!("shard {} written", s.index)),
            None => eprintln!("shard {}: wrote {} rows, {} bytes", s.index, s.rows, s.bytes),
        }
    }
}

fn parse_range(s: &str) -> Result<std::ops::Range<u64>> {
    let (a, b) = s.split_once("..").with_context(|| format!("--shards {s:?}: expected A..B"))?;
    Ok(a.trim().parse()?..b.trim().parse()?)
}

pub fn generate(a: GenerateArgs) -> Result<()> {
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .context("setting the thread count")?;
    }
    let (cfg, out) = a.which.resolve()?;
    let base = std::env::current_dir()?;
    let ds = Dataset::create(&out, cfg, &base)?;
    let count = ds.shard_count();
    let range = match (&a.shards, a.task, a.tasks) {
        (Some(s), _, _) => parse_range(s)?,
        (None, Some(t), Some(n)) => {
            if t >= n {
                bail!("--task {t} is out of range for --tasks {n}");
            }
            slurm::task_shards(t, n, count)
        }
        _ => 0..count,
    };
    let examples: u64 =
        range.clone().map(|k| ds.config.shard_rows(k).end - ds.config.shard_rows(k).start).sum();
    eprintln!(
        "dataset {} in {}: shards {}..{} of {count} ({examples} examples), {} meshes, {} threads",
        ds.config.name,
        out.display(),
        range.start,
        range.end,
        ds.meshes().len(),
        rayon::current_num_threads()
    );
    let progress = CliProgress::new(examples, range.end - range.start);
    let t0 = Instant::now();
    let summaries = ds.generate(range.clone(), &progress)?;
    if let Some(b) = &progress.bar {
        b.finish_and_clear();
    }
    let bytes: u64 = summaries.iter().map(|s| s.bytes).sum();
    let rows: u64 = summaries.iter().map(|s| s.rows).sum();
    let secs = t0.elapsed().as_secs_f64();
    eprintln!(
        "done: {rows} examples in {} shards, {:.1} MB ({:.0} bytes/example), {secs:.1} s",
        summaries.len(),
        bytes as f64 / 1e6,
        bytes as f64 / rows.max(1) as f64
    );
    if range == (0..count) {
        finish(&ds)?;
    } else {
        eprintln!(
            "not finalizing: this run covered only part of the shards (run `suction finalize --out {}` when all are done)",
            out.display()
        );
    }
    Ok(())
}

fn finish(ds: &Dataset) -> Result<()> {
    let problems = ds.finalize()?;
    if problems.is_empty() {
        eprintln!("finalized: {} (_manifest.json, _SUCCESS)", ds.dir.display());
        return Ok(());
    }
    for (k, p) in &problems {
        eprintln!("shard {k}: {p}");
    }
    bail!(
        "{} of {} shards are missing or bad; run generate again to fill them in",
        problems.len(),
        ds.shard_count()
    )
}

#[derive(clap::Args)]
pub struct OutArg {
    /// The dataset folder.
    #[arg(long, visible_alias = "data", default_value = "shards/default")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct MigrateArgs {
    /// A dataset folder written before side files were prefixed with `_`.
    dir: PathBuf,
}

/// Renames a first-layout dataset's side files (`config.toml` → `_config.toml`, summaries into
/// `_summaries/`, …); the shards are not touched, so hashes and the manifest stay valid.
pub fn migrate(a: MigrateArgs) -> Result<()> {
    if !a.dir.is_dir() {
        bail!("{}: no such dataset folder", a.dir.display());
    }
    let done = suction_schema::layout::migrate(&a.dir)
        .with_context(|| format!("migrating {}", a.dir.display()))?;
    if done.is_empty() {
        eprintln!("{}: already in the current layout", a.dir.display());
    } else {
        eprintln!(
            "{}: renamed {} side files; pandas and pyarrow now read the folder as it is",
            a.dir.display(),
            done.len()
        );
    }
    Ok(())
}

pub fn finalize(a: OutArg) -> Result<()> {
    let ds = Dataset::open(&a.out, &std::env::current_dir()?)?;
    finish(&ds)
}

#[derive(clap::Args)]
pub struct VerifyArgs {
    #[command(flatten)]
    out: OutArg,
    /// Footers, sizes, hashes and the manifest only (seconds); without it every row is
    /// decoded as well (minutes on 2.3 M rows).
    #[arg(long)]
    quick: bool,
}

pub fn verify(a: VerifyArgs) -> Result<()> {
    let depth = if a.quick { VerifyDepth::Quick } else { VerifyDepth::Full };
    let a = a.out;
    let problems = suction_dataset::verify(&a.out, depth)?;
    if problems.is_empty() {
        eprintln!("{}: every shard verified", a.out.display());
        return Ok(());
    }
    for p in &problems {
        eprintln!("bad: {p}");
    }
    bail!("{}: {} problem(s) found", a.out.display(), problems.len())
}

#[derive(clap::Args)]
pub struct StatsArgs {
    #[command(flatten)]
    out: OutArg,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn stats(a: StatsArgs) -> Result<()> {
    let (per, all) = dataset_stats(&a.out.out)?;
    let mut o = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(
            &mut o,
            &serde_json::json!({ "meshes": per, "all": all, "quantiles": QUANTILES, "bins": BINS }),
        )?;
        writeln!(o)?;
        return Ok(());
    }
    writeln!(
        o,
        "weighted by the sampling weights; quality in N (lower is better), 35 = unsealed\n"
    )?;
    write!(o, "| mesh | rows | sealed share |")?;
    for q in QUANTILES {
        write!(o, " q{:.0} |", q * 100.0)?;
    }
    for q in QUANTILES {
        write!(o, " sealed q{:.0} |", q * 100.0)?;
    }
    for b in 0..BINS.len() - 1 {
        if b == BINS.len() - 2 {
            write!(o, " =35 |")?;
        } else {
            write!(o, " {}-{} |", BINS[b], BINS[b + 1].min(35.0))?;
        }
    }
    writeln!(o)?;
    writeln!(
        o,
        "|---|---:|---:|{}{}",
        "---:|".repeat(2 * QUANTILES.len()),
        "---:|".repeat(BINS.len() - 1)
    )?;
    for m in per.iter().chain(std::iter::once(&all)) {
        write!(o, "| {} | {} | {:.3} |", m.mesh, m.rows, m.sealed_share)?;
        for q in m.quality_quantiles.iter().chain(&m.sealed_quality_quantiles) {
            write!(o, " {q:.2} |")?;
        }
        for h in &m.histogram {
            write!(o, " {h:.3} |")?;
        }
        writeln!(o)?;
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct SlurmArgs {
    #[command(flatten)]
    which: Which,
    /// Array tasks (each generates an equal share of the shards).
    #[arg(long, default_value_t = 16)]
    tasks: u64,
    /// Tasks running at once.
    #[arg(long, default_value_t = 8)]
    parallel: u64,
    /// CPUs per task.
    #[arg(long, default_value_t = 4)]
    cpus_per_task: u32,
    /// Wall-time limit per task.
    #[arg(long, default_value = "04:00:00")]
    time: String,
    /// Extra #SBATCH options, e.g. --sbatch=--partition=cpu (repeatable).
    #[arg(long = "sbatch")]
    extra: Vec<String>,
    /// Submit with sbatch (the array, then the finalize job after it).
    #[arg(long)]
    submit: bool,
}

pub fn slurm_cmd(a: SlurmArgs) -> Result<()> {
    let (cfg, out) = a.which.resolve()?;
    let ds = Dataset::create(&out, cfg, &std::env::current_dir()?)?;
    let out = std::fs::canonicalize(&out)?;
    let suction = std::env::current_exe()?.canonicalize()?;
    let job = SlurmJob {
        name: format!("suction-{}", ds.config.name),
        tasks: a.tasks.clamp(1, ds.shard_count()),
        parallel: a.parallel,
        cpus_per_task: a.cpus_per_task,
        time: a.time,
        extra: a.extra,
    };
    let chain = suction_batch::write_chain(
        &out.join("slurm"),
        ("array.sbatch", &slurm::array_script(&job, &suction, &out)),
        ("finalize.sbatch", &slurm::finalize_script(&job, &suction, &out)),
        a.submit,
    )?;
    let Some((jid, fid)) = chain.submitted else { return Ok(()) };
    writeln!(std::io::stdout(), "{jid} {fid}")?;
    eprintln!("submitted array job {jid} ({} tasks) and finalize job {fid}", job.tasks);
    Ok(())
}
