//! The trees step of a run: gradient-boosted trees ([`crate::trees`]) fitted on the run's own
//! training rows after the network, and the mix of both scored on the run's test rows for the
//! model card.

use super::Kept;
use crate::TrainError;
use crate::baselines::scores_of;
use crate::card::{ModelCard, TreesCard};
use crate::config::TreeSettings;
use crate::data::{Examples, Labels, Rows, ShardSet, read_labelled};
use crate::metrics::{evaluate, sure_pick};
use crate::trees::{TREES_FILE, Trees};
use std::path::Path;
use suction_schema::PATCH_LEN;

/// Fits trees beside the trained model in `run` on its own training data `data` (every 2nd
/// row of the training split, the validation rows left out, up to `settings.rows`) and writes
/// them to `run/trees.json`, from where [`crate::Scorer::load`] mixes them in. `data` must be
/// the dataset the model was trained on (by manifest), so that both halves of the mix hold out
/// the same rows.
pub fn fit_for_run(run: &Path, data: &Path, settings: TreeSettings) -> Result<Trees, TrainError> {
    let card = ModelCard::read(run)?;
    fit(run, data, &ShardSet::open(data)?, &card, settings)
}

/// [`fit_for_run`] for the model `card` of `run`, trained on `shards` (opened from `data`).
pub(crate) fn fit(
    run: &Path,
    data: &Path,
    shards: &ShardSet,
    card: &ModelCard,
    settings: TreeSettings,
) -> Result<Trees, TrainError> {
    settings.validate()?;
    if shards.manifest_sha256 != card.dataset_manifest_sha256 {
        return Err(TrainError::Trees(format!(
            "{} is not the dataset {} was trained on ({}): fit the trees on the model's own \
             training data, so that both hold out the same test rows",
            data.display(),
            run.display(),
            card.dataset
        )));
    }
    let rows = Rows::Train { validation_fraction: card.config.recipe.validation_fraction };
    let labels = Labels::of(&card.config.recipe, shards.metric.normal_force() as f32);
    let all = read_labelled(&shards.files, rows, 2 * settings.rows as u64, labels)?;
    let mut ex = Examples::default();
    for i in (0..all.len()).step_by(2) {
        ex.patches.extend_from_slice(&all.patches[i * PATCH_LEN..(i + 1) * PATCH_LEN]);
        ex.quality.push(all.quality[i]);
        ex.sealed_fraction.push(all.sealed_fraction[i]);
        ex.radius_mm.push(all.radius_mm[i]);
        ex.table_mm.push(all.table_mm[i]);
    }
    if ex.len() < 100 {
        return Err(TrainError::NoRows { data: data.into(), what: "fewer than 200 training rows" });
    }
    let f_n = shards.metric.normal_force() as f32;
    let trees =
        Trees::fit(&ex, f_n, settings, data.display().to_string(), shards.manifest_sha256.clone())?;
    trees.save(&run.join(TREES_FILE))?;
    Ok(trees)
}

/// The card's record of the mix: the network's calibrated predictions `kept` of the test rows
/// `test` mixed with `trees`, scored as [`crate::evaluation::evaluate_run`] scores a model
/// with trees (the sure pick checked by the card's patch-metric baseline).
pub(crate) fn mixed_card(
    card: &ModelCard,
    trees: &Trees,
    test: &Examples,
    kept: Kept,
    f_n: f32,
) -> TreesCard {
    let (mut pred, mut seal) = (kept.test, kept.test_seal);
    trees.mix(&test.patches, &mut pred, seal.as_mut());
    let opts = card.config.eval_options(f_n);
    let mut metrics = evaluate(&pred, &test.truth(), &opts);
    metrics.sure_pick = seal.as_ref().map(|s| {
        sure_pick(&pred, s, scores_of(&card.baselines, "patch-metric"), &test.truth(), &opts)
    });
    TreesCard { weight: trees.settings().weight, metrics }
}

/// Fits a trained run's trees ([`fit_for_run`]), scores the mix on the run's own test rows
/// (the rows of its card's metrics) and records it in the card (`model.json`), which it
/// returns: `suction-train trees` on a run trained without `[trees]`.
pub fn fit_and_record(
    run: &Path,
    data: &Path,
    settings: TreeSettings,
    device: tch::Device,
    progress: bool,
) -> Result<ModelCard, TrainError> {
    let bar = spinner(progress, format!("fitting trees ({} rows)", settings.rows));
    let trees = fit_for_run(run, data, settings)?;
    bar.set_message("scoring the model with its trees on the test split");
    let mut card = ModelCard::read(run)?;
    let ev = crate::evaluation::evaluate_run(
        run,
        data,
        Rows::Test,
        card.config.eval_examples,
        device,
        None,
        false,
        true,
    )?;
    bar.finish_and_clear();
    card.trees = Some(TreesCard { weight: trees.settings().weight, metrics: ev.metrics });
    super::write_card(run, &card)?;
    Ok(card)
}

/// A spinner on standard error while the trees are fitted, when it is a terminal.
pub(crate) fn spinner(on: bool, message: String) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !on || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner().with_message(message);
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}
