//! The per-stage profile of `report.html`: for each thread, a stacked bar per frame (frames
//! averaged in groups when there are more than [`MAX_COLUMNS`]) of the time of each stage the
//! run records, and for the mapping thread the mean per keyframe of each of its stages.
//!
//! The stage times are spans measured on the stage's own thread (`Instant`), so on a loaded
//! machine they include time the thread waited for a core; the whole threads' CPU time is the
//! summary's `cpu` block.

use std::fmt::Write as _;
use std::time::Duration;

use super::{escape, FrameRecord, MappingTimes};

/// Most bars drawn per chart; longer runs are averaged over groups of consecutive frames.
pub const MAX_COLUMNS: usize = 400;

/// One stacked segment kind: its name, colour and its time in a frame.
struct Stage<'a> {
    name: &'a str,
    colour: &'a str,
    time: &'a dyn Fn(&FrameRecord) -> Duration,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The tracking thread's stages; "other" is the rest of the frame's `times.total`.
fn tracking_stages() -> Vec<Stage<'static>> {
    vec![
        Stage {
            name: "ORB extraction",
            colour: "#4a7ebb",
            time: &|r| r.report.times.orb,
        },
        Stage {
            name: "rejection",
            colour: "#d33",
            time: &|r| r.rejection.time,
        },
        Stage {
            name: "detector wait",
            colour: "#bbb",
            time: &|r| r.detection_wait,
        },
        Stage {
            name: "flow prior",
            colour: "#a6d",
            time: &|r| r.report.times.flow_prior,
        },
        Stage {
            name: "matching",
            colour: "#e90",
            time: &|r| r.report.times.matching,
        },
        Stage {
            name: "pose",
            colour: "#2a2",
            time: &|r| r.report.times.pose,
        },
        Stage {
            name: "local map",
            colour: "#0aa",
            time: &|r| r.report.times.local_map,
        },
        Stage {
            name: "keyframe",
            colour: "#886",
            time: &|r| r.report.times.keyframe,
        },
    ]
}

/// The other threads' per-frame stages: the flow thread's LK (when it ran alongside
/// extraction) and the detector.
fn helper_stages() -> Vec<Stage<'static>> {
    vec![
        Stage {
            name: "LK on the flow thread",
            colour: "#f7a",
            time: &|r| {
                if r.rejection.lk_overlapped {
                    r.rejection.lk_time
                } else {
                    Duration::ZERO
                }
            },
        },
        Stage {
            name: "detector (its thread)",
            colour: "#555",
            time: &|r| r.detector_time,
        },
    ]
}

/// Per column: the first record index and the mean of each of `times` (ms), then, with
/// `total`, the mean of the total not covered by `times`.
fn columns<T>(
    records: &[T],
    times: &[&dyn Fn(&T) -> Duration],
    total: Option<&dyn Fn(&T) -> Duration>,
) -> Vec<(usize, Vec<f64>)> {
    let group = records.len().div_ceil(MAX_COLUMNS).max(1);
    records
        .chunks(group)
        .enumerate()
        .map(|(i, chunk)| {
            let n = chunk.len() as f64;
            let mut means = vec![0.0; times.len() + usize::from(total.is_some())];
            for r in chunk {
                let mut covered = 0.0;
                for (mean, time) in means.iter_mut().zip(times) {
                    let t = ms(time(r));
                    covered += t;
                    *mean += t / n;
                }
                if let Some(total) = total {
                    means[times.len()] += (ms(total(r)) - covered).max(0.0) / n;
                }
            }
            (i * group, means)
        })
        .collect()
}

/// A stacked bar chart: one bar per column, segments bottom-up in `names` order.
fn stacked_plot(
    title: &str,
    names: &[(&str, &str)],
    columns: &[(usize, Vec<f64>)],
    (first, last): (&str, &str),
) -> String {
    let (w, h, left, bottom, top) = (900.0, 320.0, 50.0, 30.0, 20.0 + 14.0 * names.len() as f64);
    let mut svg = format!(
        r#"<figure><svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" style="background:#fff;border:1px solid #ccc">"#
    );
    let max = columns
        .iter()
        .map(|(_, v)| v.iter().sum::<f64>())
        .fold(0.0f64, f64::max);
    if columns.is_empty() || max <= 0.0 {
        let _ = write!(
            svg,
            r#"<text x="20" y="40">no data</text></svg><figcaption>{}</figcaption></figure>"#,
            escape(title)
        );
        return svg;
    }
    let plot_h = h - bottom - top;
    let bar = (w - left - 10.0) / columns.len() as f64;
    let y_of = |ms: f64| h - bottom - plot_h * ms / max;
    for (i, (_, values)) in columns.iter().enumerate() {
        let x = left + bar * i as f64;
        let mut base = 0.0;
        for (value, (_, colour)) in values.iter().zip(names) {
            if *value > 0.0 {
                let _ = write!(
                    svg,
                    r#"<rect x="{x:.1}" y="{:.1}" width="{:.2}" height="{:.2}" fill="{colour}"/>"#,
                    y_of(base + value),
                    bar.max(0.5),
                    plot_h * value / max
                );
            }
            base += value;
        }
    }
    let _ = write!(
        svg,
        r##"<line x1="{left}" y1="{b}" x2="{r}" y2="{b}" stroke="#000"/><line x1="{left}" y1="{top}" x2="{left}" y2="{b}" stroke="#000"/><text x="{}" y="{}" font-size="11" text-anchor="end">{max:.1} ms</text><text x="{}" y="{}" font-size="11" text-anchor="end">0</text><text x="{left}" y="{}" font-size="11">{}</text><text x="{r}" y="{}" font-size="11" text-anchor="end">{}</text>"##,
        left - 3.0,
        top + 10.0,
        left - 3.0,
        h - bottom,
        h - bottom + 14.0,
        escape(first),
        h - bottom + 14.0,
        escape(last),
        b = h - bottom,
        r = w - 10.0,
    );
    for (i, (name, colour)) in names.iter().enumerate() {
        let y = 14.0 + 14.0 * i as f64;
        let _ = write!(
            svg,
            r#"<rect x="{left}" y="{}" width="10" height="10" fill="{colour}"/><text x="{}" y="{y}" font-size="12">{}</text>"#,
            y - 9.0,
            left + 14.0,
            escape(name)
        );
    }
    let _ = write!(
        svg,
        "</svg><figcaption>{}</figcaption></figure>",
        escape(title)
    );
    svg
}

/// The profile section: the tracking thread per frame, the flow and detector threads per
/// frame, and the mapping thread's mean per keyframe.
pub fn profile_section(records: &[FrameRecord], mapping: &MappingTimes, keyframes: u64) -> String {
    let mut html = String::from(
        "<h2>Where the time goes</h2><p>Time of each stage on its thread, per frame \
         (stacked; consecutive frames averaged when the run is long). Stage times are measured \
         on the stage's thread, so under load they include waits for a core; the CPU time of \
         each whole thread is in the CPU line above.</p>",
    );
    let last = format!("frame {}", records.len().saturating_sub(1));
    let frames = ("frame 0", last.as_str());
    let tracking = tracking_stages();
    let mut names: Vec<(&str, &str)> = tracking.iter().map(|s| (s.name, s.colour)).collect();
    names.push(("other (rest of the frame)", "#eee"));
    html.push_str(&stacked_plot(
        "Tracking thread, per frame (ms)",
        &names,
        &columns(
            records,
            &tracking.iter().map(|s| s.time).collect::<Vec<_>>(),
            Some(&|r: &FrameRecord| r.report.times.total),
        ),
        frames,
    ));
    let helpers = helper_stages();
    let names: Vec<(&str, &str)> = helpers.iter().map(|s| (s.name, s.colour)).collect();
    html.push_str(&stacked_plot(
        "Flow and detector threads, per frame (ms)",
        &names,
        &columns(
            records,
            &helpers.iter().map(|s| s.time).collect::<Vec<_>>(),
            None,
        ),
        frames,
    ));
    let kf = keyframes.max(1) as f64;
    let mapping_stages = [
        ("cloud", "#4a7ebb", mapping.cloud),
        ("voxel + SOR", "#d33", mapping.filter),
        ("octree", "#2a2", mapping.octree),
        ("semantic", "#e90", mapping.semantic),
        ("loop correction", "#a6d", mapping.loop_correction),
    ];
    let names: Vec<(&str, &str)> = mapping_stages.iter().map(|s| (s.0, s.1)).collect();
    let means = vec![(0, mapping_stages.iter().map(|s| ms(s.2) / kf).collect())];
    html.push_str(&stacked_plot(
        &format!("Mapping thread, mean per keyframe over {keyframes} keyframes (ms)"),
        &names,
        &means,
        ("all keyframes", ""),
    ));
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_average_groups_and_fill_the_rest_of_the_total() {
        // (stage, total) per record.
        let record = |stage_ms: u64, total_ms: u64| {
            (
                Duration::from_millis(stage_ms),
                Duration::from_millis(total_ms),
            )
        };
        let stage: &dyn Fn(&(Duration, Duration)) -> Duration = &|r| r.0;
        let total: &dyn Fn(&(Duration, Duration)) -> Duration = &|r| r.1;
        // Two frames, one column each: the stage and the rest of the total (never negative).
        let c = columns(&[record(4, 10), record(6, 5)], &[stage], Some(total));
        assert_eq!(c, vec![(0, vec![4.0, 6.0]), (1, vec![6.0, 0.0])]);
        assert_eq!(
            columns(&[record(4, 10)], &[stage], None),
            vec![(0, vec![4.0])]
        );
        // More frames than columns: groups of ceil(n / MAX_COLUMNS) frames, averaged.
        let many: Vec<_> = (0..2 * MAX_COLUMNS as u64 + 1)
            .map(|i| record(i % 3, 3))
            .collect();
        let c = columns(&many, &[stage], Some(total));
        assert_eq!(c.len(), many.len().div_ceil(3));
        // Frames 0, 1, 2: stages 0, 1, 2 ms of 3 ms totals.
        assert_eq!(c[0].0, 0);
        assert!((c[0].1[0] - 1.0).abs() < 1e-12 && (c[0].1[1] - 2.0).abs() < 1e-12);
        assert_eq!(c[1].0, 3);
        assert!(c.len() <= MAX_COLUMNS);
    }

    #[test]
    fn stacked_plot_draws_one_rect_per_non_zero_segment() {
        let svg = stacked_plot(
            "t",
            &[("a", "#111"), ("b", "#222")],
            &[(0, vec![1.0, 2.0]), (1, vec![0.0, 3.0])],
            ("frame 0", "frame 1"),
        );
        assert_eq!(
            svg.matches(r##"fill="#111"/>"##).count(),
            1 + 1,
            "one bar and the legend"
        );
        assert_eq!(svg.matches(r##"fill="#222"/>"##).count(), 2 + 1);
        assert!(
            svg.contains("3.0 ms"),
            "the axis maximum is the tallest stack"
        );
        assert!(svg.contains(">frame 1</text>"));
        assert!(stacked_plot("t", &[("a", "#111")], &[], ("", "")).contains("no data"));
    }
}
