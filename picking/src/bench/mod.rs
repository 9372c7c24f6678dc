//! The benchmark on disk: a folder holding its config, the scenes, one JSON per finished
//! episode and the report. Every (level, planner) cell is independent (one Slurm array task
//! each); a cell interrupted mid-way resumes at its first missing episode, and every planner
//! of a level plays the same scenes, so the comparison is paired.
//!
//! ```text
//! OUT/bench.toml                                  the exact config (refused if it changes),
//!                                                 with every object's mass
//! OUT/premise.json, OUT/premise.csv               the premise check of every object
//! OUT/scenes/level-3/scene-002.json               scene of level 3, episode 2
//! OUT/episodes/level-3/cnnb-cl/episode-002.json   an EpisodeRecord
//! OUT/level-3.png                                 a scene of the level with the chosen grasps
//! OUT/summary.csv, OUT/index.md                   the report (the bar chart comes from eval)
//! ```

mod config;
mod verdicts;

pub use config::{BenchConfig, CONFIG_FILE, PLANNER_RULES};
pub use verdicts::{
    Measure, checked_verdict, feedback_verdict, load_verdict, paired_gain, paired_gain_by,
    paired_table, strategy_table, surest_verdict,
};
use verdicts::{failure_table, paired_line};

use crate::episode::{EpisodeRecord, ShapeCache, run_episode};
use crate::error::BenchError;
use crate::planners::PlannerKind;
use crate::premise::{PremiseRow, check_object};
use crate::report::{Cell, csv, markdown, summarize};
use crate::seen::{Familiarity, TrainedMeshes};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use suction_grasp::MeshModel;
use suction_plan::score::Scorer;
use suction_scene::{GenerateConfig, Level, SceneFile, class_meshes, generate};
use suction_schema::FileError;

fn io(path: &Path) -> impl Fn(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::File(FileError::io(path, source))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), BenchError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(io(d))?;
    }
    suction_schema::write_atomic(path, bytes).map_err(io(path))
}

/// The report's premise section: which objects fail the check and why, and whether the scenes
/// leave them out.
fn premise_section(rows: &[PremiseRow], applied: bool, half: suction_mesh::split::Half) -> String {
    use crate::premise::{COVERED_SHARE, GRID_M, MAX_POSES, PASSING_SHARE};
    let failing = rows.iter().filter(|r| !r.passes).count();
    let mut s = format!(
        "Each of the {} objects of the benchmark's half (`{}`) was put alone on the table in its \
         resting poses (most likely first, until they cover {:.0} % of the resting probability, at \
         most {MAX_POSES}), and grasps on a {:.0} mm grid over its top view were executed at every \
         wrist rotation (seal, tool clearance, support, the lift at its mass and full speed; \
         `premise.csv`). An object passes when its passing poses hold at least {:.0} % of that \
         probability. {failing} fail{}{}\n\n",
        rows.len(),
        half.name(),
        100.0 * COVERED_SHARE,
        GRID_M * 1000.0,
        100.0 * PASSING_SHARE,
        if failing == 1 { "s" } else { "" },
        match (failing == 0, applied) {
            (true, _) => ".",
            (false, true) => ", and the scenes leave them out (`premise = true`).",
            (false, false) =>
                ", and the scenes keep them (`premise = false`): every planner's rate includes attempts no planner could win.",
        }
    );
    let listed: Vec<&PremiseRow> = rows.iter().filter(|r| r.poses_passing < r.poses).collect();
    if !listed.is_empty() {
        s.push_str(
            "Objects with a pose no grasp wins (a scene that holds one in such a pose caps every \
             planner, the ceiling included):\n\n| object | mass, kg | poses passing | their share | \
             rule of the likeliest failing pose | in the scenes |\n|---|---:|---:|---:|---|---|\n",
        );
        for r in listed {
            let _ = writeln!(
                s,
                "| {} | {:.3} | {} of {} | {:.0} % | {} | {} |",
                r.object,
                r.mass_kg,
                r.poses_passing,
                r.poses,
                100.0 * r.passing_share,
                r.failing_rule.as_deref().unwrap_or("–"),
                if r.passes || !applied { "yes" } else { "no" }
            );
        }
        s.push('\n');
    }
    s
}

/// One level of each object class `config`'s levels use, with its mesh set.
fn classes(config: &BenchConfig) -> Vec<(Level, &str)> {
    let mut out = Vec::new();
    if config.levels.iter().any(|&l| l <= 3) {
        out.push((Level::BasicIndependent, config.basic_meshes.as_str()));
    }
    if config.levels.iter().any(|&l| l >= 4) {
        out.push((Level::TypicalIndependent, config.typical_meshes.as_str()));
    }
    out
}

/// The prepared meshes of every class `config`'s levels use whose names `keep` accepts.
fn class_models(
    config: &BenchConfig,
    keep: impl Fn(&str) -> bool,
) -> Result<Vec<MeshModel>, BenchError> {
    let mut out = Vec::new();
    for (lv, meshes) in classes(config) {
        let class = class_meshes(lv, meshes)
            .map_err(|e| BenchError::File(FileError::format(meshes, e.to_string())))?;
        for mesh in class.into_iter().filter(|m| keep(&m.name)) {
            let name = mesh.name.clone();
            out.push(
                MeshModel::new(mesh)
                    .map_err(|e| BenchError::File(FileError::format(name, e.to_string())))?,
            );
        }
    }
    Ok(out)
}

/// The mass of every object of both classes the config's levels use (kg by mesh name), by
/// [`suction_scene::Masses::of`] with the config's own masses given first.
fn record_masses(config: &BenchConfig) -> Result<suction_scene::Masses, BenchError> {
    let mut out = config.masses.clone();
    for model in class_models(config, |_| true)? {
        // To the milligram: bench.toml stays readable, and the scenes use what it says.
        let kg = (config.masses.of(&model).0 * 1e6).round() / 1e6;
        out.0.insert(model.mesh.name.clone(), kg);
    }
    Ok(out)
}

/// An open benchmark folder.
pub struct Bench {
    /// The folder.
    pub dir: PathBuf,
    /// Its config.
    pub config: BenchConfig,
}

fn rules_mismatch(theirs: u32) -> String {
    format!(
        "was run by planners of rule version {theirs} and this build's are version {PLANNER_RULES} (they would play its episodes differently); use another --out"
    )
}

impl Bench {
    /// Creates the folder with `config`, or opens it when it already holds the same config;
    /// a different config is refused (results of two configs never mix).
    pub fn create(dir: &Path, mut config: BenchConfig) -> Result<Self, BenchError> {
        config.masses = record_masses(&config)?;
        for &l in &config.levels {
            if Level::from_number(l).is_none() {
                return Err(BenchError::File(FileError::format(
                    dir.join(CONFIG_FILE),
                    format!("level {l}: levels are 1–6"),
                )));
            }
        }
        if let Some(problem) = config.episode.problem() {
            return Err(BenchError::File(FileError::format(dir.join(CONFIG_FILE), problem)));
        }
        let text = toml::to_string(&config).expect("serializable");
        let path = dir.join(CONFIG_FILE);
        if path.exists() {
            let old = std::fs::read_to_string(&path).map_err(io(&path))?;
            if old != text {
                let old = BenchConfig::from_toml(&old).ok();
                if let Some(o) = old.as_ref().filter(|o| o.planner_rules != config.planner_rules) {
                    return Err(BenchError::File(FileError::format(
                        path,
                        rules_mismatch(o.planner_rules),
                    )));
                }
                let same_settings = old.is_some_and(|old| old.with_extent_of(&config) == config);
                if !same_settings {
                    return Err(BenchError::File(FileError::format(
                        path,
                        "holds a benchmark with other settings; use another --out, or the same settings to resume (more episodes, levels or planners may be added)",
                    )));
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
        let config = BenchConfig::from_toml(&text)
            .map_err(|e| BenchError::File(FileError::format(path.clone(), e.to_string())))?;
        if let Some(problem) = config.episode.problem() {
            return Err(BenchError::File(FileError::format(path, problem)));
        }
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

    /// The scene of (level, episode), generated on first use and shared by every planner. A
    /// scene already in the folder that holds an object failing the premise is refused: it was
    /// drawn before the premise covered its level (a folder extended to a new level by a build
    /// that checked only the levels it was created with).
    pub fn scene(&self, level: u8, episode: u64) -> Result<SceneFile, BenchError> {
        let path = self
            .dir
            .join("scenes")
            .join(format!("level-{level}"))
            .join(format!("scene-{episode:03}.json"));
        let scene_error = |e: suction_scene::SceneError| {
            BenchError::File(FileError::format(path.clone(), e.to_string()))
        };
        let in_half = |n: &String| self.config.objects.contains(n);
        if path.exists() {
            let scene = SceneFile::read(&path).map_err(scene_error)?;
            if self.config.premise {
                let names: Vec<String> =
                    scene.objects.iter().map(|o| o.mesh.clone()).filter(in_half).collect();
                let rows = self.premise_covering(&names)?;
                let fails = |m: &str| rows.iter().any(|r| r.object == m && !r.passes);
                if let Some(o) = scene.objects.iter().find(|o| fails(&o.mesh)) {
                    return Err(BenchError::File(FileError::format(
                        path,
                        format!(
                            "holds {}, which fails the premise check (premise.csv): the scene was drawn before the premise covered level {level}; use another --out",
                            o.mesh
                        ),
                    )));
                }
            }
            return Ok(scene);
        }
        let lv = Level::from_number(level).expect("checked in create");
        let meshes =
            if lv.typical() { &self.config.typical_meshes } else { &self.config.basic_meshes };
        let class = class_meshes(lv, meshes).map_err(scene_error)?;
        let failing: Vec<String> = if self.config.premise {
            let names: Vec<String> = class.iter().map(|m| m.name.clone()).filter(in_half).collect();
            let rows = self.premise_covering(&names)?;
            rows.into_iter().filter(|r| !r.passes).map(|r| r.object).collect()
        } else {
            Vec::new()
        };
        let seed = self.config.seed.wrapping_mul(1_000_003) ^ ((level as u64) << 40) ^ episode;
        let mut cfg = GenerateConfig::new(lv, seed, meshes);
        cfg.masses = self.config.masses.clone();
        cfg.exclude = class
            .iter()
            .map(|m| m.name.clone())
            .filter(|n| !self.config.objects.contains(n) || failing.contains(n))
            .collect();
        let scene = generate(&cfg).map_err(scene_error)?;
        scene
            .write(&path)
            .map_err(|e| BenchError::File(FileError::format(path.clone(), e.to_string())))?;
        Ok(scene)
    }

    /// The premise check ([`crate::premise`]) of every object the benchmark may draw (both
    /// classes of its levels, in its object half), computed once and kept in `premise.json`.
    pub fn premise(&self) -> Result<Vec<PremiseRow>, BenchError> {
        let mut names = Vec::new();
        for (lv, meshes) in classes(&self.config) {
            let class = class_meshes(lv, meshes)
                .map_err(|e| BenchError::File(FileError::format(meshes, e.to_string())))?;
            names.extend(
                class.into_iter().map(|m| m.name).filter(|n| self.config.objects.contains(n)),
            );
        }
        self.premise_covering(&names)
    }

    /// The premise rows of `premise.json`, with those of any object of `names` it lacks (a
    /// level added to the folder since) computed and added.
    fn premise_covering(&self, names: &[String]) -> Result<Vec<PremiseRow>, BenchError> {
        let path = self.dir.join("premise.json");
        let cached: Option<Vec<PremiseRow>> =
            std::fs::read(&path).ok().and_then(|bytes| serde_json::from_slice(&bytes).ok());
        let has = |rows: &[PremiseRow], n: &str| rows.iter().any(|r| r.object == n);
        if let Some(rows) = &cached
            && names.iter().all(|n| has(rows, n))
        {
            return Ok(rows.clone());
        }
        let mut rows = cached.unwrap_or_default();
        let missing =
            class_models(&self.config, |n| self.config.objects.contains(n) && !has(&rows, n))?;
        rows.extend(missing.iter().map(|model| {
            let kg = self.config.masses.of(model).0;
            check_object(model, kg, &self.config.episode.exec)
        }));
        let json = serde_json::to_string_pretty(&rows).expect("serializable") + "\n";
        write(&path, json.as_bytes())?;
        write(&self.dir.join("premise.csv"), &crate::premise::csv(&rows))?;
        Ok(rows)
    }

    /// Per level, the objects the ceiling left on the table (every grasp of them fails, or the
    /// planner saw no candidate on them), by mesh, with the rule the premise check found for
    /// each: what keeps the ceiling's clearance below 100 %.
    fn ceiling_caps(&self, records: &[EpisodeRecord], premise: &[PremiseRow]) -> String {
        use std::collections::BTreeMap;
        let mut left: BTreeMap<u8, (usize, usize, BTreeMap<String, usize>)> = BTreeMap::new();
        for r in records.iter().filter(|r| r.planner == PlannerKind::Ceiling) {
            let Ok(scene) = self.scene(r.level, r.episode) else { continue };
            let picked: Vec<usize> =
                r.attempts.iter().filter(|a| a.success).filter_map(|a| a.object).collect();
            let entry = left.entry(r.level).or_default();
            entry.0 += 1;
            for (_, o) in scene.objects.iter().enumerate().filter(|(i, _)| !picked.contains(i)) {
                entry.1 += 1;
                *entry.2.entry(o.mesh.clone()).or_default() += 1;
            }
        }
        if left.is_empty() {
            return "Not measured: the ceiling did not run.\n\n".into();
        }
        let mut s = String::new();
        for (level, (episodes, n, meshes)) in left {
            let mut by: Vec<(String, usize)> = meshes.into_iter().collect();
            by.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
            let list: Vec<String> = by
                .iter()
                .map(|(m, k)| {
                    let rule = premise
                        .iter()
                        .find(|r| &r.object == m)
                        .and_then(|r| r.failing_rule.clone())
                        .unwrap_or_else(|| "every pose has a grasp alone on the table".into());
                    format!("{m} ×{k} ({rule})")
                })
                .collect();
            let _ = writeln!(
                s,
                "- Level {level}: {n} object{} left in {episodes} episodes{}{}",
                if n == 1 { "" } else { "s" },
                if list.is_empty() { "." } else { ": " },
                list.join(", ")
            );
        }
        s.push_str(
            "\nIn brackets, the rule that fails the object's likeliest failing resting pose alone on \
             the table (`premise.csv`); an object left in such a pose caps every planner.\n\n",
        );
        s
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
        // An opened folder (a Slurm task's, a report's) may be of other rules: it may be
        // reported, but not played on.
        if self.config.planner_rules != PLANNER_RULES {
            return Err(BenchError::File(FileError::format(
                self.dir.join(CONFIG_FILE),
                rules_mismatch(self.config.planner_rules),
            )));
        }
        let cells = self.cells();
        let Some(&(level, planner)) = cells.get(index) else {
            return Err(BenchError::File(FileError::format(
                self.dir.join(CONFIG_FILE),
                format!("cell {index}: the benchmark has {} cells", cells.len()),
            )));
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
                    |e| BenchError::File(FileError::format(path.clone(), e.to_string())),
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

    /// The cells of the finished episodes, each scene's objects marked seen or unseen by
    /// `trained` (the model's training meshes; unknown without).
    pub fn summary(&self, trained: Option<&TrainedMeshes>) -> Vec<Cell> {
        let records = self.records();
        // Every planner of a level plays the same scene: read each scene file once.
        let mut by_scene = std::collections::HashMap::new();
        if let Some(t) = trained {
            for r in &records {
                by_scene.entry((r.level, r.episode)).or_insert_with(|| {
                    self.scene(r.level, r.episode)
                        .map_or(Familiarity::Unknown, |scene| t.familiarity(&scene))
                });
            }
        }
        let familiarity = |r: &EpisodeRecord| {
            by_scene.get(&(r.level, r.episode)).copied().unwrap_or(Familiarity::Unknown)
        };
        summarize(&records, &familiarity)
    }

    /// Writes `summary.csv`, `premise.csv` and `index.md` from the finished episodes; `chart`
    /// is the PNG the caller drew (linked when given), `model_note` what the report says about
    /// the model, `trained` the model's training meshes (seen or unseen objects).
    pub fn write_report(
        &self,
        chart: Option<&str>,
        model_note: Option<&str>,
        trained: Option<&TrainedMeshes>,
    ) -> Result<(PathBuf, Vec<Cell>), BenchError> {
        let records = self.records();
        let cells = self.summary(trained);
        write(&self.dir.join("summary.csv"), &csv(&cells))?;
        let premise = self.premise()?;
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
             happens to have, the object's support or the lift's load, so it is what a perfect \
             grasp-quality network would do. *ceiling* executes the oracle's candidates in its order on a \
             copy of the true scene and takes the first that succeeds: what any planner could reach with \
             these candidates in this simulator.\n"
        );
        let _ = writeln!(s, "## What caps the ceiling\n");
        s.push_str(&self.ceiling_caps(&records, &premise));
        let _ = writeln!(s, "## Paired differences per level\n");
        s.push_str(&paired_table(&records));
        let _ = writeln!(s, "## The premise: objects the cup can lift\n");
        s.push_str(&premise_section(&premise, c.premise, c.objects));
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
#[cfg(test)]
mod tests {
    use super::*;

    fn cell(level: u8, planner: PlannerKind, successes: usize, attempts: usize) -> Cell {
        let ci = suction_stats::wilson(successes, attempts);
        Cell {
            level,
            planner,
            episodes: 1,
            attempts,
            successes,
            objects: Familiarity::Unknown,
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
    fn a_level_added_later_gets_its_premise_and_scenes_drawn_without_it_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let folder = |name: &str, meshes: &[&str]| {
            let p = d.path().join(name);
            std::fs::create_dir_all(&p).unwrap();
            let obj = suction_mesh::procedural::builtin("box_60x60x60").unwrap().to_obj();
            for m in meshes {
                std::fs::write(p.join(format!("{m}.obj")), &obj).unwrap();
            }
            p.display().to_string()
        };
        let mut config = BenchConfig::new(vec![1], vec![PlannerKind::Random], 1);
        config.basic_meshes = folder("basic", &["plain"]);
        config.typical_meshes = folder("typical", &["light", "heavy"]);
        config.objects = suction_mesh::split::Half::All;
        // No vacuum cup lifts 5 kg: the premise fails it.
        config.masses.0.insert("heavy".into(), 5.0);
        let out = d.path().join("bench");
        let bench = Bench::create(&out, config.clone()).unwrap();
        bench.scene(1, 0).unwrap();
        let checked = |b: &Bench| -> Vec<(String, bool)> {
            b.premise().unwrap().into_iter().map(|r| (r.object, r.passes)).collect()
        };
        assert_eq!(checked(&bench), vec![("plain".to_string(), true)]);
        // Extended to a typical level, the folder's premise covers its objects too.
        let bench = Bench::create(&out, BenchConfig { levels: vec![1, 4], ..config }).unwrap();
        let scene = bench.scene(4, 0).unwrap();
        assert!(!scene.objects.is_empty());
        assert!(scene.objects.iter().all(|o| o.mesh == "light"), "{:?}", scene.objects);
        let rows = checked(&bench);
        assert!(rows.contains(&("heavy".to_string(), false)), "{rows:?}");
        assert!(rows.contains(&("light".to_string(), true)), "{rows:?}");
        // A scene that holds a failing object (drawn before the premise covered its level)
        // is refused, by name.
        let mut unchecked = scene.clone();
        unchecked.objects[0].mesh = "heavy".into();
        unchecked.write(&out.join("scenes/level-4/scene-001.json")).unwrap();
        let e = bench.scene(4, 1).unwrap_err().to_string();
        assert!(
            e.contains("scene-001.json") && e.contains("heavy") && e.contains("premise"),
            "{e}"
        );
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
        // The folder records every object's mass.
        assert_eq!(bench.config.masses.0.len(), 12, "{:?}", bench.config.masses);
        let more = BenchConfig { masses: bench.config.masses.clone(), ..more };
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
        let first = Bench::create(fresh.path(), config.clone()).unwrap().config;
        assert_eq!(Bench::create(fresh.path(), config.clone()).unwrap().config, first);
    }

    #[test]
    fn an_older_folder_reads_as_the_rules_it_ran_and_is_not_played_on() {
        let dir = tempfile::tempdir().unwrap();
        let config = BenchConfig::new(vec![1], vec![PlannerKind::CnnbCl], 1);
        // What a rule-version-3 build wrote: no stop table (one share for every planner).
        let text = toml::to_string(&config)
            .unwrap()
            .replace(&format!("planner_rules = {PLANNER_RULES}"), "planner_rules = 3");
        let old: String = text
            .split("\n[")
            .filter(|t| !t.starts_with("episode.give_up_share_of]"))
            .collect::<Vec<_>>()
            .join("\n[");
        assert!(text.contains("give_up_share_of") && !old.contains("give_up_share_of"));
        std::fs::write(dir.path().join(CONFIG_FILE), &old).unwrap();
        let bench = Bench::open(dir.path()).unwrap();
        assert_eq!(bench.config.planner_rules, 3);
        assert_eq!(bench.config.episode.give_up_share_for(PlannerKind::CnnbCl), 0.98);
        let e = bench.run_cell(0, None, &mut ShapeCache::default(), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("rule version 3"), "{e}");
        // This build's file keeps its table.
        let now = BenchConfig::from_toml(&toml::to_string(&config).unwrap()).unwrap();
        assert_eq!(now.episode.give_up_share_for(PlannerKind::CnnbCl), 0.5);
        assert_eq!(now, config);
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

    #[test]
    fn the_paired_table_compares_cnnb_cl_per_level_and_sizes_the_run() {
        assert!(paired_table(&[]).starts_with("Not measured"));
        let mut rs = Vec::new();
        for e in 0..20 {
            // Level 1: the ceiling picks 4 of 4 and CNNB-CL 3 of 4, on every scene.
            rs.push(record(1, PlannerKind::Ceiling, e, &[true, true, true, true]));
            rs.push(record(1, PlannerKind::CnnbCl, e, &[true, true, true, false]));
            // Level 2: CNNB-CL and the patch metric each win half the scenes.
            let (x, y) = if e % 2 == 0 { (true, false) } else { (false, true) };
            rs.push(record(2, PlannerKind::CnnbCl, e, &[x, true]));
            rs.push(record(2, PlannerKind::PatchMetric, e, &[y, true]));
        }
        let t = paired_table(&rs);
        assert!(t.contains("| cnnb-cl − ceiling | -25.0 [-25.0, -25.0] | – |"), "{t}");
        assert!(t.contains("| cnnb-cl − patch-metric | – | +0.0 ["), "{t}");
        assert!(!t.contains("cnn-no-feedback"), "a pair that never ran is left out: {t}");
        assert!(t.contains("Paired on the same scenes, clearance"), "{t}");
        assert!(t.contains("with 20 episodes per level; ±3 points takes about"), "{t}");
    }
}
