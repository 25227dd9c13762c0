//! `motionwarp classify`: label BVH clips with a model file.

use super::train::{collect_bvh, selection_for};
use anyhow::bail;
use motionwarp::bvh;
use motionwarp::classify::{Classifier, NO_CLUSTER};
use motionwarp::model::Model;
use std::path::PathBuf;

/// Arguments of `motionwarp classify`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// BVH files (or folders, searched recursively), one primitive motion each.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// One JSON object per line and file: `{"file","label","cluster","score","rejected"}`.
    #[arg(long)]
    pub json: bool,
    /// Never reject: always answer the best cluster (the paper's closed-set rule).
    #[arg(long)]
    pub closed_set: bool,
    /// Clips at another rate than the model's.
    #[command(flatten)]
    pub resample: super::rate::ResampleArgs,
    /// Clips whose positions are in another unit than the model's.
    #[command(flatten)]
    pub units: super::rate::UnitArgs,
}

/// Classifies every file; a bad file is reported and skipped, and the exit status is
/// non-zero at the end.
pub fn run(args: Args) -> anyhow::Result<()> {
    let model = Model::load(&args.model)?;
    let scale = args.units.scale(&model)?;
    let mut clf = Classifier::new(&model);
    clf.set_open_set(!args.closed_set);
    let files = collect_bvh(&args.files)?;
    let sel = selection_for(&model.channels);
    let mut bad = 0;
    for f in &files {
        // Every error names the file already (the BVH reader's and the classifier's).
        let result = bvh::load(f, &sel)
            .map_err(anyhow::Error::from)
            .map(|m| {
                args.resample
                    .apply_one(m, model.frame_time, "the model's rate")
            })
            .map(|m| super::rate::to_channels(m, &model.channels))
            .map(|m| super::rate::UnitArgs::apply(m, scale))
            .and_then(|m| clf.classify_motion(&m).map_err(anyhow::Error::from));
        let d = match result {
            Ok(d) => d,
            Err(e) => {
                // Everything already printed stays valid; keep going.
                eprintln!("motionwarp: error: {e:#}");
                bad += 1;
                continue;
            }
        };
        let cluster = (d.cluster != NO_CLUSTER).then_some(d.cluster);
        let score = d.score.is_finite().then_some(d.score);
        if args.json {
            println!(
                "{}",
                serde_json::json!({
                    "file": f.display().to_string(),
                    "label": d.label,
                    "cluster": cluster,
                    "score": score,
                    "rejected": d.rejected,
                })
            );
        } else {
            let what = match (&d.label, cluster) {
                (Some(l), _) => l.clone(),
                (None, Some(c)) => format!(
                    "REJECTED (nearest: {}, below its threshold)",
                    model.clusters[c].label
                ),
                (None, None) => "REJECTED (no model within its cost gate)".to_string(),
            };
            println!(
                "{}\t{what}\tcluster {}\tscore {}",
                f.display(),
                cluster.map_or("-".to_string(), |c| c.to_string()),
                score.map_or("-".to_string(), |s| format!("{s:.3}"))
            );
        }
    }
    if bad > 0 {
        bail!("{bad} of {} files could not be classified", files.len());
    }
    Ok(())
}
