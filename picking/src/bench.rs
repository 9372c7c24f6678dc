//! The benchmark on disk: a folder holding its config, the scenes, one JSON per finished
//! episode and the report. Every (level, planner) cell is independent (one Slurm array task
//! each); a cell interrupted mid-way resumes at its first missing episode, and every planner
//! of a level plays the same scenes, so the comparison is paired.
//!
//! ```text
//! OUT/bench.toml                                  the exact config (refused if it changes)
//! OUT/scenes/level-3/scene-002.json               scene of level 3, episode 2
//! OUT/episodes/level-3/cnnb-cl/episode-002.json   an EpisodeRecord
//! OUT/level-3.png                                 a scene of the level with the chosen grasps
//! OUT/summary.csv, OUT/index.md                   the report (the bar chart comes from eval)
//! ```

use crate::PickError;
use crate::episode::{EpisodeConfig, EpisodeRecord, ShapeCache, run_episode};
use crate::planners::PlannerKind;
use crate::report::{Cell, csv, markdown, summarize};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use suction_plan::score::Scorer;
use suction_scene::{GenerateConfig, Level, SceneFile, generate};

/// The config file inside a benchmark folder.
pub const CONFIG_FILE: &str = "bench.toml";

/// The version of the planners' rules: raised whenever a planner of this build would play a
/// finished episode differently (1: session 23, `cnnb-cl-surest` and `cnnb-cl-checked` take
/// the sure pick's 0.2 N tolerance instead of the surest of the whole top 10; 2: session 27,
/// every planner centres its patches on the surface's median height around the candidate,
/// `suction_plan::candidates::Cropper::crop_on_surface`; 3: session 29, `cnnb-cl-load`'s check
/// adds the cup's vacuum, friction and torsion limits on the patch's surface to the bending
/// limit, `suction_plan::load::LoadCheck::lift`). A folder of another version is
/// refused, so its episodes never mix with this build's.
pub const PLANNER_RULES: u32 = 3;

/// What a benchmark runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchConfig {
    /// Clutter levels (1–6).
    pub levels: Vec<u8>,
    /// Planners.
    pub planners: Vec<PlannerKind>,
    /// Episodes per (level, planner).
    pub episodes: u64,
    /// Seed of the scenes (and so of everything).
    pub seed: u64,
    /// Mesh set of the basic levels.
    pub basic_meshes: String,
    /// Mesh set of the typical levels.
    pub typical_meshes: String,
    /// The trained model's run folder, for the CNN planners.
    pub model: Option<String>,
    /// Per-episode settings.
    pub episode: EpisodeConfig,
    /// [`PLANNER_RULES`] of the build that ran it (0: before the field existed).
    #[serde(default)]
    pub planner_rules: u32,
}

impl BenchConfig {
    /// This config with `other`'s levels, planners and episode count: what a benchmark may
    /// change and still resume, since those settings only say how many cells and episodes run.
    fn with_extent_of(mut self, other: &BenchConfig) -> BenchConfig {
        self.levels.clone_from(&other.levels);
        self.planners.clone_from(&other.planners);
        self.episodes = other.episodes;
        self
    }

    /// The default budget: every level and planner, `episodes` each.
    pub fn new(levels: Vec<u8>, planners: Vec<PlannerKind>, episodes: u64) -> Self {
        Self {
            levels,
            planners,
            episodes,
            seed: 1,
            basic_meshes: "builtin".into(),
            typical_meshes: "../shared/meshes/ycb".into(),
            model: None,
            episode: EpisodeConfig::default(),
            planner_rules: PLANNER_RULES,
        }
    }
}

/// Why the benchmark folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        #[source]
        source: std::io::Error,
    },
    /// A file that does not parse or does not fit.
    #[error("{}: {problem}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// An episode failed.
    #[error("level {level}, {planner}, episode {episode}: {source}")]
    Episode {
        /// Its level.
        level: u8,
        /// Its planner.
        planner: &'static str,
        /// Its number.
        episode: u64,
        /// Why.
        #[source]
        source: PickError,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io { path: path.into(), source }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), BenchError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(io(d))?;
    }
    suction_schema::write_atomic(path, bytes).map_err(io(path))
}

/// An open benchmark folder.
pub struct Bench {
    /// The folder.
    pub dir: PathBuf,
    /// Its config.
    pub config: BenchConfig,
}

impl Bench {
    /// Creates the folder with `config`, or opens it when it already holds the same config;
    /// a different config is refused (results of two configs never mix).
    pub fn create(dir: &Path, config: BenchConfig) -> Result<Self, BenchError> {
        for &l in &config.levels {
            if Level::from_number(l).is_none() {
                return Err(BenchError::Format {
                    path: dir.join(CONFIG_FILE),
                    problem: format!("level {l}: levels are 1–6"),
                });
            }
        }
        let text = toml::to_string(&config).expect("serializable");
        let path = dir.join(CONFIG_FILE);
        if path.exists() {
            let old = std::fs::read_to_string(&path).map_err(io(&path))?;
            if old != text {
                let old = toml::from_str::<BenchConfig>(&old).ok();
                if let Some(o) = old.as_ref().filter(|o| o.planner_rules != config.planner_rules) {
                    return Err(BenchError::Format {
                        path,
                        problem: format!(
                            "was run by planners of rule version {} and this build's are version {} (they would play its episodes differently); use another --out",
                            o.planner_rules, config.planner_rules
                        ),
                    });
                }
                let same_settings = old.is_some_and(|old| old.with_extent_of(&config) == config);
                if !same_settings {
                    return Err(BenchError::Format {
                        path,
                        problem: "holds a benchmark with other settings; use another --out, or the same settings to resume (more episodes, levels or planners may be added)".into(),
                    });
                }
                // Only the extent changed: every cell and episode is seeded by (seed, level,
                // episode) alone, so the finished episodes are the new config's too.
                write(&path, text.as_bytes())?;
            }
        } else {
            write(&path, text.as_bytes())?;
        }
        Ok(Self { dir: dir.into(), config })
    }

    /// Opens an existing benchmark folder.
    pub fn open(dir: &Path) -> Result<Self, BenchError> {
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let config = toml::from_str(&text)
            .map_err(|e| BenchError::Format { path: path.clone(), problem: e.to_string() })?;
        Ok(Self { dir: dir.into(), config })
    }

    /// The (level, planner) cells, levels outer: a Slurm array task's index is a cell's.
    pub fn cells(&self) -> Vec<(u8, PlannerKind)> {
        let c = &self.config;
        c.levels.iter().flat_map(|&l| c.planners.iter().map(move |&p| (l, p))).collect()
    }

    /// Where an episode's record lives.
    pub fn episode_path(&self, level: u8, planner: PlannerKind, episode: u64) -> PathBuf {
        self.dir
            .join("episodes")
            .join(format!("level-{level}"))
            .join(planner.name())
            .join(format!("episode-{episode:03}.json"))
    }

    /// The scene of (level, episode), generated on first use and shared by every planner.
    pub fn scene(&self, level: u8, episode: u64) -> Result<SceneFile, BenchError> {
        let path = self
            .dir
            .join("scenes")
            .join(format!("level-{level}"))
            .join(format!("scene-{episode:03}.json"));
        if path.exists() {
            return SceneFile::read(&path)
                .map_err(|e| BenchError::Format { path, problem: e.to_string() });
        }
        let lv = Level::from_number(level).expect("checked in create");
        let meshes =
            if lv.typical() { &self.config.typical_meshes } else { &self.config.basic_meshes };
        let seed = self.config.seed.wrapping_mul(1_000_003) ^ ((level as u64) << 40) ^ episode;
        let scene = generate(&GenerateConfig::new(lv, seed, meshes))
            .map_err(|e| BenchError::Format { path: path.clone(), problem: e.to_string() })?;
        scene
            .write(&path)
            .map_err(|e| BenchError::Format { path: path.clone(), problem: e.to_string() })?;
        Ok(scene)
    }

    /// A finished episode's record, if it is on disk and reads back.
    pub fn record(&self, level: u8, planner: PlannerKind, episode: u64) -> Option<EpisodeRecord> {
        let bytes = std::fs::read(self.episode_path(level, planner, episode)).ok()?;
        serde_json::from_slice::<EpisodeRecord>(&bytes)
            .ok()
            .filter(|r| r.level == level && r.planner == planner && r.episode == episode)
    }

    /// Runs the missing episodes of cell `index`; `model` scores for the CNN planners.
    pub fn run_cell(
        &self,
        index: usize,
        mut model: Option<&mut dyn Scorer>,
        shapes: &mut ShapeCache,
        log: &mut dyn FnMut(&str),
    ) -> Result<(), BenchError> {
        let cells = self.cells();
        let Some(&(level, planner)) = cells.get(index) else {
            return Err(BenchError::Format {
                path: self.dir.join(CONFIG_FILE),
                problem: format!("cell {index}: the benchmark has {} cells", cells.len()),
            });
        };
        for e in 0..self.config.episodes {
            if self.record(level, planner, e).is_some() {
                continue;
            }
            let path = self.episode_path(level, planner, e);
            if path.exists() {
                log(&format!(
                    "{}: unreadable or not this episode's record; running it again",
                    path.display()
                ));
            }
            let scene = self.scene(level, e)?;
            let reborrow: Option<&mut dyn Scorer> = match model.as_mut() {
                Some(m) => Some(&mut **m),
                None => None,
            };
            let out = run_episode(&scene, e, planner, reborrow, shapes, &self.config.episode)
                .map_err(|source| BenchError::Episode {
                    level,
                    planner: planner.name(),
                    episode: e,
                    source,
                })?;
            let r = &out.record;
            log(&format!(
                "level {level} {:<16} episode {e}: picked {}/{} in {} attempts ({:?})",
                planner.name(),
                r.picked,
                r.objects,
                r.attempts.len(),
                r.stop
            ));
            if e == 0
                && let Some(p) = &out.first_plan
                && self.picture_planner() == Some(planner)
            {
                let path = self.dir.join(format!("level-{level}.png"));
                let plan = &self.config.episode.plan;
                suction_plan::draw::write_top_view(p, plan.radius_mm, plan.f_n, &path).map_err(
                    |e| BenchError::Format { path: path.clone(), problem: e.to_string() },
                )?;
            }
            let json = serde_json::to_string_pretty(r).expect("serializable") + "\n";
            write(&self.episode_path(level, planner, e), json.as_bytes())?;
        }
        Ok(())
    }

    /// The planner whose first plan of each level is drawn: CNNB-CL when it runs, else the
    /// last one listed.
    fn picture_planner(&self) -> Option<PlannerKind> {
        let p = &self.config.planners;
        if p.contains(&PlannerKind::CnnbCl) { Some(PlannerKind::CnnbCl) } else { p.last().copied() }
    }

    /// Every finished episode.
    pub fn records(&self) -> Vec<EpisodeRecord> {
        let mut out = Vec::new();
        for (level, planner) in self.cells() {
            for e in 0..self.config.episodes {
                if let Some(r) = self.record(level, planner, e) {
                    out.push(r);
                }
            }
        }
        out
    }

    /// Writes `summary.csv` and `index.md` from the finished episodes; `chart` is the PNG the
    /// caller drew (linked when given), `model_note` what the report says about the model.
    pub fn write_report(
        &self,
        chart: Option<&str>,
        model_note: Option<&str>,
    ) -> Result<(PathBuf, Vec<Cell>), BenchError> {
        let records = self.records();
        let cells = summarize(&records);
        write(&self.dir.join("summary.csv"), csv(&cells).as_bytes())?;
        let c = &self.config;
        let expected = self.cells().len() as u64 * c.episodes;
        let mut s = String::new();
        let _ = writeln!(s, "# Simulated random picking, clutter levels {:?}\n", c.levels);
        let _ = writeln!(
            s,
            "{} of {expected} episodes finished ({} per level and planner, scenes seeded from {}); \
             every planner of a level plays the same scenes. The execution model is in \
             `docs/picking.md`; the settings are in `{CONFIG_FILE}`.\n",
            records.len(),
            c.episodes,
            c.seed
        );
        if (records.len() as u64) < expected {
            let _ = writeln!(
                s,
                "**Incomplete**: run the same command again to finish the missing episodes.\n"
            );
        }
        if let Some(note) = model_note {
            let _ = writeln!(s, "{note}\n");
        }
        s.push_str(&markdown(&cells));
        if let Some(chart) = chart {
            let _ = writeln!(s, "![success rate per attempt]({chart})\n");
        }
        let _ = writeln!(
            s,
            "Reading the table: *oracle* ranks candidates by the true label (the metric's seal and QP on \
             the true scene, averaged over the cup's rotations); it knows nothing of the rotation the wrist \
             happens to have, the object's support or the lift's load, so it bounds what a perfect \
             grasp-quality network could do, not what any planner could.\n"
        );
        let _ = writeln!(s, "## Does feedback help most at Levels 3 and 6?\n");
        s.push_str(&feedback_verdict(&cells));
        s.push_str(&paired_line(&records, PlannerKind::CnnbCl, PlannerKind::CnnNoFeedback));
        let _ = writeln!(s, "\n## Does picking the surest seal first help?\n");
        s.push_str(&surest_verdict(&cells));
        s.push_str(&paired_line(&records, PlannerKind::CnnbClSurest, PlannerKind::CnnbCl));
        let _ = writeln!(s, "\n## Does checking the top 10 with the analytic metric help?\n");
        s.push_str(&checked_verdict(&cells));
        s.push_str(&paired_line(&records, PlannerKind::CnnbClChecked, PlannerKind::CnnbClSurest));
        let _ = writeln!(s, "\n## Does checking the lift's load help?\n");
        s.push_str(&load_verdict(&cells));
        s.push_str(&paired_line(&records, PlannerKind::CnnbClLoad, PlannerKind::CnnbCl));
        let _ = writeln!(s, "\n## The scenes\n");
        for &l in &c.levels {
            if self.dir.join(format!("level-{l}.png")).exists() {
                let _ = writeln!(
                    s,
                    "Level {l} (first plan of episode 0; cyan: the chosen grasp, rings: the top 10):\n\n![level {l}](level-{l}.png)\n"
                );
            }
        }
        let _ = writeln!(s, "## Attempts by strategy\n");
        s.push_str(&strategy_table(&records));
        let _ = writeln!(s, "\n## Failures\n");
        s.push_str(&failure_table(&records));
        let path = self.dir.join("index.md");
        write(&path, s.as_bytes())?;
        Ok((path, cells))
    }
}

/// What the data say about the paper's claim that feedback (CNNB-CL over the CNN without
/// it) helps most at Levels 3 and 6, with the intervals' overlap stated.
pub fn feedback_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbCl, PlannerKind::CnnNoFeedback);
    let gains = success_gains(cells, a, b);
    let mut s = comparison(&gains, a, b, "CNNB-CL − CNN without feedback");
    if gains.is_empty() {
        return s;
    }
    let mut by_gain = gains.clone();
    by_gain.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<u8> = by_gain.iter().take(2).map(|g| g.0).collect();
    let reproduces = gains.len() >= 3 && top.contains(&3) && top.contains(&6);
    let _ = writeln!(
        s,
        "\nThe largest gains are at levels {top:?}: this data {} the paper's ordering.",
        if reproduces { "reproduces" } else { "does not reproduce" }
    );
    s
}

/// Per level, planner `a`'s success rate per attempt minus `b`'s (points), and whether their
/// 95 % intervals overlap; levels where either did not run are left out.
fn success_gains(cells: &[Cell], a: PlannerKind, b: PlannerKind) -> Vec<(u8, f64, bool)> {
    let find = |l: u8, p: PlannerKind| cells.iter().find(|c| c.level == l && c.planner == p);
    (1..=6)
        .filter_map(|l| {
            let (a, b) = (find(l, a)?, find(l, b)?);
            let overlap = a.ci_pct[0] <= b.ci_pct[1] && b.ci_pct[0] <= a.ci_pct[1];
            Some((l, a.success_pct - b.success_pct, overlap))
        })
        .collect()
}

/// Successes and attempts of one episode.
type Tally = (f64, f64);
/// One scene's [`Tally`] for planners `a` and `b`.
type Paired = [Tally; 2];

/// Planner `a`'s success rate per attempt minus `b`'s over every level both ran (points,
/// attempts pooled), with a 95 % interval from a paired bootstrap: the episodes both played
/// (the same scenes) are resampled together, within each level. Pairing removes the scenes'
/// own spread, which the per-level intervals of [`success_gains`] carry, so it resolves
/// smaller gains. `None` when no episode was played by both.
pub fn paired_gain(
    records: &[EpisodeRecord],
    a: PlannerKind,
    b: PlannerKind,
) -> Option<(f64, [f64; 2])> {
    use rand::{RngExt, SeedableRng};
    use std::collections::BTreeMap;
    let tally = |r: &EpisodeRecord| {
        (r.attempts.iter().filter(|t| t.success).count() as f64, r.attempts.len() as f64)
    };
    let mut by_level: BTreeMap<u8, BTreeMap<u64, [Option<Tally>; 2]>> = BTreeMap::new();
    for r in records {
        let side = if r.planner == a {
            0
        } else if r.planner == b {
            1
        } else {
            continue;
        };
        by_level.entry(r.level).or_default().entry(r.episode).or_default()[side] = Some(tally(r));
    }
    let levels: Vec<Vec<Paired>> = by_level
        .into_values()
        .map(|eps| eps.into_values().filter_map(|[x, y]| Some([x?, y?])).collect::<Vec<_>>())
        .filter(|eps| !eps.is_empty())
        .collect();
    if levels.is_empty() {
        return None;
    }
    let gain = |pick: &mut dyn FnMut(&[Paired]) -> Vec<usize>| {
        let mut sum = [(0.0, 0.0); 2];
        for eps in &levels {
            for i in pick(eps) {
                for side in 0..2 {
                    sum[side].0 += eps[i][side].0;
                    sum[side].1 += eps[i][side].1;
                }
            }
        }
        let rate = |(s, n): Tally| if n > 0.0 { s / n } else { 0.0 };
        100.0 * (rate(sum[0]) - rate(sum[1]))
    };
    let point = gain(&mut |eps| (0..eps.len()).collect());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xB007);
    let mut draws: Vec<f64> = (0..2000)
        .map(|_| gain(&mut |eps| (0..eps.len()).map(|_| rng.random_range(0..eps.len())).collect()))
        .collect();
    draws.sort_by(f64::total_cmp);
    Some((point, [draws[49], draws[1949]]))
}

/// [`paired_gain`] as a sentence of the report ("" when not measured).
fn paired_line(records: &[EpisodeRecord], a: PlannerKind, b: PlannerKind) -> String {
    let Some((g, [lo, hi])) = paired_gain(records, a, b) else { return String::new() };
    let verdict =
        if lo > 0.0 || hi < 0.0 { "resolved" } else { "not resolved: the interval spans 0" };
    format!(
        "\nAll levels, paired on the same scenes: {} − {} = {g:+.1} points, 95 % interval \
         [{lo:+.1}, {hi:+.1}] (bootstrap over the episodes within each level; {verdict}).\n",
        a.name(),
        b.name()
    )
}

fn gain_lines(gains: &[(u8, f64, bool)], what: &str) -> String {
    let mut s = String::new();
    for (l, g, overlap) in gains {
        let _ = writeln!(
            s,
            "- Level {l}: {what} = {g:+.1} points{}",
            if *overlap {
                " (the 95 % intervals overlap: not resolved by this many attempts)"
            } else {
                ""
            }
        );
    }
    s
}

/// Whether picking the surest seal of the top 10 first (cnnb-cl-surest) changes CNNB-CL's
/// success rate, level by level.
pub fn surest_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClSurest, PlannerKind::CnnbCl);
    comparison(&success_gains(cells, a, b), a, b, "CNNB-CL with the surest seal first − CNNB-CL")
}

/// Whether passing over the top-10 grasps the analytic metric on their observed patch refuses
/// (cnnb-cl-checked) changes the success rate of cnnb-cl-surest, the same planner without the
/// check, level by level.
pub fn checked_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClChecked, PlannerKind::CnnbClSurest);
    comparison(&success_gains(cells, a, b), a, b, "checked − unchecked (both surest first)")
}

/// Whether ranking the grasps the cup cannot lift the object by last (cnnb-cl-load, the load
/// check from each object's estimated mass and centre of mass) changes CNNB-CL's success
/// rate, level by level.
pub fn load_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClLoad, PlannerKind::CnnbCl);
    comparison(&success_gains(cells, a, b), a, b, "CNNB-CL with the load check − CNNB-CL")
}

/// `a`'s [`success_gains`] over `b` as the report's lines, each headed `what`; a "Not
/// measured" line when they did not both run.
fn comparison(gains: &[(u8, f64, bool)], a: PlannerKind, b: PlannerKind, what: &str) -> String {
    if gains.is_empty() {
        return format!(
            "Not measured: it needs both {} and {}, which need --model.\n",
            a.name(),
            b.name()
        );
    }
    gain_lines(gains, what)
}

/// For the planners whose attempts used more than one strategy (the feedback planners), each
/// strategy's success rate per attempt by level, and its share of attempts dropped on the
/// cup's elastic torque limit: a first strategy is judged by its own attempts, not by the
/// fallbacks that follow its failures (the least-torque nearest-centre against the sure pick,
/// `train/README.md`, "Session 23").
pub fn strategy_table(records: &[EpisodeRecord]) -> String {
    use std::collections::{BTreeMap, BTreeSet};
    // (planner, strategy) → level → (successes, attempts, torque drops)
    let mut by: BTreeMap<(&'static str, String), BTreeMap<u8, [usize; 3]>> = BTreeMap::new();
    for r in records {
        for a in &r.attempts {
            let c = by.entry((r.planner.name(), a.strategy.clone())).or_default();
            let c = c.entry(r.level).or_default();
            c[0] += usize::from(a.success);
            c[1] += 1;
            let torque = matches!(
                &a.failure,
                Some(crate::Failure::Dropped { limit }) if limit == crate::execute::ELASTIC_TORQUE
            );
            c[2] += usize::from(torque);
        }
    }
    let levels: BTreeSet<u8> = records.iter().map(|r| r.level).collect();
    let mut s = String::new();
    let strategies_of = |planner: &str| by.keys().filter(|(p, _)| *p == planner).count();
    let multi: Vec<&(&str, String)> = by.keys().filter(|(p, _)| strategies_of(p) > 1).collect();
    if multi.is_empty() {
        s.push_str("No planner here switches strategies.\n");
        return s;
    }
    s.push_str(
        "Success per attempt, % (attempts), and the share dropped on the elastic torque limit, \
         by the strategy that chose the grasp (planners that switch strategies only):\n\n| planner | strategy |",
    );
    for l in &levels {
        let _ = write!(s, " Level {l} |");
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---:|".repeat(levels.len()));
    s.push('\n');
    for key in multi {
        let _ = write!(s, "| {} | {} |", key.0, key.1);
        for l in &levels {
            match by[key].get(l) {
                Some(&[ok, n, torque]) if n > 0 => {
                    let pct = |k: usize| 100.0 * k as f64 / n as f64;
                    let _ = write!(s, " {:.1} ({n}); torque {:.1} |", pct(ok), pct(torque));
                }
                _ => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

fn failure_table(records: &[EpisodeRecord]) -> String {
    use std::collections::BTreeMap;
    let mut counts: BTreeMap<(u8, &'static str), BTreeMap<String, usize>> = BTreeMap::new();
    let mut stops: BTreeMap<(u8, &'static str), BTreeMap<String, usize>> = BTreeMap::new();
    for r in records {
        let stop = serde_json::to_value(r.stop).ok().and_then(|v| v.as_str().map(String::from));
        *stops
            .entry((r.level, r.planner.name()))
            .or_default()
            .entry(stop.unwrap_or_default())
            .or_default() += 1;
        let e = counts.entry((r.level, r.planner.name())).or_default();
        for a in &r.attempts {
            let Some(key) = a.failure.as_ref().map(crate::Failure::cause) else { continue };
            *e.entry(key).or_default() += 1;
        }
    }
    let mut s = String::from(
        "Episodes end when the scene is clear, after 2 attempts per object, after 5 failures in a \
         row, or (planners that predict quality) when the planner predicts that no grasp left \
         seals.\n\n| level | planner | failed attempts by cause | episodes by how they ended |\n\
         |---:|---|---|---|\n",
    );
    let join = |m: Option<&BTreeMap<String, usize>>| {
        let list: Vec<String> = m.into_iter().flatten().map(|(k, v)| format!("{k}: {v}")).collect();
        if list.is_empty() { "none".to_string() } else { list.join(", ") }
    };
    for (key, m) in &counts {
        let _ =
            writeln!(s, "| {} | {} | {} | {} |", key.0, key.1, join(Some(m)), join(stops.get(key)));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(level: u8, planner: PlannerKind, successes: usize, attempts: usize) -> Cell {
        let ci = crate::report::wilson(successes, attempts);
        Cell {
            level,
            planner,
            episodes: 1,
            attempts,
            successes,
            success_pct: 100.0 * successes as f64 / attempts as f64,
            ci_pct: [100.0 * ci[0], 100.0 * ci[1]],
            clearance_pct: 0.0,
            attempts_per_object: 1.0,
            plan_ms_median: 0.0,
            plan_ms_p95: 0.0,
        }
    }

    fn record(level: u8, planner: PlannerKind, episode: u64, outcomes: &[bool]) -> EpisodeRecord {
        let attempt = |success: bool| crate::episode::Attempt {
            strategy: "nearest-center".into(),
            position: [0.0; 3],
            object: Some(0),
            success,
            failure: None,
            predicted: 0.0,
            quality_true: 0.0,
            speed_scale: 1.0,
            plan_ms: 1.0,
        };
        EpisodeRecord {
            level,
            planner,
            episode,
            scene_seed: episode,
            objects: outcomes.len(),
            picked: outcomes.iter().filter(|&&s| s).count(),
            attempts: outcomes.iter().map(|&s| attempt(s)).collect(),
            stop: crate::episode::Stop::Cleared,
        }
    }

    #[test]
    fn the_paired_gain_pools_attempts_and_its_interval_resolves_a_steady_gain() {
        let (a, b) = (PlannerKind::CnnbClSurest, PlannerKind::CnnbCl);
        assert_eq!(paired_gain(&[], a, b), None);
        // On every scene a picks 3 of 4 attempts and b 2 of 4: +25 points, whatever the
        // resampling, so the interval is the point.
        let mut rs = Vec::new();
        for e in 0..30 {
            rs.push(record(1, a, e, &[true, true, true, false]));
            rs.push(record(1, b, e, &[true, true, false, false]));
        }
        rs.push(record(2, a, 0, &[true])); // played by a alone: left out
        let (g, ci) = paired_gain(&rs, a, b).unwrap();
        assert!((g - 25.0).abs() < 1e-9, "{g}");
        assert!((ci[0] - 25.0).abs() < 1e-9 && (ci[1] - 25.0).abs() < 1e-9, "{ci:?}");
        assert!(
            paired_line(&rs, a, b).contains("+25.0 points")
                && paired_line(&rs, a, b).contains("; resolved")
        );
        // Scenes that go either way: a wins on half, loses on half; the mean gain is 0 and the
        // interval spans it.
        let mut rs = Vec::new();
        for e in 0..40 {
            let (x, y) = if e % 2 == 0 { (true, false) } else { (false, true) };
            rs.push(record(3, a, e, &[x, true]));
            rs.push(record(3, b, e, &[y, true]));
        }
        let (g, [lo, hi]) = paired_gain(&rs, a, b).unwrap();
        assert!(g.abs() < 1e-9 && lo < 0.0 && hi > 0.0, "{g} [{lo}, {hi}]");
        assert!(paired_line(&rs, a, b).contains("not resolved"));
    }

    #[test]
    fn a_benchmark_extends_to_more_episodes_but_refuses_other_settings() {
        let dir = tempfile::tempdir().unwrap();
        let config = BenchConfig::new(vec![1], vec![PlannerKind::CnnbCl], 2);
        Bench::create(dir.path(), config.clone()).unwrap();
        let more = BenchConfig {
            levels: vec![1, 2],
            planners: vec![PlannerKind::CnnbCl, PlannerKind::CnnbClSurest],
            episodes: 5,
            ..config.clone()
        };
        let bench = Bench::create(dir.path(), more.clone()).unwrap();
        assert_eq!(bench.config, more);
        let written = std::fs::read_to_string(dir.path().join(CONFIG_FILE)).unwrap();
        assert_eq!(toml::from_str::<BenchConfig>(&written).unwrap(), more);
        let other_seed = BenchConfig { seed: 2, ..more.clone() };
        let e = Bench::create(dir.path(), other_seed).err().expect("another seed is refused");
        assert!(e.to_string().contains("other settings"), "{e}");
        let mut other_episode = more;
        other_episode.episode.attempts_per_object += 1;
        assert!(Bench::create(dir.path(), other_episode).is_err());
    }

    #[test]
    fn the_strategy_table_judges_each_strategy_by_its_own_attempts() {
        let mut switching = record(4, PlannerKind::CnnbClSurest, 0, &[false, true, true, false]);
        for (a, s) in
            switching.attempts.iter_mut().zip(["surest", "nearest-center", "surest", "surest"])
        {
            a.strategy = s.into();
        }
        switching.attempts[0].failure =
            Some(crate::Failure::Dropped { limit: crate::execute::ELASTIC_TORQUE.into() });
        let fixed = record(4, PlannerKind::PlaneFit, 0, &[true, false]);
        let t = strategy_table(&[switching.clone(), fixed.clone()]);
        // surest: 1 of 3 lifted, 1 of 3 dropped on the torque limit; nearest-centre 1 of 1.
        assert!(t.contains("| cnnb-cl-surest | surest | 33.3 (3); torque 33.3 |"), "{t}");
        assert!(t.contains("| cnnb-cl-surest | nearest-center | 100.0 (1); torque 0.0 |"), "{t}");
        assert!(!t.contains("plane-fit"), "a planner with one strategy is left out: {t}");
        assert!(strategy_table(&[fixed]).starts_with("No planner here switches"));
    }

    #[test]
    fn a_benchmark_of_older_planner_rules_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let config = BenchConfig::new(vec![1], vec![PlannerKind::CnnbClSurest], 2);
        // What a build before the field wrote: the same settings, no `planner_rules`.
        let text = toml::to_string(&config).unwrap();
        let old: String = text
            .lines()
            .filter(|l| !l.starts_with("planner_rules"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(old, text);
        std::fs::write(dir.path().join(CONFIG_FILE), old).unwrap();
        let e = Bench::create(dir.path(), config.clone()).err().expect("older rules are refused");
        assert!(e.to_string().contains("rule version 0"), "{e}");
        // The same build's folder resumes.
        let fresh = tempfile::tempdir().unwrap();
        Bench::create(fresh.path(), config.clone()).unwrap();
        assert_eq!(Bench::create(fresh.path(), config.clone()).unwrap().config, config);
    }

    #[test]
    fn the_surest_seal_verdict_compares_the_two_cnnb_cl_planners_per_level() {
        assert!(surest_verdict(&[]).starts_with("Not measured"));
        let cells = [
            cell(1, PlannerKind::CnnbCl, 50, 100),
            cell(1, PlannerKind::CnnbClSurest, 90, 100),
            cell(2, PlannerKind::CnnbCl, 50, 100),
            cell(2, PlannerKind::CnnbClSurest, 55, 100),
            cell(3, PlannerKind::CnnbCl, 50, 100), // no surest cell: left out
        ];
        let v = surest_verdict(&cells);
        let lines: Vec<&str> = v.lines().collect();
        assert_eq!(lines.len(), 2, "{v}");
        assert_eq!(
            lines[0],
            "- Level 1: CNNB-CL with the surest seal first − CNNB-CL = +40.0 points"
        );
        assert!(lines[1].starts_with("- Level 2: ") && lines[1].contains("+5.0 points (the 95 %"));
        // The check is read against the same planner without it.
        assert!(checked_verdict(&cells).starts_with("Not measured"));
        let checked = [cell(1, PlannerKind::CnnbClChecked, 70, 100), cells[1].clone()];
        assert_eq!(
            checked_verdict(&checked).lines().next(),
            Some("- Level 1: checked − unchecked (both surest first) = -20.0 points")
        );
    }
}
