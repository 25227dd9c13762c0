//! `motionwarp generate`: new BVH takes drawn from a model's generic models, a labels
//! CSV, optionally a picture and a check of what was written.

use super::train::{collect_bvh, selection_for};
use anyhow::{bail, Context};
use motionwarp::bvh::{self, Skeleton};
use motionwarp::classify::Classifier;
use motionwarp::features::FeatureMap;
use motionwarp::generate::check::{self, Novelty, RangeStats, Ranges};
use motionwarp::generate::{GenerateConfig, Generated, Generator};
use motionwarp::model::{Model, SkeletonSpec};
use motionwarp::motion::Motion;
use motionwarp::warp::Sequence;
use rayon::prelude::*;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `motionwarp generate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Takes per chosen cluster.
    #[arg(long, default_value_t = 10)]
    pub count: usize,
    /// Folder to write the BVH takes and `labels.csv` (`file,label,cluster`) into
    /// (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Only the clusters of this label (default: every cluster).
    #[arg(long, conflicts_with = "cluster")]
    pub label: Option<String>,
    /// Only this cluster (its index in the model file).
    #[arg(long)]
    pub cluster: Option<usize>,
    /// Seed of the random draws: the same seed gives the same files.
    #[arg(long, default_value_t = GenerateConfig::default().seed)]
    pub seed: u64,
    /// Take the hierarchy from this BVH file (its channels must hold the model's)
    /// instead of the one kept in the model file.
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    /// Frames of every take (default: drawn within the cluster members' lengths).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Time scale of the deviations from the cluster mean, seconds (0: white noise;
    /// default: each cluster's own, fitted to its members, else 0.25).
    #[arg(long)]
    pub smoothness: Option<f32>,
    /// Size of the deviations, in the members' standard deviations.
    #[arg(long, default_value_t = GenerateConfig::default().spread)]
    pub spread: f32,
    /// Draw one curve of the first chosen cluster's takes over its mean ± 2σ (SVG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// The feature curve `--plot` draws (`Joint.qx`, …; default: the one that varies most).
    #[arg(long, requires = "plot")]
    pub plot_curve: Option<String>,
    /// Read the written takes back and report: how many the model labels as their
    /// cluster's label, each take's distance to its nearest member against the members'
    /// own nearest-neighbour distances, and values outside the training clips' ranges
    /// (needs the training files the model names); also written to `OUT/check.json`.
    #[arg(long)]
    pub check: bool,
}

/// The model's hierarchy as a skeleton and one rest value per channel, from `--skeleton`
/// or the model file.
fn hierarchy(model: &Model, file: Option<&Path>) -> anyhow::Result<(Skeleton, Vec<f32>)> {
    let (sk, rest, from) = match file {
        Some(p) => {
            let data = bvh::read(p)?;
            let rest = channel_means(std::slice::from_ref(&data));
            (data.skeleton, rest, p.display().to_string())
        }
        None => match &model.skeleton {
            Some(spec) => (
                spec.skeleton().map_err(anyhow::Error::msg)?,
                spec.rest.clone(),
                "the model file".to_string(),
            ),
            None => bail!(
                "the model has no skeleton to write BVH files with (trained before model \
                 version 3, or not from BVH files): pass --skeleton FILE.bvh with a file whose \
                 channels hold the model's, or retrain the model with this motionwarp"
            ),
        },
    };
    let have: std::collections::HashSet<String> = sk.channel_names().into_iter().collect();
    if let Some(c) = model.channels.iter().find(|c| !have.contains(*c)) {
        bail!(
            "{from}: the hierarchy has no channel `{c}`, which the model needs ({} channels); \
             pass --skeleton with a file of the training skeleton",
            model.channels.len()
        );
    }
    Ok((sk, rest))
}

/// Per channel, the mean raw value over every frame of `clips` (which share a hierarchy).
fn channel_means(clips: &[bvh::BvhData]) -> Vec<f32> {
    let width = clips.first().map_or(0, |d| d.skeleton.channel_count());
    let mut sum = vec![0.0f64; width];
    let mut n = 0usize;
    for d in clips {
        for f in d.values.chunks_exact(width) {
            for (s, &v) in sum.iter_mut().zip(f) {
                *s += v as f64;
            }
            n += 1;
        }
    }
    sum.iter().map(|s| (s / n.max(1) as f64) as f32).collect()
}

/// The skeleton kept in a model trained on `files`: the first file's hierarchy, and the
/// mean of each channel over the files that share it (`train` calls this).
pub(crate) fn skeleton_spec(files: &[PathBuf]) -> anyhow::Result<SkeletonSpec> {
    let data: Vec<bvh::BvhData> = files
        .par_iter()
        .map(|f| bvh::read(f))
        .collect::<Result<_, _>>()?;
    let Some(first) = data.first() else {
        bail!("no files to take a skeleton from");
    };
    let same: Vec<bvh::BvhData> = data
        .iter()
        .filter(|d| d.skeleton.channel_names() == first.skeleton.channel_names())
        .cloned()
        .collect();
    Ok(SkeletonSpec::new(&first.skeleton, channel_means(&same)))
}

/// The clusters asked for.
fn chosen(model: &Model, args: &Args) -> anyhow::Result<Vec<usize>> {
    let all = 0..model.clusters.len();
    Ok(match (&args.label, args.cluster) {
        (Some(l), _) => {
            let v: Vec<usize> = all.filter(|&i| model.clusters[i].label == *l).collect();
            if v.is_empty() {
                let mut labels: Vec<&str> = model.labels().collect();
                labels.dedup();
                bail!(
                    "--label {l}: no cluster has it (labels: {})",
                    labels.join(", ")
                );
            }
            v
        }
        (None, Some(c)) => {
            if c >= model.clusters.len() {
                bail!(
                    "--cluster {c}: the model has clusters 0 to {}",
                    model.clusters.len() - 1
                );
            }
            vec![c]
        }
        (None, None) => all.collect(),
    })
}

/// A file name part from a label: letters, digits, `-` and `_` kept, the rest `_`.
fn file_safe(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The model's channels of `m`, in the model's order (the file may hold more).
fn model_channels(m: &Motion, channels: &[String]) -> anyhow::Result<Motion> {
    let idx: Vec<usize> = channels
        .iter()
        .map(|c| {
            m.index_of(c)
                .with_context(|| format!("{}: no channel `{c}`", m.source))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut values = Vec::with_capacity(m.frames() * idx.len());
    for t in 0..m.frames() {
        let f = m.frame(t);
        values.extend(idx.iter().map(|&k| f[k]));
    }
    Ok(Motion::new(
        channels.to_vec(),
        m.frame_time,
        m.source.clone(),
        values,
    ))
}

/// Writes the takes; prints what was written (and the check).
pub fn run(args: Args) -> anyhow::Result<()> {
    let model = Model::load(&args.model)?;
    if model.schema_version < 5 {
        eprintln!(
            "note: {} is a model of version {}: its takes are drawn from the trained means \
             and variances (a joint near half a turn can flip, small clusters' takes can lie \
             near a member, one time scale for every curve), without the channels' training \
             ranges or the joints' largest turns; retrain it with this motionwarp \
             (version {}) for the Gaussians generation fits",
            args.model.display(),
            model.schema_version,
            motionwarp::model::SCHEMA_VERSION
        );
    } else if model.schema_version < 6 {
        eprintln!(
            "note: {} is a model of version {}: it keeps no channel ranges, joint turn limits \
             or members' start positions, so its takes may leave the channels' training \
             ranges, turn a joint faster than any training clip does near their ends, and \
             start at the channels' training means; retrain it with this motionwarp \
             (version {}) to keep them",
            args.model.display(),
            model.schema_version,
            motionwarp::model::SCHEMA_VERSION
        );
    }
    let (skeleton, rest) = hierarchy(&model, args.skeleton.as_deref())?;
    let config = GenerateConfig {
        seed: args.seed,
        frames: args.frames,
        smoothness: args.smoothness,
        spread: args.spread,
    };
    let generator = Generator::new(&model, config)?;
    let clusters = chosen(&model, &args)?;
    if args.count == 0 {
        bail!("--count must be at least 1");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the folder", args.out.display()))?;
    let csv_path = args.out.join("labels.csv");
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(&csv_path)
            .with_context(|| format!("{}: cannot write", csv_path.display()))?,
    );
    writeln!(csv, "file,label,cluster")?;
    let mut written: Vec<(PathBuf, usize)> = Vec::new();
    let mut first_takes: Vec<Generated> = Vec::new();
    for &c in &clusters {
        let label = &model.clusters[c].label;
        for take in 0..args.count {
            let g = generator.sample(c, take as u64)?;
            let name = format!("{}-c{c}-{take:03}.bvh", file_safe(label));
            let path = args.out.join(&name);
            let full = Generator::bvh_motion(&g.raw, &skeleton, &rest);
            bvh::write_file(&path, &skeleton, &full)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            // Quoted when needed, so a label with a comma stays one field.
            let field = if label.contains([',', '"', '\n']) {
                format!("\"{}\"", label.replace('"', "\"\""))
            } else {
                label.clone()
            };
            writeln!(csv, "{name},{field},{c}")?;
            written.push((path, c));
            if c == clusters[0] {
                first_takes.push(g);
            }
        }
    }
    csv.flush()?;
    println!(
        "wrote {} takes of {} cluster{} and {} (seed {})",
        written.len(),
        clusters.len(),
        if clusters.len() == 1 { "" } else { "s" },
        csv_path.display(),
        args.seed
    );
    if let Some(svg) = &args.plot {
        crate::plot::generated::draw(
            &model,
            clusters[0],
            &first_takes,
            args.plot_curve.as_deref(),
            svg,
        )?;
        println!("wrote {}", svg.display());
    }
    if args.check {
        run_check(&model, &written, &args.out)?;
    }
    Ok(())
}

/// What `--check` reports, also written as `check.json`.
#[derive(serde::Serialize)]
struct CheckReport {
    takes: usize,
    /// Takes the model labels as their cluster's label (read back from the files).
    labelled_right: usize,
    /// Takes rejected or labelled otherwise: (file, what the model said).
    wrong: Vec<(String, String)>,
    /// Takes at least as far from their nearest member as the closest two members are.
    novel: Option<usize>,
    /// Per take with members: its nearest-member δ over the members' least
    /// nearest-neighbour δ (≥ 1: farther than the closest pair of members).
    novelty_ratio: Vec<f32>,
    /// Values (frames × curves) outside the range of the take's cluster members.
    outside_cluster: Option<RangeStats>,
    /// Values outside the range of every training clip.
    outside_training: Option<RangeStats>,
    /// Why the member measures are missing, if they are.
    note: Option<String>,
}

fn run_check(model: &Model, written: &[(PathBuf, usize)], out: &Path) -> anyhow::Result<()> {
    let sel = selection_for(&model.channels);
    let map = FeatureMap::new(&model.features, &model.channels).map_err(anyhow::Error::msg)?;
    let mut clf = Classifier::new(model);
    let mut takes: Vec<(usize, Vec<f32>)> = Vec::with_capacity(written.len());
    let mut right = 0;
    let mut wrong = Vec::new();
    for (path, c) in written {
        let m = bvh::load(path, &sel)?;
        let d = clf.classify_motion(&m)?;
        let want = &model.clusters[*c].label;
        if d.label.as_deref() == Some(want.as_str()) {
            right += 1;
        } else {
            wrong.push((
                path.display().to_string(),
                d.label.unwrap_or_else(|| "rejected".into()),
            ));
        }
        takes.push((*c, map.apply(&model_channels(&m, &model.channels)?).values));
    }
    println!(
        "check: {right} of {} takes labelled as their cluster's label by the model ({:.1} %)",
        takes.len(),
        100.0 * right as f64 / takes.len().max(1) as f64
    );
    for (f, l) in &wrong {
        println!("  {f}: {l}");
    }
    // The training clips, by source, for the member measures.
    let mut report = CheckReport {
        takes: takes.len(),
        labelled_right: right,
        wrong,
        novel: None,
        novelty_ratio: Vec::new(),
        outside_cluster: None,
        outside_training: None,
        note: None,
    };
    let sources: Vec<PathBuf> = model.training.files.iter().map(PathBuf::from).collect();
    let loaded: Result<Vec<(String, Vec<f32>)>, anyhow::Error> =
        collect_bvh(&sources).and_then(|files| {
            files
                .par_iter()
                .map(|f| {
                    let m = bvh::load(f, &sel)?;
                    let v = map.apply(&model_channels(&m, &model.channels)?).values;
                    Ok((f.display().to_string(), v))
                })
                .collect()
        });
    match loaded {
        Err(e) => {
            let note = format!(
                "member measures skipped: the training files are not readable here ({e:#})"
            );
            println!("check: {note}");
            report.note = Some(note);
        }
        Ok(clips) => member_measures(model, &takes, &clips, &mut report),
    }
    let json = serde_json::to_string(&report)?;
    let path = out.join("check.json");
    std::fs::write(&path, format!("{json}\n"))
        .with_context(|| format!("{}: cannot write", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Novelty and ranges of `takes` (cluster, features) against the training `clips`
/// (source, features).
fn member_measures(
    model: &Model,
    takes: &[(usize, Vec<f32>)],
    clips: &[(String, Vec<f32>)],
    report: &mut CheckReport,
) {
    let c = model.curves();
    let by_source: HashMap<&str, &[f32]> = clips
        .iter()
        .map(|(s, v)| (s.as_str(), v.as_slice()))
        .collect();
    let all = Ranges::of(c, clips.iter().map(|(_, v)| v.as_slice()));
    let mut in_training = RangeStats::default();
    let mut in_cluster = RangeStats::default();
    let mut novel = 0;
    let mut ratios = Vec::new();
    let mut lows = Vec::new();
    let mut clusters: Vec<usize> = takes.iter().map(|t| t.0).collect();
    clusters.dedup();
    let measured: Vec<(Novelty, Ranges, usize)> = clusters
        .par_iter()
        .map(|&k| {
            let members: Vec<&[f32]> = model.clusters[k]
                .member_sources
                .iter()
                .filter_map(|s| by_source.get(s.as_str()).copied())
                .collect();
            let gen: Vec<Sequence> = takes
                .iter()
                .filter(|t| t.0 == k)
                .map(|t| Sequence::from_values(&t.1, c))
                .collect();
            let ms: Vec<Sequence> = members
                .iter()
                .map(|v| Sequence::from_values(v, c))
                .collect();
            let mut w = check::warper(model);
            (
                Novelty::measure(&mut w, &gen, &ms),
                Ranges::of(c, members.iter().copied()),
                k,
            )
        })
        .collect();
    for (nov, ranges, k) in &measured {
        novel += nov.novel();
        if let Some(low) = nov.member_low() {
            lows.push(low);
            ratios.extend(nov.generated.iter().map(|d| d / low));
        }
        for t in takes.iter().filter(|t| t.0 == *k) {
            all.count(&t.1, &mut in_training);
            ranges.count(&t.1, &mut in_cluster);
        }
    }
    let mut sorted = ratios.clone();
    sorted.sort_by(f32::total_cmp);
    let q = |p: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f32::NAN)
    };
    println!(
        "check: {novel} of {} takes at least as far from their nearest member as the closest two members are; \
         nearest-member δ over that low end: min {:.3}, median {:.3}, max {:.3} ({} takes of clusters with ≥ 2 members)",
        takes.len(),
        q(0.0),
        q(0.5),
        q(1.0),
        sorted.len()
    );
    let pct = |r: &RangeStats| 100.0 * r.outside as f64 / r.values.max(1) as f64;
    println!(
        "check: values outside the training clips' range: {} of {} ({:.3} %, worst {:.2} on {}); outside the cluster members' range: {} ({:.3} %, worst {:.2} on {})",
        in_training.outside,
        in_training.values,
        pct(&in_training),
        in_training.worst,
        model.feature_names[in_training.worst_curve],
        in_cluster.outside,
        pct(&in_cluster),
        in_cluster.worst,
        model.feature_names[in_cluster.worst_curve]
    );
    report.novel = Some(novel);
    report.novelty_ratio = ratios;
    report.outside_cluster = Some(in_cluster);
    report.outside_training = Some(in_training);
}
