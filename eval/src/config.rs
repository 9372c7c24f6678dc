//! Sweep configs (TOML) and presets: which models are trained, with what shared budget, and
//! how the noise study is run.

use serde::{Deserialize, Serialize};
use suction_schema::InvalidConfig;
use suction_train::config::Recipe;
use suction_train::{ModelConfig, TrainConfig};

/// Fig. 9 of the paper: every width factor × every kernel size, at a fixed depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Width factors `c`.
    pub widths: Vec<i64>,
    /// Kernel sizes `k`.
    pub kernels: Vec<i64>,
    /// ResNet units `u`.
    pub units: i64,
}

/// Table 1 of the paper: ResNet depth at a fixed width and kernel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthConfig {
    /// ResNet units `u`.
    pub units: Vec<i64>,
    /// Width factor `c`.
    pub width: i64,
    /// Kernel size `k`.
    pub kernel: i64,
}

/// Held-out evaluation of every member.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Test rows every member is scored on (the first ones in shard order; `0`: all).
    pub examples: u64,
    /// Candidates scored at once for the timing (the paper's 2,000).
    pub candidates: usize,
    /// Timed repeats of that scoring (the median is reported).
    pub timing_repeats: usize,
}

/// The noise-robustness study (Fig. 10, Table 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Held-out grasps, picked evenly by rank over the sealed qualities (`q < F_N`).
    pub examples: usize,
    /// Noise levels σ (fraction of the cup radius), ascending; the first is the reference.
    pub sigmas: Vec<f64>,
    /// Degree of the polynomial fit of prediction against true quality.
    pub degree: usize,
    /// Seed of the new noise.
    pub seed: u64,
    /// Test rows scanned for candidates (`0`: the whole test split).
    pub scan_limit: u64,
    /// Ranking: the best `top_k` of groups of `group` grasps.
    pub top_k: usize,
    /// Group size for the top-k comparison.
    pub group: usize,
}

/// The 3-level classifier of Table 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Quality thresholds (N), ascending: see [`TrainConfig::class_thresholds`].
    pub thresholds: Vec<f32>,
    /// Its architecture (the regression reference's, for a fair comparison).
    pub model: ModelConfig,
}

/// A sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepConfig {
    /// Sweep name (default report folder `reports/<name>`).
    pub name: String,
    /// The budget every member shares. Its `model.readout` is every grid and depth member's
    /// readout; width, kernel, units and `class_thresholds` are set per member.
    pub train: TrainConfig,
    /// Fig. 9.
    pub grid: GridConfig,
    /// Table 1.
    pub depth: DepthConfig,
    /// The regressor the noise study uses (also trained if not in the grid or depth lists).
    pub reference: ModelConfig,
    /// Table 5's classifier.
    pub classifier: ClassifierConfig,
    /// Held-out evaluation.
    pub eval: EvalConfig,
    /// Noise study.
    pub noise: NoiseConfig,
}

/// Names of the presets.
pub const PRESETS: [&str; 3] = ["paper", "default", "tiny"];

impl suction_schema::preset::Preset for SweepConfig {
    const KIND: &'static str = "sweep";
    const PRESETS: &'static [&'static str] = &PRESETS;
    fn preset(name: &str) -> Option<Self> {
        Self::preset(name)
    }
    fn parse(text: &str) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        let c: Self = toml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }
}

impl SweepConfig {
    /// `paper`: the paper's 200-epoch budget for every member (a GPU or a cluster);
    /// `default`: the same sweep on a budget that finishes in under 2 hours on 2 CPU cores;
    /// `tiny`: two small regressors and a classifier, seconds, for tests.
    pub fn preset(name: &str) -> Option<Self> {
        let paper = Self {
            name: name.into(),
            train: TrainConfig { eval_examples: 20_000, ..TrainConfig::preset("paper")? },
            grid: GridConfig { widths: vec![1, 2, 4, 8], kernels: vec![3, 5, 7], units: 2 },
            depth: DepthConfig { units: vec![2, 3, 4, 5], width: 4, kernel: 3 },
            reference: ModelConfig::new(4, 3, 2),
            classifier: ClassifierConfig {
                thresholds: vec![3.0, 10.0],
                model: ModelConfig::new(4, 3, 2),
            },
            eval: EvalConfig { examples: 20_000, candidates: 2_000, timing_repeats: 10 },
            noise: NoiseConfig {
                examples: 6_000,
                sigmas: vec![0.01, 0.03, 0.05, 0.07, 0.09],
                degree: 5,
                seed: 1,
                scan_limit: 0,
                top_k: 10,
                group: 2_000,
            },
        };
        match name {
            "paper" => Some(paper),
            // c = 8 and the paper's depth list at c = 4 only converge on the `paper` budget (a
            // GPU or a cluster); on 2 CPU cores the grid stops at c = 4 and the depth list,
            // the reference and the classifier use the default training preset's c = 1.
            "default" => {
                let make_train = TrainConfig::preset("default")?;
                Some(Self {
                    train: TrainConfig {
                        name: "default".into(),
                        // 150,000 examples per member: what 2 hours hold on 2 cores, where
                        // c = 4, k = 7 trains at ~100 examples/s (24 min) and the nine grid
                        // members take 62 min together (the 2026-12-17 run). Ten short epochs rather
                        // than a few long ones: the plateau test reads the last epoch, so it
                        // judges the last tenth of the budget, where the cosine schedule has
                        // all but stopped; the report prints each member's last-epoch gain so
                        // the reader sees how flat it is.
                        epochs: 10,
                        examples_per_epoch: 15_000,
                        shuffle_buffer: 50_000,
                        eval_examples: 5_000,
                        // The default preset's recipe without its ranking pool: the pool costs
                        // 16 % more time per example, which the sweep's 2-hour budget has not
                        // got.
                        recipe: Recipe { combined_weight: 1.0, ..Recipe::ranking() },
                        // The sweep compares networks: no trees beside its members.
                        trees: None,
                        ..make_train.clone()
                    },
                    grid: GridConfig { widths: vec![1, 2, 4], kernels: vec![3, 5, 7], units: 2 },
                    depth: DepthConfig { units: vec![2, 3, 4, 5], width: 1, kernel: 3 },
                    // `make train`'s architecture (c = 1, k = 3, u = 2, flatten readout), whose
                    // readout every member shares.
                    reference: make_train.model,
                    classifier: ClassifierConfig {
                        thresholds: vec![3.0, 10.0],
                        model: make_train.model,
                    },
                    // 100,000 rows: 50 disjoint groups of 2,000 for top-10 and regret@1 (20,000
                    // rows gave 50 overlapping draws, whose column moved by a few hundredths
                    // between members for no reason of theirs).
                    eval: EvalConfig { examples: 100_000, ..paper.eval.clone() },
                    noise: NoiseConfig { scan_limit: 150_000, ..paper.noise.clone() },
                    ..paper
                })
            }
            "tiny" => Some(Self {
                train: TrainConfig {
                    epochs: 2,
                    examples_per_epoch: 3_000,
                    threads: 1,
                    ..TrainConfig::preset("tiny")?
                },
                grid: GridConfig { widths: vec![1], kernels: vec![3], units: 2 },
                depth: DepthConfig { units: vec![3], width: 1, kernel: 3 },
                reference: ModelConfig::new(1, 3, 2),
                classifier: ClassifierConfig {
                    thresholds: vec![3.0, 10.0],
                    model: ModelConfig::new(1, 3, 2),
                },
                // Limits that a test dataset never reaches, so a big dataset stays quick.
                eval: EvalConfig { examples: 5_000, candidates: 2_000, timing_repeats: 2 },
                noise: NoiseConfig {
                    examples: 150,
                    sigmas: vec![0.01, 0.05, 0.09],
                    scan_limit: 20_000,
                    ..paper.noise.clone()
                },
                ..paper
            }),
            _ => None,
        }
    }

    /// Checks the fields; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        self.train.validate().map_err(|e| e.within("train"))?;
        if self.grid.widths.is_empty() || self.grid.kernels.is_empty() {
            return Err(InvalidConfig::new("grid.widths and grid.kernels", "must not be empty"));
        }
        let thresholds = &self.classifier.thresholds;
        if thresholds.is_empty() {
            return Err(InvalidConfig::new("classifier.thresholds", "must not be empty"));
        }
        for m in self.members() {
            m.train.validate().map_err(|e| e.within(&format!("member {}", m.id)))?;
        }
        let n = &self.noise;
        if n.sigmas.len() < 2 || n.sigmas.windows(2).any(|w| w[0] >= w[1]) {
            return Err(InvalidConfig::new(
                "noise.sigmas",
                format!("must be at least two increasing values, got {:?}", n.sigmas),
            ));
        }
        if n.sigmas.iter().any(|&s| !(0.0..=1.0).contains(&s)) {
            return Err(InvalidConfig::new(
                "noise.sigmas",
                "are fractions of the cup radius, in [0, 1]",
            ));
        }
        if n.examples <= n.degree + 1 {
            return Err(InvalidConfig::new(
                "noise.examples",
                format!("({}) must exceed noise.degree + 1 ({})", n.examples, n.degree + 1),
            ));
        }
        if n.top_k == 0 || n.group < n.top_k {
            return Err(InvalidConfig::new("noise.top_k", "must be >= 1 and at most noise.group"));
        }
        if self.eval.candidates == 0 || self.eval.timing_repeats == 0 {
            return Err(InvalidConfig::new(
                "eval.candidates and eval.timing_repeats",
                "must be >= 1",
            ));
        }
        Ok(())
    }

    /// The members, in training order (cheapest-first within the grid), without duplicates:
    /// the grid, the depth list, the reference regressor, the classifier.
    pub fn members(&self) -> Vec<Member> {
        let mut out: Vec<Member> = Vec::new();
        let mut add = |model: ModelConfig, classifier: bool| {
            let id = Member::id_of(&model, classifier);
            if out.iter().any(|m| m.id == id) {
                return;
            }
            let train = TrainConfig {
                name: format!("{}-{id}", self.name),
                model,
                class_thresholds: if classifier {
                    self.classifier.thresholds.clone()
                } else {
                    Vec::new()
                },
                ..self.train.clone()
            };
            out.push(Member { id, model, classifier, train });
        };
        let (readout, summaries) = (self.train.model.readout, self.train.model.summaries);
        let model = |width, kernel, units| ModelConfig {
            readout,
            summaries,
            ..ModelConfig::new(width, kernel, units)
        };
        for &width in &self.grid.widths {
            for &kernel in &self.grid.kernels {
                add(model(width, kernel, self.grid.units), false);
            }
        }
        for &units in &self.depth.units {
            add(model(self.depth.width, self.depth.kernel, units), false);
        }
        add(self.reference, false);
        add(self.classifier.model, true);
        out
    }
}

/// One model of the sweep: an independent training job.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// Folder name under `members/`: `c4-k3-u2`, or `classifier-c4-k3-u2`.
    pub id: String,
    /// Architecture.
    pub model: ModelConfig,
    /// Whether it is the quality-level classifier.
    pub classifier: bool,
    /// Its full training config.
    pub train: TrainConfig,
}

impl Member {
    /// The folder name of a member.
    pub fn id_of(m: &ModelConfig, classifier: bool) -> String {
        let base = format!("c{}-k{}-u{}", m.width, m.kernel, m.units);
        if classifier { format!("classifier-{base}") } else { base }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_cover_the_papers_sweep() {
        for p in PRESETS {
            let cfg = SweepConfig::preset(p).unwrap();
            cfg.validate().unwrap_or_else(|e| panic!("{p}: {e}"));
            let text = toml::to_string(&cfg).unwrap();
            assert_eq!(toml::from_str::<SweepConfig>(&text).unwrap(), cfg, "{p} round trip");
        }
        let paper = SweepConfig::preset("paper").unwrap();
        let ids: Vec<String> = paper.members().into_iter().map(|m| m.id).collect();
        // 12 grid members, u = 3, 4, 5 at c = 4, k = 3 (u = 2 is in the grid), the classifier.
        assert_eq!(ids.len(), 12 + 3 + 1, "{ids:?}");
        assert!(ids.contains(&"c8-k7-u2".to_string()) && ids.contains(&"c4-k3-u5".to_string()));
        assert_eq!(ids.last().unwrap(), "classifier-c4-k3-u2");
        assert_eq!(SweepConfig::preset("tiny").unwrap().members().len(), 3);
        // The 2-core sweep: the 9 grid members, u = 3, 4, 5 at the default training preset's
        // c = 1, k = 3 (also the reference), the classifier at that width; every member sees
        // the same examples, and the held-out rows make 50 disjoint groups of 2,000.
        let default = SweepConfig::preset("default").unwrap();
        let ids: Vec<String> = default.members().into_iter().map(|m| m.id).collect();
        assert_eq!(ids.len(), 9 + 3 + 1, "{ids:?}");
        let train = suction_train::TrainConfig::preset("default").unwrap();
        assert_eq!(default.reference, train.model);
        assert!(default.members().iter().all(|m| m.model.readout == train.model.readout));
        assert_eq!(
            ids.last().unwrap(),
            &format!("classifier-{}", Member::id_of(&train.model, false))
        );
        assert!(default.eval.examples >= 50 * default.eval.candidates as u64);
    }

    #[test]
    fn bad_configs_name_the_field() {
        let mut cfg = SweepConfig::preset("tiny").unwrap();
        cfg.noise.sigmas = vec![0.05, 0.01];
        assert_eq!(cfg.validate().unwrap_err().field, "noise.sigmas");
        let mut cfg = SweepConfig::preset("tiny").unwrap();
        cfg.grid.kernels = vec![4];
        let e = cfg.validate().unwrap_err();
        assert!(e.field.starts_with("member ") && e.field.ends_with(".model.kernel"), "{e}");
        let mut cfg = SweepConfig::preset("tiny").unwrap();
        cfg.classifier.thresholds = vec![10.0, 3.0];
        assert!(cfg.validate().unwrap_err().field.ends_with("class_thresholds"));
    }
}
