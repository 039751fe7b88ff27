//! `sg-slam goto`: plan a path to a semantic object in a run directory's maps and, with `--sim`,
//! drive it on the simulated Mecanum base and plot it.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use sg_robot::mapio::GridPlane;
use sg_robot::mission::{goto, GotoOptions, SimOptions};
use sg_robot::Pose2;

/// How object centres are placed on the grid.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PlaneArg {
    /// The map.yaml's `grid_from_world` key when present, else `xz`.
    Auto,
    /// Grid (x, y) = world (x, z): sg-slam's camera-style world frame (y down).
    Xz,
    /// Grid (x, y) = world (x, y): z-up worlds (ROS).
    Xy,
}

/// Arguments of `sg-slam goto`.
#[derive(Debug, Args)]
pub struct GotoArgs {
    /// Run directory with objects.json (sg-semantic's file) and map.yaml (+ the map.pgm it
    /// names, ROS map_server format).
    #[arg(long)]
    pub map: PathBuf,
    /// Object to go to: a class name ("chair") or an object id.
    #[arg(long)]
    pub object: String,
    /// Drive the plan on the simulated base, report the result and plot the executed path.
    #[arg(long)]
    pub sim: bool,
    /// Start pose "x,y,theta" in the grid frame (metres, radians). Default: the first camera's
    /// pose (the world origin facing world +z, on the grid plane).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// If the start is inside an inflated obstacle (the first camera's never-observed
    /// surroundings count as obstacles), start from the nearest free cell at most this far,
    /// metres; 0 refuses a blocked start.
    #[arg(long, default_value_t = 1.0)]
    pub snap_start: f64,
    /// Distance from the object's circumscribed circle to the robot's centre at the goal, metres.
    #[arg(long, default_value_t = 0.5)]
    pub standoff: f64,
    /// Robot footprint "length x width" in metres (a rectangle centred on the robot).
    #[arg(long, default_value = "0.4x0.3")]
    pub footprint: String,
    /// How objects.json centres are placed on the grid.
    #[arg(long, value_enum, default_value_t = PlaneArg::Auto)]
    pub plane: PlaneArg,
    /// Plot file (.png or .svg); default RUN_DIR/goto_path.png.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Seed of the simulated base's slip and noise.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Largest wheel slip fraction of the simulated base.
    #[arg(long, default_value_t = 0.02)]
    pub slip: f64,
    /// Wheel speed noise of the simulated base, rad/s.
    #[arg(long, default_value_t = 0.05)]
    pub noise: f64,
}

fn numbers(text: &str, separator: char, count: usize, what: &str) -> anyhow::Result<Vec<f64>> {
    let values: Vec<f64> = text
        .split(separator)
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("{what} \"{text}\": expected {count} numbers separated by '{separator}'")
        })?;
    if values.len() != count || values.iter().any(|v| !v.is_finite()) {
        bail!("{what} \"{text}\": expected {count} finite numbers separated by '{separator}'");
    }
    Ok(values)
}

/// Runs `sg-slam goto`.
pub fn run(args: GotoArgs) -> anyhow::Result<()> {
    let start = match &args.start {
        Some(text) => {
            let v = numbers(text, ',', 3, "--start")?;
            Some(Pose2::new(v[0], v[1], v[2]))
        }
        None => None,
    };
    let footprint = numbers(&args.footprint.to_ascii_lowercase(), 'x', 2, "--footprint")?;
    let plot = args
        .plot
        .clone()
        .unwrap_or_else(|| args.map.join("goto_path.png"));
    let options = GotoOptions {
        run_dir: args.map.clone(),
        object: args.object.clone(),
        start,
        snap_start: args.snap_start,
        standoff: args.standoff,
        footprint: [footprint[0], footprint[1]],
        plane: match args.plane {
            PlaneArg::Auto => None,
            PlaneArg::Xz => Some(GridPlane::XZ),
            PlaneArg::Xy => Some(GridPlane::XY),
        },
        sim: args.sim.then_some(SimOptions {
            seed: args.seed,
            slip: args.slip,
            noise: args.noise,
        }),
        plot: Some(plot.clone()),
    };
    let report = goto(&options)?;
    let plan = &report.plan;
    println!(
        "map {}: {} x {} cells at {} m, origin ({:.3}, {:.3}); {} confirmed objects ({} unconfirmed ignored); inflation radius {:.3} m",
        args.map.display(),
        report.grid.width,
        report.grid.height,
        report.grid.resolution,
        report.grid.origin.x,
        report.grid.origin.y,
        report.object_count,
        report.unconfirmed_objects,
        report.inflation_radius
    );
    let start = report.start;
    match report.start_snapped_from {
        Some(from) => println!(
            "start: ({:.3}, {:.3}) is blocked; starting from the nearest free cell ({:.3}, {:.3}), {:.3} m away, heading {:.1} deg",
            from.x,
            from.y,
            start.x,
            start.y,
            from.distance(&start),
            start.theta.to_degrees()
        ),
        None => println!(
            "start: ({:.3}, {:.3}), heading {:.1} deg",
            start.x,
            start.y,
            start.theta.to_degrees()
        ),
    }
    println!(
        "goal: {} #{} at ({:.3}, {:.3}); stand at ({:.3}, {:.3}) facing {:.1} deg",
        plan.object.class,
        plan.object.id,
        plan.object.centre_xy[0],
        plan.object.centre_xy[1],
        plan.goal.x,
        plan.goal.y,
        plan.goal.theta.to_degrees()
    );
    println!(
        "path: {:.3} m, {} waypoints after smoothing ({} A* cells)",
        plan.length(),
        plan.path.len(),
        plan.cells.len()
    );
    for (k, (x, y)) in plan.path.iter().enumerate() {
        println!("  {k:3}: ({x:.3}, {y:.3})");
    }
    if let Some(sim) = &report.sim {
        println!(
            "sim: {} after {:.2} s; final error {:.3} m, {:.2} deg; odometry drift {:.3} m; {} colliding poses",
            if sim.arrived { "arrived" } else { "gave up" },
            sim.time,
            sim.position_error,
            sim.heading_error.to_degrees(),
            sim.odometry_drift,
            sim.colliding_poses
        );
    }
    println!("plot: {}", plot.display());
    Ok(())
}
