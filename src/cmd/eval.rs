//! `motionwarp eval`: accuracy, per-class precision and recall and the confusion
//! matrix of labelled clips, optionally leave-one-group-out, for a model or for the
//! 1-nearest-neighbour DTW baseline (`--knn`).

use super::args::{FeatureArgs, WarpArgs};
use anyhow::{bail, Context, Result};
use motionwarp::bvh;
use motionwarp::classify::Classifier;
use motionwarp::eval::{self, Confusion, CostNorm, HoldOutReport, Weights};
use motionwarp::features::{self, FeatureMap};
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::train::{self, TrainConfig};
use motionwarp::warp::{Sequence, Warper};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `motionwarp eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files or folders (searched recursively); each file is one labelled clip.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Labels CSV with a header and a `file` column (a name or a path relative to the CSV).
    #[arg(long)]
    pub labels: PathBuf,
    /// The CSV column holding the class (`content` in the Bandai data).
    #[arg(long, default_value = super::args::LABEL_COLUMN)]
    pub label_column: String,
    /// Leave-one-group-out on this CSV column (for example `style`): each value is
    /// held out once, the rest is the training set.
    #[arg(long)]
    pub hold_out_column: Option<String>,
    /// Model file to evaluate (its configuration is reused when folds are retrained).
    #[arg(long, conflicts_with = "knn", required_unless_present = "knn")]
    pub model: Option<PathBuf>,
    /// 1-nearest-neighbour baseline: each clip gets the label of the training clip it
    /// warps onto most cheaply (leave-one-out without `--hold-out-column`).
    #[arg(long)]
    pub knn: bool,
    /// Keep every N-th frame (after the feature map) to make the study affordable.
    #[arg(long, default_value_t = 1)]
    pub downsample: usize,
    /// Write the (pooled) confusion matrix as SVG to this file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// With `--model` and `--hold-out-column`: override a training setting of the
    /// model for the per-fold retraining, `KEY=VALUE` with VALUE in JSON (repeatable;
    /// for example `dmax=1e9`, `variance_floor_rel=1`, `warp={"measure":"dtw",...}`).
    #[arg(long, value_name = "KEY=VALUE")]
    pub train_set: Vec<String>,
    /// Print one JSON summary line instead of the text report.
    #[arg(long)]
    pub json: bool,
    /// Clips at another rate than the model's (or the first clip's).
    #[command(flatten)]
    pub resample: super::rate::ResampleArgs,
    /// With `--model`: clips whose positions are in another unit than the model's.
    #[command(flatten)]
    pub units: super::rate::UnitArgs,
    /// Spotting on composed streams (`--stream` and its options).
    #[command(flatten)]
    pub streams: super::eval_stream::StreamArgs,
    // Last: the heading they set would otherwise carry over to the flags after them.
    /// The warp of `--knn` (the band counts frames after `--downsample`); a model brings
    /// its own.
    #[command(flatten, next_help_heading = KNN_HEADING)]
    pub warp: WarpArgs,
    /// The feature map of `--knn`; a model brings its own.
    #[command(flatten, next_help_heading = KNN_HEADING)]
    pub features: FeatureArgs,
    /// Keep joints whose channels never move (by default they are dropped: they cost
    /// time and carry nothing).
    #[arg(long, help_heading = KNN_HEADING)]
    pub keep_constant: bool,
    /// Distance used by `--knn`: the raw warp cost or the cost per frame.
    #[arg(long, value_enum, default_value = "none", help_heading = KNN_HEADING)]
    pub norm: CostNorm,
    /// Per-curve weights for `--knn`: `none`, `std` (1 / the curve's standard deviation
    /// over all clips, i.e. z-normalisation, floored by `--std-floor`) or `joint-std`
    /// (one such weight per joint, from the RMS deviation of its curves).
    #[arg(long, value_enum, default_value = "none", help_heading = KNN_HEADING)]
    pub weights: Weights,
    /// Floor of the deviation in `--weights`, as a fraction of the median curve
    /// deviation (0: plain z-normalisation, which blows up near-constant curves).
    #[arg(long, default_value_t = 0.0, help_heading = KNN_HEADING)]
    pub std_floor: f32,
    /// The flags of [`KNN_ONLY`] the command line gave (filled in by `cmd::note_given`).
    #[arg(skip)]
    pub given_knn_only: Vec<&'static str>,
}

/// The `--help` heading of the settings only `--knn` reads.
const KNN_HEADING: &str = "With --knn (a model brings its own)";

/// The settings only `--knn` reads (argument id, flag): with `--model` they would be
/// ignored while `--help` shows their defaults, so `eval` refuses them.
pub const KNN_ONLY: [(&str, &str); 12] = [
    ("measure", "--measure"),
    ("band", "--band"),
    ("mode", "--mode"),
    ("rotation", "--rotation"),
    ("heading", "--heading"),
    ("center", "--center"),
    ("root_position", "--root-position"),
    ("joints", "--joints"),
    ("keep_constant", "--keep-constant"),
    ("norm", "--norm"),
    ("weights", "--weights"),
    ("std_floor", "--std-floor"),
];

/// Labelled clips loaded from BVH files and a labels CSV.
struct Dataset {
    motions: Vec<Motion>,
    labels: Vec<String>,
    groups: Option<Vec<String>>,
}

fn load_dataset(args: &Args, sel: &bvh::Selection) -> Result<Dataset> {
    let labels = super::labels::Labels::read(
        &args.labels,
        &args.label_column,
        args.hold_out_column.as_deref(),
    )?;
    let files = bvh::find_files(&args.paths)?;
    if files.is_empty() {
        bail!("no .bvh files found in the given paths");
    }
    labels.check_rows(&files)?;
    let loaded: Vec<(Motion, String, Option<String>)> = files
        .iter()
        .zip(bvh::load_all(&files, sel))
        .map(|(f, m)| -> Result<_> {
            let (label, group) = labels.get(f)?;
            Ok((m?, label, group))
        })
        .collect::<Result<_>>()?;
    let names = &loaded[0].0.names;
    if let Some((m, _, _)) = loaded.iter().find(|(m, _, _)| &m.names != names) {
        bail!(
            "{} has other channels than {} ({} vs {} curves): every clip needs one skeleton",
            m.source,
            loaded[0].0.source,
            m.curves(),
            names.len()
        );
    }
    let mut d = Dataset {
        motions: Vec::new(),
        labels: Vec::new(),
        groups: args.hold_out_column.as_ref().map(|_| Vec::new()),
    };
    for (m, l, g) in loaded {
        d.motions.push(m);
        d.labels.push(l);
        if let (Some(gs), Some(g)) = (d.groups.as_mut(), g) {
            gs.push(g);
        }
    }
    Ok(d)
}

/// Keeps every `k`-th frame.
fn downsample(m: &Motion, k: usize) -> Motion {
    if k <= 1 {
        return m.clone();
    }
    let mut v = Vec::with_capacity(m.values.len() / k + m.curves());
    for t in (0..m.frames()).step_by(k) {
        v.extend_from_slice(m.frame(t));
    }
    Motion::new(
        m.names.clone(),
        m.frame_time * k as f32,
        m.source.clone(),
        v,
    )
}

pub fn run(args: Args) -> Result<()> {
    if !args.knn && !args.given_knn_only.is_empty() {
        bail!(
            "{} only with --knn: a model brings its own warp and features (retrained folds \
             use the model's settings; change one with --train-set KEY=VALUE)",
            args.given_knn_only.join(", ")
        );
    }
    if args.model.is_none() || args.streams.stream {
        anyhow::ensure!(
            args.units.position_scale.is_none() && args.units.position_unit.is_none(),
            "--position-scale and --position-unit need --model and clips (not --stream): without a model there is no unit to scale to"
        );
    }
    if args.streams.stream {
        return super::eval_stream::run(&args, &args.streams, &args.train_set);
    }
    if let Some(model) = &args.model {
        return run_model(&args, model);
    }
    let start = Instant::now();
    let sel = args.features.selection();
    let mut data = load_dataset(&args, &sel)?;
    let rate = data.motions[0].frame_time;
    args.resample
        .apply(&mut data.motions, rate, "the first clip's rate");
    let wcfg = args.warp.config();
    let mut fcfg = args.features.config();
    if !args.keep_constant {
        fcfg.exclude_joints = features::constant_joints(&data.motions, 1e-4);
    }
    let fmap = FeatureMap::new(&fcfg, &data.motions[0].names)
        .with_context(|| format!("building the feature map for {}", data.motions[0].source))?;
    let seqs: Vec<Sequence> = data
        .motions
        .iter()
        .map(|m| Sequence::from_motion(&downsample(&fmap.apply(m), args.downsample)))
        .collect();
    let names = fmap.names().to_vec();
    let weights = eval::spread_weights(&seqs, &names, args.weights, args.std_floor);
    let layout = motionwarp::warp::Layout::new(&names, wcfg.mode, weights.as_deref());
    let make = || Warper::new(wcfg, layout.clone());
    let loaded = start.elapsed().as_secs_f64();

    let report: HoldOutReport = match &data.groups {
        Some(groups) => {
            let pred =
                eval::nearest_neighbour_by_group(&seqs, &data.labels, groups, args.norm, make);
            eval::leave_one_group_out::<_, _, _, anyhow::Error>(&data.labels, groups, |f| {
                Ok(f.test.iter().map(|&i| pred[i].clone()).collect())
            })?
        }
        None => {
            // Leave-one-out: every clip is its own group.
            let ids: Vec<String> = (0..seqs.len()).map(|i| i.to_string()).collect();
            let pred = eval::nearest_neighbour_by_group(&seqs, &data.labels, &ids, args.norm, make);
            let pooled = Confusion::from_pairs(&data.labels, &pred);
            HoldOutReport {
                folds: vec![eval::FoldResult {
                    group: "leave-one-out".into(),
                    confusion: pooled.clone(),
                }],
                pooled,
            }
        }
    };
    let secs = start.elapsed().as_secs_f64();
    if let Some(p) = &args.plot {
        plot_confusion(&report.pooled, p)?;
    }
    if args.json {
        let folds: serde_json::Map<String, serde_json::Value> = report
            .folds
            .iter()
            .map(|f| (f.group.clone(), serde_json::json!(f.confusion.accuracy())))
            .collect();
        let line = serde_json::json!({
            "method": "knn",
            "measure": wcfg.measure.name(),
            "band": wcfg.band,
            "mode": wcfg.mode.name(),
            "rotation": fcfg.rotation.name(),
            "heading": format!("{:?}", fcfg.heading),
            "root_position": args.features.positions(),
            "keep_constant": args.keep_constant,
            "norm": format!("{:?}", args.norm),
            "downsample": args.downsample,
            "weights": format!("{:?}", args.weights),
            "std_floor": args.std_floor,
            "curves": names.len(),
            "clips": seqs.len(),
            "accuracy": report.pooled.accuracy(),
            "mean_fold_accuracy": report.mean_accuracy(),
            "folds": folds,
            "seconds": secs,
            "load_seconds": loaded,
        });
        println!("{line}");
    } else {
        println!(
            "1-NN ({} band {} {}, {} features: {} curves, downsample {}), {} clips, {:.1} s",
            wcfg.measure,
            wcfg.band,
            wcfg.mode,
            fcfg.rotation,
            names.len(),
            args.downsample,
            seqs.len(),
            secs
        );
        if data.groups.is_some() {
            for f in &report.folds {
                println!(
                    "held out {:<12} accuracy {:.4} ({} of {})",
                    f.group,
                    f.confusion.accuracy(),
                    f.confusion.correct(),
                    f.confusion.total()
                );
            }
            println!("mean over folds   accuracy {:.4}", report.mean_accuracy());
        }
        print!("{}", report.pooled.to_text());
    }
    Ok(())
}

/// The training settings a model was made with, to retrain it on each fold.
pub(super) fn train_config(model: &Model, overrides: &[String]) -> Result<TrainConfig> {
    let mut cfg: TrainConfig =
        serde_json::from_value(model.training.settings.clone()).unwrap_or_default();
    cfg.warp = model.warp;
    // The scoring is the model's, not a setting: without this a likelihood model's folds
    // were retrained (and scored) by cost.
    cfg.scoring = model.scoring;
    cfg.features = model.features.clone();
    cfg.channels = Some(model.channels.clone());
    cfg.dmax = match model.training.dmax.first() {
        Some(d) if model.training.dmax.iter().all(|d| !d.auto) => Some(d.dmax),
        _ => None,
    };
    if overrides.is_empty() {
        return Ok(cfg);
    }
    let mut v = serde_json::to_value(&cfg)?;
    for o in overrides {
        let (key, value) = o
            .split_once('=')
            .with_context(|| format!("--train-set `{o}`: expected KEY=VALUE"))?;
        let obj = v.as_object_mut().expect("a struct serialises to an object");
        if !obj.contains_key(key) {
            bail!(
                "--train-set `{o}`: no training setting `{key}` (settings: {})",
                obj.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        }
        let parsed = serde_json::from_str(value).unwrap_or(serde_json::Value::String(value.into()));
        obj.insert(key.to_string(), parsed);
    }
    serde_json::from_value(v).context("--train-set: a value has the wrong type")
}

/// One decision per clip, `None` = rejected.
type Decisions = Vec<Option<String>>;

/// Decisions (open set, closed set) of `classifier` on `motions`.
fn decide_all(classifier: &mut Classifier, motions: &[&Motion]) -> Result<(Decisions, Decisions)> {
    let (mut open, mut closed) = (Vec::new(), Vec::new());
    for m in motions {
        classifier.set_open_set(true);
        open.push(classifier.classify_motion(m)?.label);
        classifier.set_open_set(false);
        closed.push(classifier.classify_motion(m)?.label);
    }
    classifier.set_open_set(true);
    Ok((open, closed))
}

/// The label of the prototype each motion warps onto most cheaply (cost per frame,
/// no Gaussians, no gates): a diagnostic that separates what the prototypes know from
/// what the per-parameter Gaussians add.
fn nearest_prototype(model: &Model, motions: &[&Motion]) -> Result<Decisions> {
    let map = FeatureMap::new(&model.features, &model.channels)?;
    let curves = model.feature_names.len();
    let protos: Vec<Sequence> = model
        .clusters
        .iter()
        .map(|c| Sequence::from_values(&c.prototype, curves))
        .collect();
    let refs: Vec<&Sequence> = protos.iter().collect();
    let layout =
        motionwarp::warp::Layout::new(&model.feature_names, model.warp.mode, Some(&model.weights));
    let mut w = Warper::new(model.warp, layout);
    let mut out = Vec::new();
    for m in motions {
        let idx: Vec<usize> = model
            .channels
            .iter()
            .map(|c| {
                m.index_of(c)
                    .with_context(|| format!("{}: no channel {c}", m.source))
            })
            .collect::<Result<_>>()?;
        let raw: Vec<f32> = (0..m.frames())
            .flat_map(|t| idx.iter().map(move |&k| m.values[t * m.curves() + k]))
            .collect();
        let mut feat = Vec::new();
        map.apply_frames(&raw, m.frames(), &mut feat);
        let q = Sequence::from_values(&feat, curves);
        out.push(
            eval::nearest_neighbour(&mut w, CostNorm::Length, &refs, &q)
                .map(|(k, _)| model.clusters[k].label.clone()),
        );
    }
    Ok(out)
}

/// The two probes of what a classifier should refuse, built from a clip: its first frame
/// held for the clip's length (a performer who stands still), and its first half followed
/// by its middle frame held (a gesture broken off halfway).
fn probes(m: &Motion) -> [Motion; 2] {
    let (n, c) = (m.frames(), m.curves());
    let hold = |prefix: usize, frame: usize, tag: &str| {
        let mut v = Vec::with_capacity(n * c);
        v.extend_from_slice(&m.values[..prefix * c]);
        for _ in prefix..n {
            v.extend_from_slice(m.frame(frame));
        }
        Motion::new(
            m.names.clone(),
            m.frame_time,
            format!("{} ({tag})", m.source),
            v,
        )
    };
    [hold(0, 0, "held pose"), hold(n / 2, n / 2, "half clip")]
}

/// How many of each probe ([`probes`]) of `motions` the classifier rejects.
fn probes_rejected(classifier: &mut Classifier, motions: &[&Motion]) -> Result<[usize; 2]> {
    let mut out = [0; 2];
    for m in motions {
        for (k, p) in probes(m).iter().enumerate() {
            out[k] += usize::from(classifier.classify_motion(p)?.rejected);
        }
    }
    Ok(out)
}

/// `--model`: classify with the model, or retrain it per held-out group with its own
/// settings (`--hold-out-column`). Reports the open-set classifier (rejections count
/// as errors) and the closed-set argmax next to it.
/// The BVH selection that loads a clip with the channels `model` was trained on.
pub(super) fn selection_of(model: &Model) -> bvh::Selection {
    match model
        .channels
        .iter()
        .find(|c| c.to_ascii_lowercase().ends_with("position"))
    {
        Some(c) => bvh::Selection::rotations().with_position_of(Motion::joint_of(c)),
        None => bvh::Selection::rotations(),
    }
}

/// Whether `model` was trained with its learned layer `name` (`rescore`, `accept`) asked for:
/// it has one, or its training settings say so (a judged layer may have been left out).
pub(super) fn layer_asked(model: &Model, name: &str) -> bool {
    let present = match name {
        "rescore" => model.rescore.is_some(),
        _ => model.accept.is_some(),
    };
    present || model.training.settings["layers"][name].as_bool() == Some(true)
}

fn run_model(args: &Args, path: &Path) -> Result<()> {
    let start = Instant::now();
    let model = Model::load(path)?;
    let scale = args.units.scale(&model)?;
    let sel = selection_of(&model);
    let mut data = load_dataset(args, &sel)?;
    args.resample
        .apply(&mut data.motions, model.frame_time, "the model's rate");
    data.motions = std::mem::take(&mut data.motions)
        .into_iter()
        .map(|m| super::rate::to_channels(m, &model.channels))
        .map(|m| super::rate::UnitArgs::apply(m, scale))
        .collect();
    if args.downsample > 1 {
        data.motions = data
            .motions
            .iter()
            .map(|m| downsample(m, args.downsample))
            .collect();
    }
    // What the folds train with (the model's own settings unless overridden).
    let cfg = train_config(&model, &args.train_set)?;
    if !args.train_set.is_empty() && data.groups.is_none() {
        bail!("--train-set only applies to retraining, with --hold-out-column");
    }
    // Each fold's learned joint weights (models trained with them).
    let mut weights: Vec<(String, train::LearnedWeights)> = Vec::new();
    let (open, closed, clusters, proto, probes) = match &data.groups {
        Some(groups) => {
            let mut closed_pred = vec![None; data.motions.len()];
            let mut proto_pred = vec![None; data.motions.len()];
            let mut clusters = Vec::new();
            let mut probes = Vec::new();
            let fold_count = {
                let mut g: Vec<&String> = groups.iter().collect();
                g.sort();
                g.dedup();
                g.len()
            };
            let stage = super::progress::Stage::new("eval: folds", "");
            let mut folds_done = 0;
            let open =
                eval::leave_one_group_out::<_, _, _, anyhow::Error>(&data.labels, groups, |f| {
                    let fold_start = Instant::now();
                    let clips: Vec<Motion> =
                        f.train.iter().map(|&i| data.motions[i].clone()).collect();
                    let labels: Vec<String> =
                        f.train.iter().map(|&i| data.labels[i].clone()).collect();
                    let inner: Vec<String> = f.train.iter().map(|&i| groups[i].clone()).collect();
                    let mut cfg = cfg.clone();
                    if let Some(lw) = &model.learned_weights {
                        // Learned again inside the fold, from its training groups only.
                        cfg.joint_weights = lw.fixed.clone();
                        let wc = train::WeightConfig {
                            l2: lw.l2,
                            ..Default::default()
                        };
                        let l = train::joint_weights::learn(&clips, &labels, &inner, &cfg, &wc)
                            .map_err(anyhow::Error::msg)
                            .with_context(|| {
                                format!("learning joint weights without {}", f.group)
                            })?;
                        cfg.joint_weights = l.all();
                        weights.push((f.group.clone(), l));
                    }
                    let mut m = train::fit(&clips, Some(&labels), &cfg, &|_, _| {})
                        .with_context(|| format!("training without {}", f.group))?;
                    if layer_asked(&model, "rescore") {
                        // Learned again inside the fold, from its training groups only.
                        let layers = train::Layers {
                            rescore: Some(Default::default()),
                            accept: None,
                        };
                        train::fit_layers(&mut m, &clips, &labels, &inner, &cfg, &layers)
                            .map_err(anyhow::Error::msg)
                            .with_context(|| format!("learning layers without {}", f.group))?;
                    }
                    clusters.push((f.group.clone(), m.clusters.len()));
                    let mut c = Classifier::new(&m);
                    let test: Vec<&Motion> = f.test.iter().map(|&i| &data.motions[i]).collect();
                    let (o, cl) = decide_all(&mut c, &test)?;
                    let r = probes_rejected(&mut c, &test)?;
                    probes.push((f.group.clone(), r, test.len()));
                    for (&i, p) in f.test.iter().zip(cl) {
                        closed_pred[i] = p;
                    }
                    for (&i, p) in f.test.iter().zip(nearest_prototype(&m, &test)?) {
                        proto_pred[i] = p;
                    }
                    if !args.json {
                        // This fold's time (training and testing), not the run's so far.
                        stage.println(&format!(
                            "held out {}: {} clusters, {:.0} s",
                            f.group,
                            m.clusters.len(),
                            fold_start.elapsed().as_secs_f64()
                        ));
                    }
                    folds_done += 1;
                    stage.update(folds_done, fold_count);
                    Ok(o)
                })?;
            stage.finish();
            let closed =
                eval::leave_one_group_out::<_, _, _, anyhow::Error>(&data.labels, groups, |f| {
                    Ok(f.test.iter().map(|&i| closed_pred[i].clone()).collect())
                })?;
            let proto = Confusion::from_pairs(&data.labels, &proto_pred);
            (open, closed, clusters, proto, probes)
        }
        None => {
            let mut c = Classifier::new(&model);
            let all: Vec<&Motion> = data.motions.iter().collect();
            let (o, cl) = decide_all(&mut c, &all)?;
            let probes = vec![("all".to_string(), probes_rejected(&mut c, &all)?, all.len())];
            let one = |p: &[Option<String>]| {
                let pooled = Confusion::from_pairs(&data.labels, p);
                HoldOutReport {
                    folds: vec![eval::FoldResult {
                        group: "all".into(),
                        confusion: pooled.clone(),
                    }],
                    pooled,
                }
            };
            let proto = Confusion::from_pairs(&data.labels, &nearest_prototype(&model, &all)?);
            (
                one(&o),
                one(&cl),
                vec![("all".to_string(), model.clusters.len())],
                proto,
                probes,
            )
        }
    };
    let secs = start.elapsed().as_secs_f64();
    if let Some(p) = &args.plot {
        plot_confusion(&open.pooled, p)?;
    }
    let per_fold = |r: &HoldOutReport| -> serde_json::Map<String, serde_json::Value> {
        r.folds
            .iter()
            .map(|f| (f.group.clone(), serde_json::json!(f.confusion.accuracy())))
            .collect()
    };
    if args.json {
        let line = serde_json::json!({
            "method": "model",
            "model": path.display().to_string(),
            "measure": cfg.warp.measure.name(),
            "band": cfg.warp.band,
            "mode": cfg.warp.mode.name(),
            "rotation": cfg.features.rotation.name(),
            "heading": format!("{:?}", cfg.features.heading),
            "root_position": cfg.features.positions,
            "downsample": args.downsample,
            "curves": model.feature_names.len(),
            "clips": data.motions.len(),
            "accuracy": open.pooled.accuracy(),
            "rejected": open.pooled.rejected(),
            "closed_set_accuracy": closed.pooled.accuracy(),
            "train_set": args.train_set,
            "nearest_prototype_accuracy": proto.accuracy(),
            "mean_fold_accuracy": open.mean_accuracy(),
            "folds": per_fold(&open),
            "closed_set_folds": per_fold(&closed),
            "clusters": clusters.iter().map(|(g, n)| (g.clone(), serde_json::json!(n))).collect::<serde_json::Map<_, _>>(),
            "held_poses_rejected": probes.iter().map(|p| p.1[0]).sum::<usize>(),
            "half_clips_rejected": probes.iter().map(|p| p.1[1]).sum::<usize>(),
            "probes": probes.iter().map(|p| p.2).sum::<usize>(),
            "learned_weights": weights.iter().map(|(g, w)| (g.clone(), serde_json::json!(w))).collect::<serde_json::Map<_, _>>(),
            "seconds": secs,
        });
        println!("{line}");
    } else {
        println!(
            "model {} ({} band {} {}, {} features), {} clips, {:.1} s",
            path.display(),
            cfg.warp.measure,
            cfg.warp.band,
            cfg.warp.mode,
            cfg.features.rotation,
            data.motions.len(),
            secs
        );
        if data.groups.is_some() {
            for (f, c) in open.folds.iter().zip(&closed.folds) {
                println!(
                    "held out {:<12} accuracy {:.4} ({} of {}, {} rejected), closed set {:.4}",
                    f.group,
                    f.confusion.accuracy(),
                    f.confusion.correct(),
                    f.confusion.total(),
                    f.confusion.rejected(),
                    c.confusion.accuracy()
                );
            }
            println!(
                "mean over folds   accuracy {:.4}, closed set {:.4}",
                open.mean_accuracy(),
                closed.mean_accuracy()
            );
        }
        print!("{}", open.pooled.to_text());
        let (n, held, half) = probes
            .iter()
            .fold((0, 0, 0), |a, p| (a.0 + p.2, a.1 + p.1[0], a.2 + p.1[1]));
        println!(
            "rejected: {held} of {n} held poses (each clip's first frame held for its length), \
             {half} of {n} half clips (its first half, then its middle frame held)"
        );
        println!(
            "closed set (no rejection): accuracy {:.4}",
            closed.pooled.accuracy()
        );
        for (g, w) in &weights {
            let changed: Vec<String> = w
                .joints
                .iter()
                .filter(|(_, &v)| v != 1.0)
                .map(|(j, v)| format!("{j}={v}"))
                .collect();
            println!(
                "joint weights without {g}: {} ({} of {} held-out clips nearest their class, {} uniform)",
                if changed.is_empty() { "all 1".to_string() } else { changed.join(" ") },
                w.nearest_after,
                w.examples,
                w.nearest_before
            );
        }
    }
    Ok(())
}

/// Draws the confusion matrix as an SVG heat map (row-normalised shading, counts
/// printed in the cells, the last column for rejections).
fn plot_confusion(m: &Confusion, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let k = m.classes.len();
    let cell = 44i32;
    let left = 190i32;
    let top = 40i32;
    let w = left + cell * (k as i32 + 1) + 20;
    let h = top + cell * k as i32 + 170;
    let root = SVGBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    let err = |e: String| anyhow::anyhow!("{}: drawing the plot: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let title = format!(
        "accuracy {:.3} ({} of {})",
        m.accuracy(),
        m.correct(),
        m.total()
    );
    root.draw(&Text::new(title, (10, 12), ("sans-serif", 16)))
        .map_err(|e| err(e.to_string()))?;
    for (i, row) in m.counts.iter().enumerate() {
        let total: usize = row.iter().sum::<usize>().max(1);
        let y = top + cell * i as i32;
        root.draw(&Text::new(
            m.classes[i].clone(),
            (8, y + cell / 2 - 6),
            ("sans-serif", 13),
        ))
        .map_err(|e| err(e.to_string()))?;
        for (j, &n) in row.iter().enumerate() {
            let x = left + cell * j as i32;
            let share = n as f64 / total as f64;
            let shade = (255.0 * (1.0 - share)) as u8;
            let colour = if j == k {
                RGBColor(255, shade, shade)
            } else {
                RGBColor(shade, shade, 255)
            };
            root.draw(&Rectangle::new(
                [(x, y), (x + cell, y + cell)],
                colour.filled(),
            ))
            .map_err(|e| err(e.to_string()))?;
            root.draw(&Rectangle::new([(x, y), (x + cell, y + cell)], BLACK))
                .map_err(|e| err(e.to_string()))?;
            if n > 0 {
                let text_colour = if share > 0.5 { WHITE } else { BLACK };
                root.draw(&Text::new(
                    n.to_string(),
                    (x + cell / 2 - 8, y + cell / 2 - 7),
                    ("sans-serif", 14).into_font().color(&text_colour),
                ))
                .map_err(|e| err(e.to_string()))?;
            }
        }
    }
    let yb = top + cell * k as i32 + 6;
    for j in 0..=k {
        let label = if j == k {
            "rejected".to_string()
        } else {
            m.classes[j].clone()
        };
        let x = left + cell * j as i32 + cell / 2 - 6;
        root.draw(&Text::new(
            label,
            (x, yb),
            ("sans-serif", 12)
                .into_font()
                .transform(FontTransform::Rotate90),
        ))
        .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use motionwarp::model::Scoring;
    use motionwarp::synth::{self, SynthConfig};

    /// Each fold is retrained with the model's own scoring (it is a model field, not one
    /// of the stored settings): a likelihood model's folds were once scored by cost.
    #[test]
    fn folds_retrain_with_the_models_scoring() {
        let cfg = SynthConfig {
            per_class: 3,
            classes: vec!["wave".into(), "squat".into()],
            ..SynthConfig::default()
        };
        let (motions, labels): (Vec<Motion>, Vec<String>) =
            synth::generate(&cfg).into_iter().unzip();
        for scoring in [Scoring::Cost, Scoring::Likelihood] {
            let tc = TrainConfig {
                scoring,
                ..TrainConfig::default()
            };
            let model = train::fit(&motions, Some(&labels), &tc, &|_, _| {}).unwrap();
            assert_eq!(train_config(&model, &[]).unwrap().scoring, scoring);
            let over = train_config(&model, &["variance_cross=2".into()]).unwrap();
            assert_eq!((over.scoring, over.variance_cross), (scoring, 2.0));
        }
    }
}
