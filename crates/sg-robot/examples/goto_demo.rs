//! Writes a demo run directory (map.yaml + map.pgm + objects.json) and drives to the chair on the
//! simulated base, plotting the result: `cargo run -p sg-robot --example goto_demo -- OUT_DIR`.
//! The same directory works with `sg-slam goto --map OUT_DIR --object chair --start 0,0,0 --sim`.

use std::path::PathBuf;

use sg_robot::grid::{GridExt, OccupancyGrid2D, FREE, OCCUPIED, UNKNOWN};
use sg_robot::mapio::{write_map, GridPlane};
use sg_robot::mission::{goto, GotoOptions, SimOptions, UnknownPolicy};
use sg_robot::Pose2;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "goto_demo".into()),
    );
    std::fs::create_dir_all(&out)?;
    // A 7 m x 5 m flat with two rooms; grid (x, y) = world (x, z) as in sg-slam.
    let mut grid = OccupancyGrid2D::filled(0.05, [-1.0, -1.0], 140, 100, FREE)?;
    grid.fill_box(-1.0, -1.0, 6.0, -0.9, OCCUPIED);
    grid.fill_box(-1.0, 3.9, 6.0, 4.0, OCCUPIED);
    grid.fill_box(-1.0, -1.0, -0.9, 4.0, OCCUPIED);
    grid.fill_box(5.9, -1.0, 6.0, 4.0, OCCUPIED);
    grid.fill_box(2.5, -1.0, 2.6, 2.2, OCCUPIED);
    grid.fill_box(2.5, 3.1, 2.6, 4.0, OCCUPIED);
    grid.fill_box(0.5, 1.0, 1.5, 1.6, OCCUPIED); // a table
    grid.fill_box(4.3, 0.3, 4.7, 0.7, OCCUPIED); // the chair
    grid.fill_box(3.5, 2.5, 4.5, 3.5, UNKNOWN); // never observed
    write_map(&grid, &out, "map")?;
    std::fs::write(
        out.join("objects.json"),
        r#"[{"id": 1, "class": "chair", "centre": [4.5, -0.4, 0.5], "size": [0.4, 0.8, 0.4]},
            {"id": 2, "class": "dining table", "centre": [1.0, -0.7, 1.3], "size": [1.0, 0.1, 0.6]}]"#,
    )?;
    let report = goto(&GotoOptions {
        run_dir: out.clone(),
        object: "chair".into(),
        start: Some(Pose2::new(0.0, 0.0, 0.0)),
        snap_start: 0.0,
        standoff: 0.5,
        footprint: [0.4, 0.3],
        plane: Some(GridPlane::XZ),
        sim: Some(SimOptions {
            seed: 7,
            slip: 0.02,
            noise: 0.05,
        }),
        plot: Some(out.join("goto_path.png")),
        unknown: UnknownPolicy::default(),
        max_extra_standoff: 1.0,
    })?;
    println!(
        "goal {:?}, path {:.2} m, {} waypoints",
        report.plan.goal,
        report.plan.length(),
        report.plan.path.len()
    );
    if let Some(sim) = report.sim {
        println!(
            "arrived {} in {:.1} s, error {:.3} m, {} colliding poses",
            sim.arrived, sim.time, sim.position_error, sim.colliding_poses
        );
    }
    println!("plot {}", out.join("goto_path.png").display());
    Ok(())
}
