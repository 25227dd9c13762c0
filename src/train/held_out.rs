//! Models trained with one group of the training clips held out, and that group's clips:
//! what the learned parts of a model (the rescoring layer, the acceptance rule) learn
//! from, because a model's own members look far nearer to it than anything new does.

use super::{fit, TrainConfig, TrainError};
use crate::model::Model;
use crate::motion::Motion;

/// Groups clips are dealt into, by index, when they come with fewer than two groups.
pub const FALLBACK_GROUPS: usize = 5;

/// One inner fold: a model trained without `group`, and that group's clips.
#[derive(Clone, Debug)]
pub struct HeldOut {
    /// The group held out.
    pub group: String,
    /// The model trained on every other group.
    pub model: Model,
    /// Indices of the held-out group's clips.
    pub test: Vec<usize>,
}

/// One [`HeldOut`] per group of `groups` (one entry per clip, for example the performer
/// style). With fewer than two distinct groups the clips are dealt into
/// [`FALLBACK_GROUPS`] groups by index. Groups whose removal leaves nothing to train on
/// are skipped. Models are trained in parallel.
pub fn held_out(
    clips: &[Motion],
    labels: &[String],
    groups: &[String],
    cfg: &TrainConfig,
) -> Result<Vec<HeldOut>, TrainError> {
    held_out_with_progress(clips, labels, groups, cfg, &|_, _| {})
}

/// [`held_out`], calling `progress(done, total)` (from worker threads) once before the first
/// training, `(0, total)`, and once as each held-out group's model is trained (or skipped),
/// `total` being the number of groups. Progress changes nothing in the models.
pub fn held_out_with_progress(
    clips: &[Motion],
    labels: &[String],
    groups: &[String],
    cfg: &TrainConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<HeldOut>, TrainError> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let mut names: Vec<&String> = groups.iter().collect();
    names.sort();
    names.dedup();
    let dealt: Vec<String>;
    let groups: &[String] = if names.len() >= 2 && groups.len() == clips.len() {
        groups
    } else {
        dealt = (0..clips.len())
            .map(|i| format!("part {}", i % FALLBACK_GROUPS))
            .collect();
        &dealt
    };
    let mut names: Vec<&String> = groups.iter().collect();
    names.sort();
    names.dedup();
    let total = names.len();
    let done = AtomicUsize::new(0);
    progress(0, total);
    let tick = || progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
    let folds: Vec<Option<HeldOut>> = names
        .par_iter()
        .map(|&g| -> Result<Option<HeldOut>, TrainError> {
            let (train, test): (Vec<usize>, Vec<usize>) =
                (0..clips.len()).partition(|&i| &groups[i] != g);
            if train.is_empty() {
                tick();
                return Ok(None);
            }
            let c: Vec<Motion> = train.iter().map(|&i| clips[i].clone()).collect();
            let l: Vec<String> = train.iter().map(|&i| labels[i].clone()).collect();
            let model = fit(&c, Some(&l), cfg, &|_, _| {})?;
            tick();
            Ok(Some(HeldOut {
                group: g.clone(),
                model,
                test,
            }))
        })
        .collect::<Result<_, _>>()?;
    Ok(folds.into_iter().flatten().collect())
}
