//! `sg-slam eval GT EST`: evaluates an estimated trajectory against ground truth the way evo
//! does (association by timestamp, Umeyama alignment, APE and RPE statistics), prints a table,
//! and optionally writes the numbers as JSON and a plot (SVG or PNG by extension).
//!
//! The computation is `sg_geometry::trajectory::evaluate`; this module only parses arguments
//! and writes outputs, so `sg-slam run` reports the same ATE.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use plotters::coord::Shift;
use plotters::prelude::*;
use sg_dataset::read_tum_trajectory;
use sg_geometry::trajectory::{evaluate, Alignment, Evaluation, EvaluationOptions, RpeDelta};

/// Unit of the RPE delta.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DeltaUnit {
    /// Poses of the associated list (evo's `--delta_unit f`).
    Frames,
    /// Seconds (pair with the pose nearest to `t + delta`, within 10 %).
    Seconds,
}

/// Arguments of `sg-slam eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Ground-truth trajectory, TUM format (`t tx ty tz qx qy qz qw`).
    pub groundtruth: PathBuf,
    /// Estimated trajectory, TUM format.
    pub estimate: PathBuf,
    /// Alignment of the estimate to the ground truth: se3, sim3 or none.
    #[arg(long, default_value = "se3")]
    pub align: Alignment,
    /// Maximum timestamp difference for association, seconds.
    #[arg(long, default_value_t = 0.01)]
    pub max_diff: f64,
    /// RPE step, in --delta-unit.
    #[arg(long, default_value_t = 1.0)]
    pub delta: f64,
    /// Unit of --delta.
    #[arg(long, value_enum, default_value_t = DeltaUnit::Frames)]
    pub delta_unit: DeltaUnit,
    /// RPE over chained pairs (0,d),(d,2d),... instead of all pairs (i, i+d).
    #[arg(long)]
    pub consecutive: bool,
    /// Write the statistics as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw the aligned trajectories (top view) and the error over time (.svg or .png).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Builds evaluation options from the command-line values.
pub fn options_from_args(args: &EvalArgs) -> anyhow::Result<EvaluationOptions> {
    let rpe_delta = match args.delta_unit {
        DeltaUnit::Frames => {
            if !(args.delta >= 1.0 && args.delta.fract() == 0.0 && args.delta < 1e9) {
                bail!(
                    "--delta must be a whole number of frames >= 1, got {}",
                    args.delta
                );
            }
            RpeDelta::Frames(args.delta as usize)
        }
        DeltaUnit::Seconds => RpeDelta::Seconds(args.delta),
    };
    Ok(EvaluationOptions {
        alignment: args.align,
        max_difference: args.max_diff,
        rpe_delta,
        rpe_all_pairs: !args.consecutive,
    })
}

/// Runs `sg-slam eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let options = options_from_args(&args)?;
    if let Some(path) = &args.plot {
        plot_format(path)?;
    }
    let groundtruth = read_tum_trajectory(&args.groundtruth)?;
    let estimate = read_tum_trajectory(&args.estimate)?;
    let evaluation = evaluate(&groundtruth, &estimate, &options).with_context(|| {
        format!(
            "evaluating {} ({} poses) against {} ({} poses), max difference {} s",
            args.estimate.display(),
            estimate.len(),
            args.groundtruth.display(),
            groundtruth.len(),
            options.max_difference
        )
    })?;
    println!(
        "ground truth: {} ({} poses)",
        args.groundtruth.display(),
        groundtruth.len()
    );
    println!(
        "estimate:     {} ({} poses)",
        args.estimate.display(),
        estimate.len()
    );
    println!(
        "alignment: {}   RPE delta: {:?}",
        options.alignment, options.rpe_delta
    );
    print!("{}", evaluation.table());
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&evaluation.summary())? + "\n";
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        plot(&evaluation, path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The plot format of `path` from its extension: `svg` or `png`, else an error.
fn plot_format(path: &Path) -> anyhow::Result<&'static str> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("svg") => Ok("svg"),
        Some("png") => Ok("png"),
        _ => bail!(
            "--plot {}: the file name must end in .svg or .png",
            path.display()
        ),
    }
}

/// Draws the plot to `path`; the backend follows the extension (`.svg`, or `.png`).
pub fn plot(evaluation: &Evaluation, path: &Path) -> anyhow::Result<()> {
    let size = (1400, 600);
    if plot_format(path)? == "svg" {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw(evaluation, &root)?;
        root.present()
            .with_context(|| format!("writing {}", path.display()))?;
    } else {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw(evaluation, &root)?;
        root.present()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Extends `[min, max]` by 5 % on each side (and to a non-zero width).
fn padded(min: f64, max: f64) -> (f64, f64) {
    let span = (max - min).max(1e-6);
    (min - 0.05 * span, max + 0.05 * span)
}

fn draw<DB: DrawingBackend>(
    evaluation: &Evaluation,
    root: &DrawingArea<DB, Shift>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let error = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plotting: {e}");
    root.fill(&WHITE).map_err(error)?;
    let (left, right) = root.split_horizontally(root.dim_in_pixel().1);

    // Top view (x-y), equal scale on both axes.
    let reference: Vec<(f64, f64)> = evaluation
        .reference
        .iter()
        .map(|p| (p.translation.x, p.translation.y))
        .collect();
    let estimate: Vec<(f64, f64)> = evaluation
        .aligned_estimate
        .iter()
        .map(|p| (p.translation.x, p.translation.y))
        .collect();
    let all = || reference.iter().chain(&estimate);
    let (x_min, x_max) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let (y_min, y_max) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let half = 0.5 * (x_max - x_min).max(y_max - y_min).max(1e-6);
    let (cx, cy) = (0.5 * (x_min + x_max), 0.5 * (y_min + y_max));
    let (x0, x1) = padded(cx - half, cx + half);
    let (y0, y1) = padded(cy - half, cy + half);
    let mut chart = ChartBuilder::on(&left)
        .caption("top view (x-y), estimate aligned", ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(error)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(error)?;
    chart
        .draw_series(LineSeries::new(
            reference.iter().copied(),
            BLACK.stroke_width(1),
        ))
        .map_err(error)?
        .label("ground truth")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(LineSeries::new(
            estimate.iter().copied(),
            BLUE.stroke_width(1),
        ))
        .map_err(error)?
        .label("estimate")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(error)?;

    // APE and RPE translation error over time.
    let t0 = evaluation.timestamps.first().copied().unwrap_or(0.0);
    let ape: Vec<(f64, f64)> = evaluation
        .timestamps
        .iter()
        .zip(&evaluation.ape_errors)
        .map(|(t, e)| (t - t0, *e))
        .collect();
    let rpe: Vec<(f64, f64)> = evaluation
        .rpe_pairs
        .iter()
        .zip(&evaluation.rpe_translation_errors)
        .map(|(&(_, j), e)| (evaluation.timestamps[j] - t0, *e))
        .collect();
    let t_max = ape.last().map(|p| p.0).unwrap_or(1.0).max(1e-6);
    let e_max = ape
        .iter()
        .chain(&rpe)
        .map(|p| p.1)
        .fold(0.0, f64::max)
        .max(1e-6)
        * 1.1;
    let mut chart = ChartBuilder::on(&right)
        .caption(
            format!(
                "translation error: APE rmse {:.4} m, RPE rmse {:.4} m",
                evaluation.ape_translation.rmse, evaluation.rpe_translation.rmse
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_max, 0.0..e_max)
        .map_err(error)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("error (m)")
        .draw()
        .map_err(error)?;
    chart
        .draw_series(LineSeries::new(ape, RED.stroke_width(1)))
        .map_err(error)?
        .label("APE")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .draw_series(LineSeries::new(rpe, GREEN.mix(0.8)))
        .map_err(error)?
        .label("RPE")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(json: Option<PathBuf>, plot: Option<PathBuf>) -> EvalArgs {
        let root = sg_testdata::require("data/trajectories");
        EvalArgs {
            groundtruth: root.join("groundtruth/fr3_walking_xyz.txt"),
            estimate: root.join("estimates/fr3_walking_xyz-dynaslam.txt"),
            align: Alignment::Se3,
            max_diff: 0.01,
            delta: 1.0,
            delta_unit: DeltaUnit::Frames,
            consecutive: false,
            json,
            plot,
        }
    }

    #[test]
    fn json_and_plots_are_written() {
        let dir = sg_testdata::scratch_dir("eval-cli");
        let json = dir.join("ate.json");
        run(args(Some(json.clone()), Some(dir.join("plot.svg")))).unwrap();
        let value: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        // expected_evo.json: evo's numbers for this pair.
        assert_eq!(value["pairs"], 757);
        assert!((value["ape_translation"]["rmse"].as_f64().unwrap() - 0.016313533).abs() < 1e-6);
        for metric in ["ape_translation", "rpe_translation", "rpe_rotation_deg"] {
            for stat in ["rmse", "mean", "median", "std", "min", "max", "sse"] {
                assert!(value[metric][stat].is_f64(), "{metric}.{stat}");
            }
        }
        let svg = std::fs::read_to_string(dir.join("plot.svg")).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("polyline"));
        run(args(None, Some(dir.join("plot.png")))).unwrap();
        let png = std::fs::read(dir.join("plot.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let err = run(args(None, Some(dir.join("plot.jpg")))).unwrap_err();
        assert!(err.to_string().contains(".svg or .png"), "{err}");
    }

    #[test]
    fn bad_arguments_are_refused() {
        let mut bad = args(None, None);
        bad.delta = 1.5;
        assert!(options_from_args(&bad)
            .unwrap_err()
            .to_string()
            .contains("whole number"));
        bad.delta_unit = DeltaUnit::Seconds;
        assert_eq!(
            options_from_args(&bad).unwrap().rpe_delta,
            RpeDelta::Seconds(1.5)
        );
        let mut missing = args(None, None);
        missing.estimate = PathBuf::from("/definitely/missing.txt");
        assert!(run(missing)
            .unwrap_err()
            .to_string()
            .contains("/definitely/missing.txt"));
    }
}
