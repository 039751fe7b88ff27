//! `report.html`: one self-contained page (inline SVG, no scripts, no external files) with the
//! trajectory against ground truth, the error over time, timing per stage, features kept and
//! rejected, and the object list.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use sg_geometry::trajectory::{Evaluation, Trajectory};
use sg_semantic::SemanticObject;

use super::{FrameRecord, MappingTimes, RunSummary};

mod profile;

/// What the report shows.
pub struct ReportInput<'a> {
    /// Run summary.
    pub summary: &'a RunSummary,
    /// Per-frame records.
    pub records: &'a [FrameRecord],
    /// Evaluation against ground truth, when there is one.
    pub evaluation: Option<&'a Evaluation>,
    /// The estimated trajectory (plotted alone when there is no ground truth).
    pub camera_trajectory: &'a Trajectory,
    /// Mapping stage times.
    pub mapping_times: &'a MappingTimes,
    /// Confirmed objects.
    pub objects: &'a [SemanticObject],
    /// Ground-truth objects (sg-sim `objects.json`), when known.
    pub groundtruth_objects: Option<&'a serde_json::Value>,
}

struct Series<'a> {
    name: &'a str,
    colour: &'a str,
    points: Vec<(f64, f64)>,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// An axis end label with as many decimals as the axis range needs.
fn tick(value: f64, range: f64) -> String {
    if range >= 50.0 {
        format!("{value:.0}")
    } else if range >= 1.0 {
        format!("{value:.2}")
    } else {
        format!("{value:.3}")
    }
}

/// A line plot as an inline SVG (equal axis scales when `equal` is set).
fn line_plot(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    equal: bool,
) -> String {
    let (w, h, margin) = (640.0, 360.0, 50.0);
    let all = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<figure><svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" style="background:#fff;border:1px solid #ccc">"#
    );
    if x0 > x1 {
        let _ = write!(
            svg,
            r#"<text x="20" y="40">no data</text></svg><figcaption>{}</figcaption></figure>"#,
            escape(title)
        );
        return svg;
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    let (mut sx, mut sy) = (
        (w - 2.0 * margin) / (x1 - x0),
        (h - 2.0 * margin) / (y1 - y0),
    );
    if equal {
        let s = sx.min(sy);
        sx = s;
        sy = s;
    }
    let px = |x: f64| margin + (x - x0) * sx;
    let py = |y: f64| h - margin - (y - y0) * sy;
    let _ = write!(
        svg,
        r##"<line x1="{m}" y1="{b}" x2="{r}" y2="{b}" stroke="#000"/><line x1="{m}" y1="{m}" x2="{m}" y2="{b}" stroke="#000"/>"##,
        m = margin,
        b = h - margin,
        r = w - margin
    );
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="11">{}</text><text x="{}" y="{}" font-size="11" text-anchor="end">{}</text>"#,
        margin,
        h - margin + 14.0,
        tick(x0, x1 - x0),
        px(x1),
        h - margin + 14.0,
        tick(x1, x1 - x0)
    );
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="11" text-anchor="end">{}</text><text x="{}" y="{}" font-size="11" text-anchor="end">{}</text>"#,
        margin - 3.0,
        h - margin,
        tick(y0, y1 - y0),
        margin - 3.0,
        py(y1) + 10.0,
        tick(y1, y1 - y0)
    );
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="12" text-anchor="middle">{}</text><text x="12" y="{}" font-size="12" transform="rotate(-90 12 {})" text-anchor="middle">{}</text>"#,
        w / 2.0,
        h - 12.0,
        escape(x_label),
        h / 2.0,
        h / 2.0,
        escape(y_label)
    );
    for (i, s) in series.iter().enumerate() {
        let mut d = String::new();
        for &(x, y) in s
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
        {
            let _ = write!(d, "{:.1},{:.1} ", px(x), py(y));
        }
        let _ = write!(
            svg,
            r#"<polyline fill="none" stroke="{c}" stroke-width="1.5" points="{d}"/><text x="{}" y="{}" font-size="12" fill="{c}">{}</text>"#,
            w - margin - 150.0,
            margin - 20.0 + 14.0 * i as f64,
            escape(s.name),
            c = s.colour
        );
    }
    let _ = write!(
        svg,
        "</svg><figcaption>{}</figcaption></figure>",
        escape(title)
    );
    svg
}

/// Horizontal bars, one per (label, value).
fn bar_plot(title: &str, unit: &str, bars: &[(String, f64)]) -> String {
    let (w, row) = (640.0, 24.0);
    let h = 20.0 + row * bars.len() as f64;
    let max = bars.iter().map(|b| b.1).fold(0.0f64, f64::max).max(1e-9);
    let mut svg = format!(
        r#"<figure><svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" style="background:#fff;border:1px solid #ccc">"#
    );
    for (i, (label, value)) in bars.iter().enumerate() {
        let y = 10.0 + row * i as f64;
        let len = 380.0 * value / max;
        let _ = write!(
            svg,
            r##"<text x="150" y="{}" font-size="12" text-anchor="end">{}</text><rect x="160" y="{y}" width="{len:.1}" height="{}" fill="#4a7ebb"/><text x="{}" y="{}" font-size="12">{value:.2} {unit}</text>"##,
            y + 15.0,
            escape(label),
            row - 6.0,
            165.0 + len,
            y + 15.0
        );
    }
    let _ = write!(
        svg,
        "</svg><figcaption>{}</figcaption></figure>",
        escape(title)
    );
    svg
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Writes `report.html`.
pub fn write_report(path: &Path, input: &ReportInput<'_>) -> anyhow::Result<()> {
    std::fs::write(path, render_report(input))
        .with_context(|| format!("writing {}", path.display()))
}

/// The text of `report.html`.
pub fn render_report(input: &ReportInput<'_>) -> String {
    let s = input.summary;
    let mut html = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>sg-slam run report</title>\
         <style>body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}\
         td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}figure{display:inline-block;margin:8px}</style>\
         </head><body><h1>sg-slam run report</h1>",
    );
    let _ = write!(
        html,
        "<table><tr><th>frames</th><th>tracked</th><th>keyframes</th><th>ATE RMSE (m)</th><th>objects</th>\
         <th>cloud points</th><th>octree leaves</th><th>tracking median (ms)</th><th>fps</th>\
         <th>mapping mean per keyframe (ms)</th><th>wall (s)</th><th>peak RSS (MiB)</th></tr>\
         <tr><td>{}{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
         <td>{:.2}</td><td>{:.1}</td><td>{:.2}</td><td>{:.1}</td><td>{}</td></tr></table>",
        s.frames,
        if s.stopped_early { " (stopped early)" } else { "" },
        s.tracked,
        s.keyframes,
        s.ate_rmse.map_or("n/a".to_string(), |a| format!("{a:.4}")),
        s.objects,
        s.cloud_points,
        s.octree_leaves,
        s.tracking_median_ms,
        s.fps,
        s.mapping_mean_ms,
        s.wall_s,
        s.peak_rss_mib.map_or("n/a".to_string(), |m| format!("{m:.0}")),
    );
    let r = &s.rejection;
    let d = &s.detection;
    let _ = write!(
        html,
        "<p>Rejection mode <b>{}</b>, detector <b>{}</b> ({} frames detected, {} failed, {} timed out, \
         {} dropped, {} skipped). Keypoints before rejection {}, after {}, rejected as dynamic {}; \
         mean F inliers {:.1}; fallbacks: {} no previous frame, {} F not fitted, {} too few survivors.</p>",
        escape(&r.mode),
        escape(&d.detector),
        d.completed,
        d.failed,
        d.timed_out,
        d.dropped,
        d.skipped,
        r.keypoints_before,
        r.keypoints_after,
        r.dynamic,
        r.mean_fundamental_inliers,
        r.no_previous_frame,
        r.fit_fallbacks,
        r.survivor_fallbacks,
    );
    let c = &s.cpu;
    let show = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.1}"));
    let _ = write!(
        html,
        "<p>CPU time per frame (ms, independent of other load on the machine): whole process {}, \
         tracking thread {}, detection thread {}, mapping thread {}. Real time at 30 fps on 2 cores \
         needs at most 33 ms on the busiest thread and 67 ms for the whole process.</p>",
        show(c.process_ms_per_frame),
        show(c.tracking_ms_per_frame),
        show(c.detection_ms_per_frame),
        show(c.mapping_ms_per_frame),
    );
    html.push_str("<h2>Trajectory</h2>");
    match input.evaluation {
        Some(e) => {
            // The two axes along which the ground truth extends most (the view that shows the
            // motion, whatever the ground truth's world frame is).
            let extent = |axis: usize| {
                let values = e.reference.iter().map(|p| p.translation.vector[axis]);
                let (lo, hi) =
                    values.fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
                hi - lo
            };
            let mut axes = [0usize, 1, 2];
            axes.sort_by(|a, b| extent(*b).total_cmp(&extent(*a)));
            let (a, b) = (axes[0].min(axes[1]), axes[0].max(axes[1]));
            let names = ["x", "y", "z"];
            let view = |poses: &[nalgebra::Isometry3<f64>]| {
                poses
                    .iter()
                    .map(|p| (p.translation.vector[a], p.translation.vector[b]))
                    .collect::<Vec<_>>()
            };
            html.push_str(&line_plot(
                &format!(
                    "Ground truth and the SE(3)-aligned estimate, ({}, {}) plane of the ground truth",
                    names[a], names[b]
                ),
                &format!("{} (m)", names[a]),
                &format!("{} (m)", names[b]),
                &[
                    Series {
                        name: "ground truth",
                        colour: "#222",
                        points: view(&e.reference),
                    },
                    Series {
                        name: "estimate",
                        colour: "#d33",
                        points: view(&e.aligned_estimate),
                    },
                ],
                true,
            ));
            let t0 = e.timestamps.first().copied().unwrap_or(0.0);
            html.push_str(&line_plot(
                "Absolute trajectory error over time",
                "time (s)",
                "APE (m)",
                &[Series {
                    name: "APE translation",
                    colour: "#d33",
                    points: e
                        .timestamps
                        .iter()
                        .zip(&e.ape_errors)
                        .map(|(t, a)| (t - t0, *a))
                        .collect(),
                }],
                false,
            ));
        }
        None => {
            html.push_str(&line_plot(
                "Top view (x, z) of the estimate (no ground truth)",
                "x (m)",
                "z (m)",
                &[Series {
                    name: "estimate",
                    colour: "#d33",
                    points: input
                        .camera_trajectory
                        .poses
                        .iter()
                        .map(|p| (p.pose.translation.x, p.pose.translation.z))
                        .collect(),
                }],
                true,
            ));
        }
    }
    html.push_str("<h2>Timing</h2>");
    let ms = |f: &dyn Fn(&FrameRecord) -> std::time::Duration| {
        median(
            input
                .records
                .iter()
                .map(|r| f(r).as_secs_f64() * 1e3)
                .collect(),
        )
    };
    let kf = s.keyframes.max(1) as f64;
    let mt = input.mapping_times;
    html.push_str(&bar_plot(
        "Median per frame (tracking thread) and mean per keyframe (mapping thread)",
        "ms",
        &[
            ("ORB extraction".into(), ms(&|r| r.report.times.orb)),
            ("detector wait".into(), ms(&|r| r.detection_wait)),
            ("rejection".into(), ms(&|r| r.rejection.time)),
            ("  of which LK".into(), ms(&|r| r.rejection.lk_time)),
            (
                "  of which classify".into(),
                ms(&|r| r.rejection.classify_time),
            ),
            ("matching".into(), ms(&|r| r.report.times.matching)),
            ("pose".into(), ms(&|r| r.report.times.pose)),
            ("local map".into(), ms(&|r| r.report.times.local_map)),
            ("keyframe".into(), ms(&|r| r.report.times.keyframe)),
            ("tracking total".into(), ms(&|r| r.report.times.total)),
            ("map: cloud".into(), mt.cloud.as_secs_f64() * 1e3 / kf),
            ("map: voxel+SOR".into(), mt.filter.as_secs_f64() * 1e3 / kf),
            ("map: octree".into(), mt.octree.as_secs_f64() * 1e3 / kf),
            ("map: semantic".into(), mt.semantic.as_secs_f64() * 1e3 / kf),
            (
                "map: loop correction".into(),
                mt.loop_correction.as_secs_f64() * 1e3 / kf,
            ),
        ],
    ));
    html.push_str(&profile::profile_section(
        input.records,
        input.mapping_times,
        s.keyframes,
    ));
    html.push_str("<h2>Features kept and rejected</h2>");
    html.push_str(&line_plot(
        "Keypoints per frame",
        "frame",
        "keypoints",
        &[
            Series {
                name: "kept",
                colour: "#2a2",
                points: input
                    .records
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (i as f64, r.rejection.keypoints_after as f64))
                    .collect(),
            },
            Series {
                name: "rejected (dynamic)",
                colour: "#d33",
                points: input
                    .records
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (i as f64, r.rejection.dynamic as f64))
                    .collect(),
            },
        ],
        false,
    ));
    html.push_str("<h2>Memory</h2>");
    html.push_str(&line_plot(
        "Resident set size over the run",
        "frame",
        "RSS (MiB)",
        &[Series {
            name: "RSS",
            colour: "#4a7ebb",
            points: s
                .memory
                .iter()
                .map(|m| (m.frame as f64, m.rss_mib))
                .collect(),
        }],
        false,
    ));
    html.push_str("<h2>Objects</h2><table><tr><th>id</th><th>class</th><th>centre (m)</th><th>size (m)</th><th>observations</th></tr>");
    for o in input.objects {
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{:.3}, {:.3}, {:.3}</td><td>{:.3}, {:.3}, {:.3}</td><td>{}</td></tr>",
            o.id,
            escape(&o.class),
            o.centre[0],
            o.centre[1],
            o.centre[2],
            o.size[0],
            o.size[1],
            o.size[2],
            o.observations
        );
    }
    html.push_str("</table>");
    if let Some(gt) = input.groundtruth_objects {
        html.push_str(
            "<h3>Ground-truth objects</h3><table><tr><th>class</th><th>centre (m)</th></tr>",
        );
        for o in super::groundtruth_object_list(gt) {
            let _ = write!(
                html,
                "<tr><td>{}</td><td>{:.3}, {:.3}, {:.3}</td></tr>",
                escape(&o.0),
                o.1[0],
                o.1[1],
                o.1[2]
            );
        }
        html.push_str("</table>");
    }
    html.push_str("</body></html>\n");
    html
}
