//! The learned layers over a trained model's clusters, learned from one shared set of
//! held-out models ([`super::held_out`]): the discriminative layer ([`crate::rescore`])
//! and spotting's acceptance rule ([`crate::accept`]). Training them apart would train
//! the held-out models twice.

use super::TrainConfig;
use crate::model::Model;
use crate::motion::Motion;

/// Which layers [`fit_layers`] learns.
#[derive(Clone, Debug, Default)]
pub struct Layers {
    /// Learn the discriminative layer.
    pub rescore: Option<crate::rescore::LearnConfig>,
    /// Learn the acceptance rule.
    pub accept: Option<crate::accept::LearnConfig>,
}

impl Layers {
    /// Both layers with their default settings: what `motionwarp train` learns.
    pub fn all() -> Self {
        Layers {
            rescore: Some(Default::default()),
            accept: Some(Default::default()),
        }
    }
}

/// What [`fit_layers`] found on the way: how the discriminative layer's candidates did
/// on held-out groups (`None` where it was not asked for or had nothing to learn from).
#[derive(Clone, Debug, Default)]
pub struct LayerReport {
    /// The discriminative layer's choice ([`crate::rescore::choose`]).
    pub rescore: Option<crate::rescore::Choice>,
}

/// Learns the asked-for `layers` of `model` (trained with `cfg` on `clips` and `labels`)
/// and stores them in it; `groups` gives each clip's group (for example its performer
/// style; empty or a single group: clips are dealt into groups by index). A layer with
/// nothing to learn from, or a discriminative layer that did worse than the nearest
/// prototype on a held-out group, is left `None`.
pub fn fit_layers(
    model: &mut Model,
    clips: &[Motion],
    labels: &[String],
    groups: &[String],
    cfg: &TrainConfig,
    layers: &Layers,
) -> Result<LayerReport, String> {
    fit_layers_with_progress(model, clips, labels, groups, cfg, layers, &|_, _| {})
}

/// [`fit_layers`], calling `progress(done, total)` (from worker threads) as the held-out
/// models are trained ([`super::held_out_with_progress`]: one call per held-out group, the
/// longest part of the work); not called when no layer is asked for. Progress changes
/// nothing in the model.
pub fn fit_layers_with_progress(
    model: &mut Model,
    clips: &[Motion],
    labels: &[String],
    groups: &[String],
    cfg: &TrainConfig,
    layers: &Layers,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<LayerReport, String> {
    let mut report = LayerReport::default();
    if layers.rescore.is_none() && layers.accept.is_none() {
        return Ok(report);
    }
    let folds = super::held_out_with_progress(clips, labels, groups, cfg, progress)
        .map_err(|e| e.to_string())?;
    if let Some(lc) = &layers.rescore {
        let (layer, choice) = crate::rescore::learn(&folds, clips, labels, lc)?;
        model.rescore = layer;
        report.rescore = choice;
    }
    if let Some(lc) = &layers.accept {
        model.accept = crate::accept::learn_from(&folds, clips, labels, lc)?;
    }
    Ok(report)
}
