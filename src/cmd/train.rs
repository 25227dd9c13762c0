//! `motionwarp train`: BVH clips (+ optional labels CSV) → model file.

use super::args::{FeatureArgs, WarpArgs};
use anyhow::{bail, Context};
use motionwarp::bvh::{self, Selection};
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::train::{self, Priors, TrainConfig};
use std::path::{Path, PathBuf};

/// Arguments of `motionwarp train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files or folders (searched recursively for `*.bvh`); every file is one
    /// primitive motion.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Where to write the model (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// CSV with a header, a `file` column (file name, or path relative to the CSV) and
    /// the label column. Clustering then stays inside each label.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// The label column of `--labels`.
    #[arg(long, default_value = super::args::LABEL_COLUMN)]
    pub label_column: String,
    /// A column of `--labels` grouping the clips by performer or style (e.g. `style`): the
    /// learned layers are learned and judged with each group held out in turn, so that they
    /// hold on performers they never saw. Default: a column named `performer`, `subject`,
    /// `actor`, `person`, `participant`, `player`, `style` or `session`, else a field of the
    /// file names that groups them; with neither, the layers are not learned.
    #[arg(long)]
    pub group_column: Option<String>,
    /// Do not learn the spotting acceptance rule (the model then spots with its gates
    /// alone; learning it takes a few trainings more).
    #[arg(long)]
    pub no_accept_rule: bool,
    /// Do not learn the discriminative layer over the classes' costs (the nearest
    /// prototype then decides; learning it takes the same held-out trainings as the
    /// acceptance rule).
    #[arg(long)]
    pub no_rescore: bool,
    /// D_max: stop merging when the closest groups' average discrepancy exceeds it
    /// (default: automatic, cut before the first merge of two groups of at least two
    /// clips that lie 1.6 times farther apart than they are wide).
    #[arg(long)]
    pub dmax: Option<f32>,
    /// Measure, band and mode.
    #[command(flatten)]
    pub warp: WarpArgs,
    /// Rotation, heading, centring and the channels to load.
    #[command(flatten)]
    pub features: FeatureArgs,
    /// Train on these channels only, comma-separated: `Joint.Channel` names or joint
    /// names (all rotation channels of the joint).
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
    /// Per-joint weight `JOINT=W` (repeatable, default 1): warp-cost factor and
    /// likelihood exponent.
    #[arg(long = "joint-weight", value_parser = parse_weight)]
    pub joint_weights: Vec<(String, f32)>,
    /// Learn the weight of every joint not given with `--joint-weight` from the training
    /// clips (needs `--labels`): models trained with each group held out, and the weights
    /// that put the held-out clips nearest their own class (the paper's w_l).
    #[arg(long)]
    pub learn_joint_weights: bool,
    /// The penalty on Σ (w − 1)² of `--learn-joint-weights`.
    #[arg(long, default_value_t = train::WeightConfig::default().l2)]
    pub joint_weight_l2: f32,
    /// Cluster priors.
    #[arg(long, value_enum, default_value_t = Priors::Uniform)]
    pub priors: Priors,
    /// How candidates are scored: `cost` (nearest prototype: it measured better on
    /// unseen styles) or `likelihood` (the paper's θ).
    #[arg(long, value_enum, default_value_t = TrainConfig::default().scoring)]
    pub scoring: motionwarp::model::Scoring,
    /// Shrinkage λ of each parameter's variance toward the curve's pooled variance (0–1).
    #[arg(long, default_value_t = TrainConfig::default().variance_shrink)]
    pub variance_shrink: f32,
    /// Likelihood scoring: one tied variance for every parameter (`false`: each
    /// parameter's own, from the cluster's members).
    #[arg(long, default_value_t = TrainConfig::default().variance_tied, action = clap::ArgAction::Set)]
    pub variance_tied: bool,
    /// Likelihood scoring: floor each curve's scoring variance at this × the label's
    /// cross-style spread around the cluster's mean (0: off).
    #[arg(long, default_value_t = TrainConfig::default().variance_cross)]
    pub variance_cross: f32,
    /// Cost gate = this × the largest member cost onto the prototype.
    #[arg(long, default_value_t = TrainConfig::default().cost_margin)]
    pub cost_margin: f32,
    /// With labels, the cost gate is at least this × the label's largest cost onto its
    /// other clusters' prototypes (the stand-in for a style never seen).
    #[arg(long, default_value_t = TrainConfig::default().cross_margin)]
    pub cross_margin: f32,
    /// Energy gate: the accepted range of a candidate's path length over its prototype's
    /// is the range seen in training ÷ and × this (≥ 1).
    #[arg(long, default_value_t = TrainConfig::default().energy_margin)]
    pub energy_margin: f32,
    /// Directness gate = this × the most direct training clip of the cluster (≥ 1).
    #[arg(long, default_value_t = TrainConfig::default().directness_margin)]
    pub directness_margin: f32,
    /// Allowed mean squared z-score = this × the worst leave-one-out member + slack.
    #[arg(long, default_value_t = TrainConfig::default().score_margin)]
    pub score_margin: f32,
    /// Absolute variance floor (feature units squared).
    #[arg(long, default_value_t = TrainConfig::default().variance_floor)]
    pub variance_floor: f32,
    /// Worker threads for the discrepancy matrix (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also draw each group's clustering as a dendrogram with its D_max cut (SVG).
    #[arg(long, value_name = "SVG")]
    pub dendrogram: Option<PathBuf>,
    /// Clips at another rate than the first clip's.
    #[command(flatten)]
    pub resample: super::rate::ResampleArgs,
    /// What 1.0 of the clips' position channels means (BVH has no unit header), recorded in
    /// the model so `serve --position-unit` can scale a bridge's positions to it.
    #[arg(long, value_name = "UNIT", default_value = "cm")]
    pub position_unit: motionwarp::units::PositionUnit,
}

fn parse_weight(s: &str) -> Result<(String, f32), String> {
    let (j, w) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected JOINT=WEIGHT"))?;
    let w: f32 = w
        .parse()
        .map_err(|_| format!("`{s}`: weight `{w}` is not a number"))?;
    if !(w.is_finite() && w >= 0.0) {
        return Err(format!("`{s}`: weight must be ≥ 0"));
    }
    Ok((j.to_string(), w))
}

/// Every `*.bvh` under `paths` (files are taken as given), sorted per folder.
pub(crate) fn collect_bvh(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("{}: cannot read folder", dir.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}: cannot read folder", dir.display()))?;
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let before = out.len();
            walk(p, &mut out)?;
            if out.len() == before {
                eprintln!("motionwarp: warning: {}: no .bvh files", p.display());
            }
        } else if p.exists() {
            out.push(p.clone());
        } else {
            bail!("{}: no such file or folder", p.display());
        }
    }
    Ok(out)
}

/// The BVH selection that yields `channels` (rotations, plus one joint's positions
/// when the channels include positions).
pub(crate) fn selection_for(channels: &[String]) -> Selection {
    match channels.iter().find(|c| c.ends_with("position")) {
        Some(c) => Selection::rotations().with_position_of(Motion::joint_of(c)),
        None => Selection::rotations(),
    }
}

/// Picks the channels named by `--channels` from the first clip.
fn resolve_channels(wanted: &[String], first: &Motion) -> anyhow::Result<Vec<String>> {
    let mut out = Vec::new();
    for w in wanted {
        let before = out.len();
        for n in &first.names {
            let hit = if w.contains('.') {
                n == w
            } else {
                Motion::joint_of(n) == w && !n.ends_with("position")
            };
            if hit && !out.contains(n) {
                out.push(n.clone());
            }
        }
        if out.len() == before {
            bail!(
                "--channels: `{w}` matches no channel of {} (channels look like `{}`)",
                first.source,
                first.names.first().map_or("", |s| s.as_str())
            );
        }
    }
    // Keep file order so a joint's channels stay together (per-joint warping).
    out.sort_by_key(|n| first.index_of(n));
    Ok(out)
}

/// A UTC timestamp, RFC 3339, without a date crate: now, or `SOURCE_DATE_EPOCH` when
/// set (reproducible builds convention), so a retrained shipped model is byte-identical.
pub(crate) fn utc_now() -> String {
    let secs = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.trim().parse::<i64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()) as i64
        });
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Trains and writes the model, printing a summary of the dendrogram.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("setting up worker threads")?;
    }
    let started = std::time::Instant::now();
    let files = collect_bvh(&args.paths)?;
    if files.is_empty() {
        bail!("no BVH files to train on");
    }
    let sel = args.features.selection();
    let loaded = bvh::load_all(&files, &sel);
    let mut clips = Vec::with_capacity(files.len());
    let mut bad = 0;
    for r in loaded {
        match r {
            Ok(m) => clips.push(m),
            Err(e) => {
                eprintln!("motionwarp: error: {e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        bail!(
            "{bad} of {} files could not be read; fix or leave them out",
            files.len()
        );
    }
    let rate = clips[0].frame_time;
    args.resample
        .apply(&mut clips, rate, "the first clip's rate");
    let mut groups: Vec<String> = Vec::new();
    let group_column = match (&args.labels, &args.group_column) {
        (Some(csv), None) => {
            let cols = super::labels::columns(csv)?;
            train::groups::group_column(&cols, &args.label_column).map(str::to_string)
        }
        (_, g) => g.clone(),
    };
    let labels = match &args.labels {
        Some(csv) => {
            let l = super::labels::Labels::read(csv, &args.label_column, group_column.as_deref())?;
            l.check_rows(&files)?;
            let mut out = Vec::with_capacity(files.len());
            for f in &files {
                let (label, group) = l.get(f)?;
                out.push(label);
                groups.extend(group);
            }
            Some(out)
        }
        None => None,
    };

    let mut cfg = TrainConfig {
        warp: args.warp.config(),
        features: args.features.config(),
        joint_weights: args.joint_weights.iter().cloned().collect(),
        dmax: args.dmax,
        priors: args.priors,
        scoring: args.scoring,
        variance_floor: args.variance_floor,
        variance_shrink: args.variance_shrink,
        variance_tied: args.variance_tied,
        variance_cross: args.variance_cross,
        cost_margin: args.cost_margin,
        cross_margin: args.cross_margin,
        energy_margin: args.energy_margin,
        directness_margin: args.directness_margin,
        score_margin: args.score_margin,
        ..TrainConfig::default()
    };
    if !args.channels.is_empty() {
        let mut ch = resolve_channels(&args.channels, &clips[0])?;
        // The root position the selection loaded comes along with the named channels.
        for n in &clips[0].names {
            if n.ends_with("position") && !ch.contains(n) {
                ch.push(n.clone());
            }
        }
        ch.sort_by_key(|n| clips[0].index_of(n));
        cfg.channels = Some(ch);
    }

    let delta = super::progress::Stage::many("train: δ matrix", "pairs");
    let progress = |done: usize, total: usize| delta.update(done, total);
    // Each clip's group for the held-out trainings.
    let groups = match &labels {
        Some(l) if !args.no_rescore || !args.no_accept_rule || args.learn_joint_weights => {
            let (groups, how) = grouping(&files, l, groups, group_column.as_deref());
            eprintln!("motionwarp: {how}");
            groups
        }
        _ => Vec::new(),
    };
    let layers_learned = !groups.is_empty();
    if labels.is_some() && !layers_learned && args.learn_joint_weights {
        bail!("--learn-joint-weights needs the clips' groups: pass --group-column");
    }
    let learned = match &labels {
        Some(l) if args.learn_joint_weights => {
            let t = std::time::Instant::now();
            let wc = train::WeightConfig {
                l2: args.joint_weight_l2,
                ..Default::default()
            };
            let lw = train::joint_weights::learn(&clips, l, &groups, &cfg, &wc)
                .map_err(anyhow::Error::msg)?;
            println!(
                "joint weights: learned from {} held-out clips ({} nearest their class, {} with uniform weights) in {:.1} s: {}",
                lw.examples,
                lw.nearest_after,
                lw.nearest_before,
                t.elapsed().as_secs_f64(),
                lw.joints
                    .iter()
                    .filter(|(_, &w)| w != 1.0)
                    .map(|(j, w)| format!("{j}={w}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
            cfg.joint_weights = lw.all();
            Some(lw)
        }
        None if args.learn_joint_weights => bail!("--learn-joint-weights needs --labels"),
        _ => None,
    };
    let (mut model, _, trees) = train::fit_with_trees(
        &clips,
        labels.as_deref(),
        &cfg,
        &train::FitOptions::default(),
        &progress,
    )?;
    delta.finish();
    model.learned_weights = learned;
    if let Some(labels) = &labels {
        let t = std::time::Instant::now();
        let layers = train::Layers {
            rescore: (layers_learned && !args.no_rescore).then(Default::default),
            accept: (layers_learned && !args.no_accept_rule).then(Default::default),
        };
        let stage = super::progress::Stage::new("train: held-out models", "");
        let report = train::fit_layers_with_progress(
            &mut model,
            &clips,
            labels,
            &groups,
            &cfg,
            &layers,
            &|done, total| stage.update(done, total),
        )
        .map_err(anyhow::Error::msg)?;
        stage.finish();
        // Whether each layer was asked for: `eval` learns it again in its folds when it was,
        // even where the whole set's judgement left it out.
        model.training.settings["layers"] = serde_json::json!({
            "rescore": layers.rescore.is_some(),
            "accept": layers.accept.is_some(),
        });
        if let Some(choice) = &report.rescore {
            println!("{}", describe_choice(choice, model.rescore.as_ref()));
        }
        if layers.accept.is_some() {
            match &model.accept {
                Some(r) => println!(
                    "spotting acceptance rule: learned from {} candidates ({} whole gestures), stillness threshold × {} (inner-fold F1 {:.3})",
                    r.positives + r.negatives,
                    r.positives,
                    r.rest_scale,
                    r.f1
                ),
                None => println!("spotting acceptance rule: nothing to learn from (no rule)"),
            }
        }
        if layers.rescore.is_some() || layers.accept.is_some() {
            println!("learned layers in {:.1} s", t.elapsed().as_secs_f64());
        }
    }
    // What `generate` needs: the hierarchy, tempo range, deviations' time scale, ranges.
    model.skeleton = Some(super::generate::skeleton_spec(&files)?);
    model.position_unit = Some(args.position_unit);
    motionwarp::generate::describe(&mut model, &clips).map_err(anyhow::Error::msg)?;
    model.training.created = utc_now();
    model.training.files = files.iter().map(|f| f.display().to_string()).collect();
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    model
        .save(&args.out)
        .with_context(|| "writing the model".to_string())?;
    print_summary(&model);
    if let Some(svg) = &args.dendrogram {
        let names = stems(&files);
        crate::plot::dendrogram::draw(&trees, &names, svg)?;
        println!("wrote {}", svg.display());
    }
    println!(
        "wrote {} ({} clusters from {} clips, {}, band {}, {}, features {}) in {:.1} s",
        args.out.display(),
        model.clusters.len(),
        model.training.clips,
        model.warp.measure,
        model.warp.band,
        model.warp.mode,
        model.features.rotation,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// One block per clustered group: clusters and their sizes, `D_max` and how it was
/// chosen, and the tail of the merge curve around the cut.
pub(crate) fn print_summary(model: &Model) {
    let mut k = 0;
    for g in &model.training.dmax {
        let name = g.label.as_deref().unwrap_or("(all clips)");
        let sizes: Vec<String> = model.clusters[k..k + g.clusters]
            .iter()
            .map(|c| c.members.to_string())
            .collect();
        let applied = g.clips - g.clusters;
        let d = &g.merge_distances;
        let from = applied.saturating_sub(3);
        let to = (applied + 3).min(d.len());
        let tail: Vec<String> = (from..to)
            .map(|i| {
                let mark = if i == applied { "| " } else { "" };
                format!("{mark}{:.4}", d[i])
            })
            .collect();
        println!(
            "{name}: {} clips → {} cluster{} (sizes {}), D_max {:.4} ({}); merges …{}{}",
            g.clips,
            g.clusters,
            if g.clusters == 1 { "" } else { "s" },
            sizes.join(" "),
            g.dmax,
            if g.auto { "auto" } else { "given" },
            tail.join(" "),
            if to == d.len() { "" } else { " …" },
        );
        k += g.clusters;
    }
}

/// The files' names without folder or extension.
fn stems(files: &[PathBuf]) -> Vec<String> {
    files
        .iter()
        .map(|f| {
            f.file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .collect()
}

/// Each clip's group for the held-out trainings, and a line saying where it came from:
/// the named (or found) column of the labels CSV, else a field of the file names, else
/// none (the learned layers are then left out).
fn grouping(
    files: &[PathBuf],
    labels: &[String],
    from_column: Vec<String>,
    column: Option<&str>,
) -> (Vec<String>, String) {
    let count = |g: &[String]| {
        let mut d: Vec<&String> = g.iter().collect();
        d.sort();
        d.dedup();
        d.len()
    };
    if let Some(c) = column.filter(|_| from_column.len() == files.len()) {
        let n = count(&from_column);
        if n >= 2 {
            return (
                from_column,
                format!("learned layers: judged with each of the {n} groups of column `{c}` held out in turn"),
            );
        }
    }
    let stems = stems(files);
    if let Some(g) = train::groups::from_file_names(&stems, labels) {
        let n = count(&g.groups);
        return (
            g.groups,
            format!(
                "learned layers: judged with each of the {n} groups of field {} of the file names (split at `{}`, e.g. `{}`) held out in turn; pass --group-column to choose another grouping",
                g.field + 1,
                g.separator,
                stems[0]
            ),
        );
    }
    (
        Vec::new(),
        "learned layers: not learned. No column of the labels names a performer or style and the file names hold no such field, so they could only be checked on takes of the performers they learn from; the nearest prototype decides. Pass --group-column COLUMN to learn them".to_string(),
    )
}

/// One line on the discriminative layer: which candidate was chosen, or why none was.
fn describe_choice(
    choice: &motionwarp::rescore::Choice,
    layer: Option<&motionwarp::rescore::Rescorer>,
) -> String {
    let total = |v: &[usize]| v.iter().sum::<usize>();
    let n = total(&choice.examples).max(1) as f64;
    let near = total(&choice.nearest) as f64 / n;
    let tried: Vec<String> = choice
        .trials
        .iter()
        .map(|t| {
            format!(
                "{:?} l2 {}: {:.3}",
                t.config.form,
                t.config.l2,
                total(&t.right) as f64 / n
            )
        })
        .collect();
    let judged = if tried.is_empty() {
        String::new()
    } else {
        format!(
            "; on held-out groups the nearest prototype is right for {near:.3} of {} clips, {}",
            n as usize,
            tried.join(", ")
        )
    };
    match (choice.chosen, layer) {
        (Some(c), Some(r)) => format!(
            "discriminative layer: {}{} classes{}{judged}",
            // Unjudged, there are no trials to name the form by.
            choice
                .trials
                .get(c)
                .map_or(String::new(), |t| format!("{:?}, ", t.config.form)),
            r.classes.len(),
            if r.cues.is_empty() { "" } else { " and the step rate" },
        ),
        _ => format!(
            "discriminative layer: none, the nearest prototype decides (no candidate beat it on the held-out groups without losing to it on one){judged}"
        ),
    }
}
