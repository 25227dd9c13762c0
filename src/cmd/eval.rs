//! `motionwarp eval`: accuracy, per-class precision and recall and the confusion
//! matrix of labelled clips, optionally leave-one-group-out, for a model or for the
//! 1-nearest-neighbour DTW baseline (`--knn`).

use anyhow::{bail, Context, Result};
use motionwarp::bvh;
use motionwarp::eval::{self, Confusion, CostNorm, HoldOutReport};
use motionwarp::features::{self, FeatureConfig, FeatureMap, Heading, Rotation};
use motionwarp::measure::MeasureKind;
use motionwarp::motion::Motion;
use motionwarp::warp::{Mode, Sequence, WarpConfig, Warper};
use std::collections::HashMap;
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
    /// The CSV column holding the class.
    #[arg(long, default_value = "content")]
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
    /// Element measure for `--knn`.
    #[arg(long, value_enum)]
    pub measure: Option<MeasureKind>,
    /// Sakoe-Chiba radius in frames (after `--downsample`) for `--knn`.
    #[arg(long)]
    pub band: Option<usize>,
    /// Warping mode for `--knn`.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Rotation representation for `--knn`.
    #[arg(long, value_enum)]
    pub rotation: Option<Rotation>,
    /// Facing-direction treatment for `--knn`.
    #[arg(long, value_enum)]
    pub heading: Option<Heading>,
    /// Keep joints whose channels never move (by default they are dropped: they cost
    /// time and carry nothing).
    #[arg(long)]
    pub keep_constant: bool,
    /// Add the root position (the first joint whose position moves) to the features.
    #[arg(long)]
    pub root_position: bool,
    /// Distance used by `--knn`: the raw warp cost or the cost per frame.
    #[arg(long, value_enum, default_value = "none")]
    pub norm: CostNorm,
    /// Per-curve weights for `--knn`: `none`, `std` (1 / the curve's standard deviation
    /// over all clips, i.e. z-normalisation, floored by `--std-floor`) or `joint-std`
    /// (one such weight per joint, from the RMS deviation of its curves).
    #[arg(long, value_enum, default_value = "none")]
    pub weights: Weights,
    /// Floor of the deviation in `--weights`, as a fraction of the median curve
    /// deviation (0: plain z-normalisation, which blows up near-constant curves).
    #[arg(long, default_value_t = 0.0)]
    pub std_floor: f32,
    /// Keep every N-th frame (after the feature map) to make the study affordable.
    #[arg(long, default_value_t = 1)]
    pub downsample: usize,
    /// Write the (pooled) confusion matrix as SVG to this file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print one JSON summary line instead of the text report.
    #[arg(long)]
    pub json: bool,
}

/// Per-curve weighting of the warp cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Weights {
    /// All curves weigh 1.
    None,
    /// 1 / (floored) standard deviation of each curve.
    Std,
    /// 1 / (floored) RMS standard deviation of each joint's curves.
    JointStd,
}

/// Curve weights from the spread of every curve over all frames of `seqs`.
///
/// Dividing a curve by `s` scales every measure's element cost of that curve by `1/s`
/// (`1/s²` for the product form), so weights are the cheap way to z-normalise.
fn curve_weights(
    seqs: &[Sequence],
    names: &[String],
    kind: Weights,
    floor: f32,
) -> Option<Vec<f32>> {
    if kind == Weights::None {
        return None;
    }
    let c = names.len();
    let (mut n, mut sum, mut sq) = (0f64, vec![0f64; c], vec![0f64; c]);
    for s in seqs {
        for f in s.values.chunks_exact(c) {
            n += 1.0;
            for k in 0..c {
                sum[k] += f[k] as f64;
                sq[k] += (f[k] as f64).powi(2);
            }
        }
    }
    let mut sd: Vec<f64> = (0..c)
        .map(|k| (sq[k] / n - (sum[k] / n).powi(2)).max(0.0).sqrt())
        .collect();
    if kind == Weights::JointStd {
        let mut k = 0;
        while k < c {
            let j = Motion::joint_of(&names[k]);
            let end = (k..c)
                .find(|&e| Motion::joint_of(&names[e]) != j)
                .unwrap_or(c);
            let rms = (sd[k..end].iter().map(|v| v * v).sum::<f64>() / (end - k) as f64).sqrt();
            sd[k..end].iter_mut().for_each(|v| *v = rms);
            k = end;
        }
    }
    let mut sorted = sd.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median = sorted[c / 2];
    let fl = (median * floor as f64).max(1e-6);
    let w: Vec<f64> = sd.iter().map(|&v| 1.0 / v.max(fl)).collect();
    let mean = w.iter().sum::<f64>() / c as f64;
    Some(w.iter().map(|v| (v / mean) as f32).collect())
}

/// Labelled clips loaded from BVH files and a labels CSV.
struct Dataset {
    motions: Vec<Motion>,
    labels: Vec<String>,
    groups: Option<Vec<String>>,
}

/// Reads `file`, `label_column` and optionally `group_column` of a labels CSV, keyed
/// by the file's path (resolved against the CSV's folder) and by its bare name.
fn read_labels(
    csv_path: &Path,
    label_column: &str,
    group_column: Option<&str>,
) -> Result<HashMap<String, (String, Option<String>)>> {
    let mut rdr = csv::Reader::from_path(csv_path)
        .with_context(|| format!("opening labels {}", csv_path.display()))?;
    let headers = rdr
        .headers()
        .with_context(|| format!("{}: reading the header", csv_path.display()))?
        .clone();
    let col = |name: &str| -> Result<usize> {
        headers.iter().position(|h| h == name).with_context(|| {
            format!(
                "{}: no column `{name}` (columns: {})",
                csv_path.display(),
                headers.iter().collect::<Vec<_>>().join(", ")
            )
        })
    };
    let (fc, lc) = (col("file")?, col(label_column)?);
    let gc = group_column.map(col).transpose()?;
    let base = csv_path.parent().unwrap_or(Path::new("."));
    let mut map = HashMap::new();
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: line {}", csv_path.display(), i + 2))?;
        let get = |c: usize| {
            rec.get(c)
                .map(str::to_string)
                .with_context(|| format!("{}: line {}: missing field", csv_path.display(), i + 2))
        };
        let file = get(fc)?;
        let entry = (get(lc)?, gc.map(get).transpose()?);
        let full = base.join(&file);
        let key = full.canonicalize().unwrap_or(full);
        map.insert(key.display().to_string(), entry.clone());
        if let Some(name) = Path::new(&file).file_name() {
            map.entry(name.to_string_lossy().to_string())
                .or_insert(entry);
        }
    }
    Ok(map)
}

fn load_dataset(args: &Args, sel: &bvh::Selection) -> Result<Dataset> {
    let labels = read_labels(
        &args.labels,
        &args.label_column,
        args.hold_out_column.as_deref(),
    )?;
    let files = bvh::find_files(&args.paths)?;
    if files.is_empty() {
        bail!("no .bvh files found in the given paths");
    }
    use rayon::prelude::*;
    let loaded: Vec<(Motion, String, Option<String>)> = files
        .par_iter()
        .map(|f| -> Result<_> {
            let key = f
                .canonicalize()
                .map(|p| p.display().to_string())
                .unwrap_or_default();
            let name = f.file_name().map(|n| n.to_string_lossy().to_string());
            let (label, group) = labels
                .get(&key)
                .or_else(|| name.as_ref().and_then(|n| labels.get(n)))
                .with_context(|| {
                    format!("{}: not listed in {}", f.display(), args.labels.display())
                })?
                .clone();
            let m = bvh::load(f, sel)?;
            Ok((m, label, group))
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
    if args.model.is_some() {
        bail!(
            "model-based evaluation needs the classifier (`train`), which has not landed yet; use --knn"
        );
    }
    let start = Instant::now();
    let sel = if args.root_position {
        bvh::Selection::rotations().with_position_of("Hips")
    } else {
        bvh::Selection::rotations()
    };
    let data = load_dataset(&args, &sel)?;
    let defaults = WarpConfig::default();
    let wcfg = WarpConfig {
        measure: args.measure.unwrap_or(defaults.measure),
        band: args.band.unwrap_or(defaults.band),
        mode: args.mode.unwrap_or(defaults.mode),
    };
    let fdef = FeatureConfig::default();
    let mut fcfg = FeatureConfig {
        rotation: args.rotation.unwrap_or(fdef.rotation),
        heading: args.heading.unwrap_or(fdef.heading),
        positions: args.root_position,
        ..fdef
    };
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
    let weights = curve_weights(&seqs, &names, args.weights, args.std_floor);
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
            "root_position": args.root_position,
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
