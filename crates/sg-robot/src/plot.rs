//! Plots of a plan on its grid (PNG or SVG, chosen by the file extension), with plotters.

use std::path::Path;

use plotters::prelude::*;

use crate::grid::{GridExt, InflatedGrid, ObstacleRule, OccupancyGrid2D};
use crate::kinematics::Pose2;
use crate::nav::NavPlan;

/// Errors writing a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The plotting backend failed.
    #[error("{path}: plotting failed: {message}")]
    Backend {
        /// The output file.
        path: String,
        /// The backend's message.
        message: String,
    },
    /// The extension is neither `.png` nor `.svg`.
    #[error("{0}: the plot file must end in .png or .svg")]
    Extension(String),
}

/// What to draw besides the grid.
#[derive(Debug, Clone, Copy, Default)]
pub struct PlotLayers<'a> {
    /// The inflated grid (drawn light grey where it blocks free space).
    pub inflated: Option<&'a InflatedGrid>,
    /// The plan (raw A* path thin, smoothed path thick, goal pose, object box).
    pub plan: Option<&'a NavPlan>,
    /// An executed trajectory.
    pub trajectory: Option<&'a [Pose2]>,
}

/// Draws `grid` and `layers` to `path` (`.png` or `.svg`), about `pixels` wide.
pub fn plot_plan(
    path: &Path,
    grid: &OccupancyGrid2D,
    layers: PlotLayers<'_>,
    pixels: u32,
) -> Result<(), PlotError> {
    let name = path.display().to_string();
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let width_m = grid.width as f64 * grid.resolution;
    let height_m = grid.height as f64 * grid.resolution;
    let aspect = if width_m > 0.0 {
        height_m / width_m
    } else {
        1.0
    };
    let size = (
        pixels.max(200),
        ((pixels.max(200) as f64) * aspect).round().max(200.0) as u32,
    );
    let result = match extension.as_deref() {
        Some("png") => draw(
            BitMapBackend::new(path, size).into_drawing_area(),
            grid,
            layers,
        ),
        Some("svg") => draw(
            SVGBackend::new(path, size).into_drawing_area(),
            grid,
            layers,
        ),
        _ => return Err(PlotError::Extension(name)),
    };
    result.map_err(|message| PlotError::Backend {
        path: name,
        message,
    })
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    grid: &OccupancyGrid2D,
    layers: PlotLayers<'_>,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (x0, y0) = (grid.origin.x, grid.origin.y);
    let (x1, y1) = (
        x0 + grid.width as f64 * grid.resolution,
        y0 + grid.height as f64 * grid.resolution,
    );
    let caption = match layers.plan {
        Some(plan) => format!(
            "path to {} #{} ({:.2} m)",
            plan.object.class,
            plan.object.id,
            plan.length()
        ),
        None => "occupancy grid".to_string(),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(e)?;
    let res = grid.resolution;
    let rule = ObstacleRule::default();
    let inflated_colour = RGBColor(215, 225, 240);
    let unknown_colour = RGBColor(160, 160, 160);
    let mut rects = Vec::new();
    for iy in 0..grid.height as i64 {
        for ix in 0..grid.width as i64 {
            let value = grid.value(ix, iy);
            let colour = match value {
                Some(v) if v < 0 => Some(unknown_colour),
                v if rule.is_obstacle(v) => Some(BLACK),
                _ => match layers.inflated {
                    Some(inflated) if !inflated.is_free(ix, iy) => Some(inflated_colour),
                    _ => None,
                },
            };
            if let Some(colour) = colour {
                let (cx, cy) = grid.cell_centre(ix, iy);
                rects.push(Rectangle::new(
                    [
                        (cx - res / 2.0, cy - res / 2.0),
                        (cx + res / 2.0, cy + res / 2.0),
                    ],
                    colour.filled(),
                ));
            }
        }
    }
    chart.draw_series(rects).map_err(e)?;
    if let Some(plan) = layers.plan {
        let [ox, oy] = plan.object.centre_xy;
        let [sx, sy] = plan.object.size_xy;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (ox - sx / 2.0, oy - sy / 2.0),
                    (ox + sx / 2.0, oy + sy / 2.0),
                ],
                RED.stroke_width(2),
            )))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                plan.raw_path.iter().copied(),
                RGBColor(120, 170, 255).stroke_width(1),
            ))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                plan.path.iter().copied(),
                BLUE.stroke_width(2),
            ))
            .map_err(e)?;
        let g = plan.goal;
        let arrow = 0.3;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    (g.x, g.y),
                    (g.x + arrow * g.theta.cos(), g.y + arrow * g.theta.sin()),
                ],
                GREEN.stroke_width(3),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Circle::new((g.x, g.y), 5, GREEN.filled())))
            .map_err(e)?;
    }
    if let Some(trajectory) = layers.trajectory {
        chart
            .draw_series(LineSeries::new(
                trajectory.iter().map(|p| (p.x, p.y)),
                MAGENTA.stroke_width(1),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
