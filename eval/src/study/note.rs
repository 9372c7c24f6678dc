//! How to read a study's CNN rows: the model behind them, whether its training converged and
//! whether it reaches the ranking target on a dataset it never saw.

use std::path::Path;

/// What the report says about the model behind the CNN planners, under-training included.
pub fn model_note(
    cfg: &suction_picking::BenchConfig,
    model: Option<&suction_train::Scorer>,
    objects_known: bool,
) -> String {
    match (&cfg.model, model) {
        (Some(run), Some(m)) => {
            run_note(run, m) + " " + if objects_known { SEEN_OBJECTS } else { OBJECTS_UNKNOWN }
        }
        _ => "The CNN planners did not run (no --model): train one with `make train` and pass MODEL=runs/default.".into(),
    }
}

/// [`model_text`] for the loaded model of `run`, with its evaluation on another dataset when
/// the run folder has one.
pub fn run_note(run: &str, m: &suction_train::Scorer) -> String {
    let fresh = suction_train::evaluation::other_dataset_evaluations(
        Path::new(run),
        &m.card.dataset_manifest_sha256,
        m.symmetries(),
        m.trees_weight(),
    );
    model_text(run, &m.card, m.trees_weight(), fresh.first())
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
    let target = format!("the ranking target (top-10-of-2,000 ≥ {TOP10_TARGET})");
    let on = match fresh_top10 {
        Some(t) if t >= TOP10_TARGET => {
            format!("and on the unseen dataset the network reaches {target}.")
        }
        Some(_) => format!("but on the unseen dataset the network is below {target}, {below}"),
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
