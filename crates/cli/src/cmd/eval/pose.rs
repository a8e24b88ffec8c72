//! `baseboost eval pose`: ATE of a pose network on KITTI odometry snippets against frame
//! separation.

use std::collections::VecDeque;
use std::path::PathBuf;

use anyhow::{Context as _, bail};
use burn::prelude::*;
use data::odometry::KittiOdometry;
use data::{Image, Rgb8};
use model::PoseNet;

use super::Outputs;
use crate::predictor::{WeightsArgs, load_pose, stack_images};
use crate::progress;

/// Arguments of `baseboost eval pose`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// KITTI odometry root (holding `sequences/` and `poses/`; synthetic: `<DIR>/odometry`).
    #[arg(long)]
    pub data: PathBuf,
    /// Sequence number (9 or 10 in the paper).
    #[arg(long)]
    pub seq: u32,
    /// Largest frame separation in the table.
    #[arg(long, default_value_t = 4)]
    pub max_separation: usize,
    /// Frames per snippet.
    #[arg(long, default_value_t = eval::pose::SNIPPET_FRAMES)]
    pub snippet_frames: usize,
    /// Write the pose figure (ATE against separation, trajectory, ATE along the sequence) as a PNG here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub out: Outputs,
}

/// `P(i → j)` for frame `i` and each later frame `js` (Monodepth2 `evaluate_pose.py`: the pair in
/// temporal order, `transformation_from_parameters` of the first output).
fn pair_poses(
    net: &PoseNet,
    first: &Image,
    later: &[&Image],
    device: &Device,
) -> anyhow::Result<Vec<eval::Pose>> {
    let n = later.len();
    let a = stack_images(&vec![first; n], device);
    let b = stack_images(later, device);
    let (axisangle, translation) = net.forward_pair(a, b);
    let m = losses::geometry::transformation_from_parameters(axisangle, translation, false)?;
    let v = m
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the poses: {e:?}"))?;
    Ok(v.chunks(16)
        .map(|c| {
            let row_major: Vec<f64> = c.iter().map(|&x| f64::from(x)).collect();
            eval::pose::pose_from_row_major(&row_major)
        })
        .collect())
}

/// `direct[k-1][i]`: the pose network's pose from frame `i` to frame `i + k` for k up to
/// `k_max`, over the `n` frames of a sequence (`load` gives frame `i` at the network's size).
/// Each frame is loaded once, into a sliding window of `k_max + 1` frames.
fn direct_poses(
    net: &PoseNet,
    load: &dyn Fn(usize) -> anyhow::Result<Image>,
    n: usize,
    k_max: usize,
    device: &Device,
) -> anyhow::Result<Vec<Vec<eval::Pose>>> {
    let mut direct: Vec<Vec<eval::Pose>> = vec![Vec::new(); k_max];
    let mut window: VecDeque<Image> = VecDeque::new();
    for j in 0..n.min(k_max + 1) {
        window.push_back(load(j)?);
    }
    let pb = progress::bar(n.saturating_sub(1), "pose");
    for i in 0..n.saturating_sub(1) {
        let later: Vec<&Image> = window.iter().skip(1).collect();
        let poses = pair_poses(net, &window[0], &later, device)?;
        for (k, p) in poses.into_iter().enumerate() {
            direct[k].push(p);
        }
        window.pop_front();
        if i + k_max + 1 < n {
            window.push_back(load(i + k_max + 1)?);
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(direct)
}

/// Runs `baseboost eval pose`.
pub fn run(a: Args) -> anyhow::Result<()> {
    a.out
        .check(&a.weights, &[Some(&a.data)], &[a.plot.as_deref()])?;
    if a.max_separation == 0 {
        bail!("--max-separation must be at least 1");
    }
    let device = a.weights.backend.device()?;
    let (net, (w, h)) = load_pose(&a.weights, &device)?;
    let odo = KittiOdometry::new(&a.data);
    let gt = odo.poses(a.seq)?;
    let n = odo.num_frames(a.seq, 2)?;
    if n != gt.len() {
        bail!(
            "sequence {:02}: {} images in image_2 but {} poses in {}",
            a.seq,
            n,
            gt.len(),
            odo.poses_path(a.seq).display()
        );
    }
    // A snippet longer than the sequence would be labelled with a length it never had.
    if a.snippet_frames < 2 || a.snippet_frames > n {
        bail!(
            "--snippet-frames {}: sequence {:02} has {n} frames; a snippet needs 2 to {n}",
            a.snippet_frames,
            a.seq
        );
    }
    let load = |i: usize| -> anyhow::Result<Image> {
        let p = odo.find_image(a.seq, 2, i as u32)?;
        let rgb = Rgb8::load(&p)?;
        Ok(data::lanczos::resize_lanczos(&rgb, w, h).to_image())
    };
    let k_max = a.max_separation;
    let direct = direct_poses(&net, &load, n, k_max, &device)?;
    let steps = direct[0].clone();
    let direct: Vec<Option<Vec<eval::Pose>>> = direct.into_iter().map(Some).collect();
    let report = eval::separation_table(
        &format!("{:02}", a.seq),
        &steps,
        &direct,
        &gt,
        k_max,
        a.snippet_frames,
    )?;
    let table = report.table();
    println!("{}", table.markdown());
    a.out.write_json(&report)?;
    let mut html = a.out.open_report("Pose evaluation")?;
    if a.plot.is_some() || html.is_some() {
        let traj = eval::pose::sequence_trajectories(&steps, &gt)?;
        let (img, caption) = pose_plot(&report, &traj)?;
        if let Some(p) = &a.plot {
            if p.exists() {
                bail!("{}: already exists; not overwriting", p.display());
            }
            img.save(p)
                .with_context(|| format!("writing {}", p.display()))?;
        }
        if let Some(h) = html.as_mut() {
            h.heading(&format!("Sequence {}", report.sequence));
            h.table(&table);
            h.figure(&img, &caption)?;
        }
    }
    if let Some(h) = html {
        h.finish()?;
    }
    Ok(())
}

/// Mean ATE (± std) against frame separation, incremental and direct.
fn separation_panel(rows: &[eval::pose::SeparationRow]) -> eval::plot::Panel {
    use eval::plot::{Legend, Mark, PALETTE, Panel, Series};
    let mut sep = Panel::new(
        "ATE against frame separation",
        "frame separation k (frames)",
        "mean ATE ± std (m)",
    );
    sep.x_integer = true;
    sep.y_from_zero = true;
    sep.legend = Legend::UpperLeft;
    sep.series.push(
        Series::line(
            "incremental",
            rows.iter()
                .map(|r| (r.separation as f64, r.incremental_mean))
                .collect(),
            PALETTE[0],
        )
        .with_mark(Mark::LinePoints)
        .with_errors(rows.iter().map(|r| r.incremental_std).collect()),
    );
    if rows.iter().any(|r| r.direct_mean.is_some()) {
        // Direct pose sits a little right of incremental so that the whiskers stay apart.
        let direct = rows
            .iter()
            .map(|r| {
                (
                    r.separation as f64 + 0.06,
                    r.direct_mean.unwrap_or(f64::NAN),
                )
            })
            .collect();
        sep.series.push(
            Series::line("direct", direct, PALETTE[1])
                .with_mark(Mark::LinePoints)
                .with_errors(
                    rows.iter()
                        .map(|r| r.direct_std.unwrap_or(f64::NAN))
                        .collect(),
                ),
        );
    }
    sep
}

/// The trajectory seen from above: ground truth and the chained single steps (scaled to the
/// ground truth).
fn trajectory_panel(traj: &eval::pose::Trajectories) -> eval::plot::Panel {
    use eval::plot::{Legend, Mark, PALETTE, Panel, Series};
    let mut top = Panel::new("Trajectory from above", "x, right (m)", "z, forward (m)");
    top.equal_aspect = true;
    top.legend = Legend::UpperLeft;
    let xz = |v: &[[f64; 3]]| v.iter().map(|p| (p[0], p[2])).collect::<Vec<_>>();
    top.series
        .push(Series::line("ground truth", xz(&traj.gt), [0, 0, 0]));
    top.series.push(Series::line(
        format!("prediction (scale {:.3})", traj.scale),
        xz(&traj.pred),
        PALETTE[3],
    ));
    let start = |p: &[[f64; 3]]| p.first().map(|p| vec![(p[0], p[2])]).unwrap_or_default();
    top.series
        .push(Series::line("start", start(&traj.gt), [0, 0, 0]).with_mark(Mark::Points));
    top
}

/// The pose figure, three panels: mean ATE (± std) against frame separation, incremental and
/// direct; the trajectory seen from above, ground truth and the chained single steps (scaled to
/// the ground truth); the ATE of each snippet along the sequence at separation 1.
fn pose_plot(
    report: &eval::PoseReport,
    traj: &eval::pose::Trajectories,
) -> anyhow::Result<(image::RgbImage, String)> {
    use eval::plot::{Figure, Legend, PALETTE, Panel, Series};
    let rows = &report.rows;
    let (sep, top) = (separation_panel(rows), trajectory_panel(traj));
    let mut along = Panel::new(
        "Snippet ATE along the sequence (k = 1)",
        "first frame of the snippet",
        "ATE (m)",
    );
    along.y_from_zero = true;
    along.legend = Legend::Hidden;
    if let Some(r) = rows.first() {
        along.series.push(Series::line(
            "",
            r.incremental_ates
                .iter()
                .enumerate()
                .map(|(i, &a)| (i as f64, a))
                .collect(),
            PALETTE[0],
        ));
    }
    let fig = Figure {
        title: format!("Pose, sequence {}", report.sequence),
        ..Figure::new(1560, 520, 3, vec![sep, top, along])
    };
    let r = fig.render()?;
    let caption = format!(
        "ATE on {}-frame snippets with SfMLearner's scale alignment; the trajectory chains the \
         single-step poses from frame 0, scaled by one least-squares factor ({:.3}) to the ground truth",
        report.snippet_frames, traj.scale
    );
    let img = image::RgbImage::from_raw(r.width, r.height, r.rgb)
        .context("plot buffer has the wrong size")?;
    Ok((img, caption))
}
