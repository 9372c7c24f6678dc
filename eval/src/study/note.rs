//! How to read a study's CNN rows: the model behind them, whether its training converged and
//! whether it reaches the ranking target on a dataset it never saw.

use std::path::Path;
use suction_picking::seen::TrainedMeshes;
use suction_train::evaluation::Evaluation;

/// What the report says about the model behind the CNN planners, under-training included.
pub fn model_note(
    cfg: &suction_picking::BenchConfig,
    model: Option<&suction_train::Scorer>,
    trained: Option<&TrainedMeshes>,
) -> String {
    match (&cfg.model, model) {
        (Some(run), Some(m)) => {
            run_note(run, m, trained) + " " + if trained.is_some() { SEEN_OBJECTS } else { OBJECTS_UNKNOWN }
        }
        _ => "The CNN planners did not run (no --model): train one with `make train` and pass MODEL=runs/default.".into(),
    }
}

/// [`model_text`] for the loaded model of `run`, with its evaluation on another dataset when
/// the run folder has one: one on objects it was never trained on first (by mesh name against
/// `trained`, the meshes of its dataset), since those are what a user's unknown objects read.
pub fn run_note(run: &str, m: &suction_train::Scorer, trained: Option<&TrainedMeshes>) -> String {
    let fresh = suction_train::evaluation::other_dataset_evaluations(
        Path::new(run),
        &m.card.dataset_manifest_sha256,
        m.symmetries(),
        m.trees_weight(),
    );
    let objects = |e: &Evaluation| objects_of(e.objects.iter().map(|o| o.mesh.as_str()), trained);
    let chosen = fresh.iter().min_by_key(|e| objects(e));
    model_text(run, &m.card, m.trees_weight(), chosen.map(|e| (e, objects(e))))
}

/// How the objects of an evaluation's rows relate to the model's training meshes, in the
/// order a note prefers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Objects {
    Unseen,
    Mixed,
    Unknown,
    Seen,
}

/// How the rows of these meshes (an evaluation's per-object rows) relate to `trained`.
fn objects_of<'a>(
    meshes: impl Iterator<Item = &'a str>,
    trained: Option<&TrainedMeshes>,
) -> Objects {
    let Some(t) = trained else { return Objects::Unknown };
    let (mut seen, mut unseen) = (0, 0);
    for m in meshes {
        if t.contains_name(m) { seen += 1 } else { unseen += 1 }
    }
    match (seen, unseen) {
        (0, 0) => Objects::Unknown,
        (0, _) => Objects::Unseen,
        (_, 0) => Objects::Seen,
        _ => Objects::Mixed,
    }
}

impl Objects {
    fn words(self) -> &'static str {
        match self {
            Objects::Unseen => "objects it was never trained on",
            Objects::Mixed => "objects it was partly trained on",
            Objects::Unknown => "objects it may have been trained on",
            Objects::Seen => {
                "objects it was trained on, which read higher than unknown objects would"
            }
        }
    }
}

/// How the tables tell seen objects from unseen ones.
pub const SEEN_OBJECTS: &str = "**Seen and unseen objects.** Each scene's objects are marked \
    *seen* or *unseen* by their mesh SHA-256 against the model's dataset (`_meshes.json`); the \
    paper picks unknown objects, so the unseen rows are the headline. A model that has not seen \
    the benchmark's half of the objects: `make dataset HOLDOUT=1` (`suction generate \
    --hold-out-benchmark`), then `make train`.";

/// Said when the model's dataset is not on this machine.
pub const OBJECTS_UNKNOWN: &str = "**Objects seen or not: unknown.** The model's dataset folder \
    is not on this machine, so the tables cannot say whether it was trained on these objects.";

/// The training's ranking target: top-10-of-2,000 precision on a dataset the model never
/// saw (`train/README.md`, "Results": the column heads).
pub const TOP10_TARGET: f64 = 0.45;

/// [`model_note`]'s text for the model in `run` with this card and, when the run folder has
/// one, its evaluation on another dataset (`suction-train evaluate`), which is the number the
/// targets are checked on; the card's own numbers come from its training set's test split,
/// which reads higher.
fn model_text(
    run: &str,
    c: &suction_train::ModelCard,
    trees_weight: Option<f32>,
    fresh: Option<(&Evaluation, Objects)>,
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
    if let Some((e, objects)) = fresh {
        s += &format!(
            "; on `{}`, a dataset it was not trained on ({} rows of {}, `suction-train evaluate`), {:.3} and {:.3}",
            e.dataset,
            e.metrics.rows,
            objects.words(),
            e.metrics.spearman_sealed,
            e.metrics.top10_precision
        );
    }
    s += ": ";
    s += &verdict(
        c.convergence.converged,
        fresh.map(|(e, _)| e.metrics.top10_precision),
        c.metrics.top10_precision,
    );
    s
}

/// How to read the CNN rows: whether the model converged and, on a dataset it was not trained
/// on when there is one (else on its own test split, which reads higher), whether it reaches the
/// top-10 target.
fn verdict(converged: bool, fresh_top10: Option<f64>, split_top10: f64) -> String {
    if !converged {
        return "**the model did not converge (under-trained)**, so the CNN rows understate the method.".into();
    }
    let below = "so the CNN rows measure this model, not the method's ceiling.";
    let target = format!("the ranking target (top-10-of-2,000 ≥ {TOP10_TARGET})");
    let on = match fresh_top10 {
        Some(t) if t >= TOP10_TARGET => {
            format!("and on that dataset the network reaches {target}.")
        }
        Some(_) => format!("but on that dataset the network is below {target}, {below}"),
        None if split_top10 < TOP10_TARGET => {
            format!("but on those rows the network is below {target}, {below}")
        }
        None => format!(
            "and on those rows the network reaches {target}. The target is checked on a fresh dataset made with another seed (`suction-train evaluate --model RUN --data FRESH --rows all`, see train/README.md), which reads lower, so read the CNN rows as this model's, not as the target met."
        ),
    };
    format!("the training converged by its plateau test, {on}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_judges_the_target_on_fresh_rows_first() {
        assert!(verdict(false, Some(0.9), 0.9).contains("did not converge"));
        assert!(verdict(true, Some(0.46), 0.3).contains("that dataset the network reaches"));
        // A test split above the target does not count when a fresh dataset is below it.
        assert!(verdict(true, Some(0.40), 0.5).contains("that dataset the network is below"));
        assert!(verdict(true, None, 0.40).contains("on those rows the network is below"));
        let split_only = verdict(true, None, 0.5);
        assert!(split_only.contains("not as the target met"), "{split_only}");
    }

    #[test]
    fn a_fresh_dataset_of_objects_never_trained_on_comes_first() {
        let dir = tempfile::tempdir().unwrap();
        let meshes = r#"[{"name": "a", "sha256": "1", "triangles": 4, "test": false},
                         {"name": "b", "sha256": "2", "triangles": 4, "test": false},
                         {"name": "held", "sha256": "3", "triangles": 4, "test": true}]"#;
        let path = suction_schema::layout::side_file(dir.path(), suction_schema::layout::MESHES);
        std::fs::write(path, meshes).unwrap();
        let t = TrainedMeshes::read(dir.path()).unwrap();
        let of = |names: &[&str]| objects_of(names.iter().copied(), Some(&t));
        assert_eq!(of(&["a", "b"]), Objects::Seen);
        // A mesh held out for the test split was not trained on.
        assert_eq!(of(&["held", "c"]), Objects::Unseen);
        assert_eq!(of(&["a", "c"]), Objects::Mixed);
        assert_eq!(of(&[]), Objects::Unknown);
        assert_eq!(objects_of(["c"].into_iter(), None), Objects::Unknown);
        let mut order = [Objects::Seen, Objects::Unknown, Objects::Mixed, Objects::Unseen];
        order.sort();
        assert_eq!(order[0], Objects::Unseen);
        assert_eq!(order[3], Objects::Seen);
    }
}
