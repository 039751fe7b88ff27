//! `sg-slam goto`: plan a path to a semantic object in a run directory's maps and, with `--sim`,
//! drive it on the simulated Mecanum base and plot it.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use sg_robot::mapio::GridPlane;
use sg_robot::mission::{goto, GotoError, GotoOptions, SimOptions, UnknownPolicy};
use sg_robot::nav::PlanError;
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

/// How unknown cells are planned through.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum UnknownArg {
    /// Known free cells first; when no such path reaches the object, unknown cells are free.
    Fallback,
    /// Unknown cells are obstacles.
    Obstacle,
    /// Unknown cells are free (move_base's `allow_unknown`).
    Free,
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
    /// When no cell at --standoff is free (an object on a desk), approach at a standoff up to
    /// this much wider, metres (0: never; an object in a closed cupboard would otherwise be
    /// "reached" in front of the cupboard).
    #[arg(long, default_value_t = 0.0)]
    pub max_extra_standoff: f64,
    /// Planning through cells the map never observed (the path's unknown share is reported).
    #[arg(long, value_enum, default_value_t = UnknownArg::Fallback)]
    pub unknown: UnknownArg,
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
    /// Drive the plan on a real base over ROS 1 (feature `ros1`; `ROS_MASTER_URI` as usual):
    /// `geometry_msgs/Twist` commands on `--cmd-vel-topic`, `nav_msgs/Odometry` from
    /// `--odom-topic`. The base's odometry when driving starts is taken as the start pose.
    #[arg(long, conflicts_with_all = ["sim", "ros2"])]
    pub ros1: bool,
    /// Drive the plan on a real base over ROS 2 (feature `ros2`, DDS domain `--domain-id`),
    /// with the topics of `--ros1`.
    #[arg(long, conflicts_with = "sim")]
    pub ros2: bool,
    /// DDS domain of `--ros2`.
    #[arg(long, default_value_t = 0)]
    pub domain_id: u16,
    /// Robot command topic of `--ros1` / `--ros2`.
    #[arg(long, default_value = "/cmd_vel")]
    pub cmd_vel_topic: String,
    /// Odometry topic of `--ros1` / `--ros2`.
    #[arg(long, default_value = "/odom")]
    pub odom_topic: String,
    /// ROS node name of `--ros1` / `--ros2`.
    #[arg(long, default_value = "sg_slam_goto")]
    pub node_name: String,
    /// Give up driving after this many seconds.
    #[arg(long, default_value_t = 120.0)]
    pub drive_timeout: f64,
}

/// What driving a plan on a live base did.
#[cfg_attr(not(any(feature = "ros1", feature = "ros2")), allow(dead_code))]
#[derive(Debug, Clone)]
pub struct LiveDrive {
    /// The follower reported arrival.
    pub arrived: bool,
    /// Seconds spent driving.
    pub seconds: f64,
    /// The last pose from odometry, in the grid frame.
    pub end: Pose2,
    /// Odometry messages the base rejected (malformed, non-finite).
    pub rejected_odometry: u64,
}

/// Drives `plan` from `start` on a live `base` in real time (50 Hz control): the pose is the
/// base's odometry, relative to its odometry when driving starts, placed at `start`.
#[cfg_attr(not(any(feature = "ros1", feature = "ros2")), allow(dead_code))]
pub fn drive_live<B>(
    base: &mut B,
    plan: &sg_robot::nav::NavPlan,
    start: Pose2,
    timeout_s: f64,
) -> anyhow::Result<LiveDrive>
where
    B: sg_robot::base::Base,
    B::Error: std::error::Error + Send + Sync + 'static,
{
    use sg_robot::nav::{follow_path, DriveConfig, FollowerConfig, PathFollower};
    let first = base.odometry().context("the base's first odometry")?;
    let grid_from_odometry = start.to_isometry() * first.pose.to_isometry().inverse();
    let to_grid = |pose: Pose2| {
        let p = grid_from_odometry * pose.to_isometry();
        Pose2::new(p.translation.x, p.translation.y, p.rotation.angle())
    };
    let mut follower = PathFollower::new(&plan.path, plan.goal, FollowerConfig::default());
    let dt = 0.02;
    let config = DriveConfig {
        dt,
        max_steps: (timeout_s / dt).ceil().max(1.0) as usize,
    };
    let started = std::time::Instant::now();
    let mut next = started;
    let report = follow_path(
        base,
        &mut follower,
        &config,
        |b| b.odometry().map(|o| to_grid(o.pose)),
        |_, dt| {
            next += std::time::Duration::from_secs_f64(dt);
            std::thread::sleep(next.saturating_duration_since(std::time::Instant::now()));
        },
    )
    .context("driving the plan")?;
    let end = match report.trajectory.last() {
        Some(p) => *p,
        None => to_grid(base.odometry()?.pose),
    };
    Ok(LiveDrive {
        arrived: report.arrived,
        seconds: started.elapsed().as_secs_f64(),
        end,
        rejected_odometry: base.status()?.rejected_frames,
    })
}

#[cfg(feature = "ros1")]
fn drive_ros1(
    args: &GotoArgs,
    plan: &sg_robot::nav::NavPlan,
    start: Pose2,
) -> anyhow::Result<LiveDrive> {
    sg_ros::ros1_node::init(&args.node_name)?;
    let mut base = sg_ros::ros1_node::ros1_base(
        &args.cmd_vel_topic,
        &args.odom_topic,
        sg_ros::base::RosBaseConfig::default(),
    )?;
    wait_for_driver(args, || base.transport().command_subscribers())?;
    drive_live(&mut base, plan, start, args.drive_timeout)
}

/// Commands sent before the base's driver is connected would be lost: waits up to 10 s for
/// a subscriber on the command topic.
#[cfg(feature = "ros1")]
fn wait_for_driver(args: &GotoArgs, subscribers: impl Fn() -> usize) -> anyhow::Result<()> {
    let waited = std::time::Instant::now();
    while subscribers() == 0 && waited.elapsed().as_secs() < 10 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    if subscribers() == 0 {
        bail!(
            "no subscriber on {} after 10 s: is the base's driver running?",
            args.cmd_vel_topic
        );
    }
    Ok(())
}

#[cfg(feature = "ros2")]
fn drive_ros2(
    args: &GotoArgs,
    plan: &sg_robot::nav::NavPlan,
    start: Pose2,
) -> anyhow::Result<LiveDrive> {
    let mut base = sg_ros::ros2_node::ros2_base(
        args.domain_id,
        &args.node_name,
        &args.cmd_vel_topic,
        &args.odom_topic,
        sg_ros::base::RosBaseConfig::default(),
    )?;
    // ros2-client counts matched subscriptions only for a spinning node; DDS matches the
    // driver's command reader during discovery (its odometry arriving shows the base is
    // there), and a command lost before that is repeated by the next control period.
    drive_live(&mut base, plan, start, args.drive_timeout)
}

#[cfg(not(feature = "ros2"))]
fn drive_ros2(
    _args: &GotoArgs,
    _plan: &sg_robot::nav::NavPlan,
    _start: Pose2,
) -> anyhow::Result<LiveDrive> {
    bail!("--ros2: this sg-slam was built without the `ros2` feature (cargo build --features ros2)")
}

#[cfg(not(feature = "ros1"))]
fn drive_ros1(
    _args: &GotoArgs,
    _plan: &sg_robot::nav::NavPlan,
    _start: Pose2,
) -> anyhow::Result<LiveDrive> {
    bail!("--ros1: this sg-slam was built without the `ros1` feature (cargo build --features ros1)")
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
        unknown: match args.unknown {
            UnknownArg::Fallback => UnknownPolicy::Fallback,
            UnknownArg::Obstacle => UnknownPolicy::Obstacle,
            UnknownArg::Free => UnknownPolicy::Free,
        },
        max_extra_standoff: args.max_extra_standoff,
    };
    let report = match goto(&options) {
        Err(GotoError::Plan(PlanError::NoPath { query, reasons })) => {
            let why: Vec<String> = reasons
                .iter()
                .map(|(id, r)| format!("object {id}: {}", r.explain()))
                .collect();
            let hint = if args.max_extra_standoff == 0.0
                && reasons
                    .iter()
                    .any(|(_, r)| *r == sg_robot::nav::NoPathReason::NoFreeStandoff)
            {
                " (--max-extra-standoff 1.0 approaches from farther, e.g. in front of the desk \
                 an object stands on)"
            } else {
                ""
            };
            bail!("no path to {query}: {}{hint}", why.join("; "))
        }
        other => other?,
    };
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
        "goal: {} #{} at ({:.3}, {:.3}); stand at ({:.3}, {:.3}) facing {:.1} deg, standoff {:.2} m",
        plan.object.class,
        plan.object.id,
        plan.object.centre_xy[0],
        plan.object.centre_xy[1],
        plan.goal.x,
        plan.goal.y,
        plan.goal.theta.to_degrees(),
        report.standoff
    );
    println!(
        "path: {:.3} m, {} waypoints after smoothing ({} A* cells); unknown cells {} ({:.1}% of the path)",
        plan.length(),
        plan.path.len(),
        plan.cells.len(),
        if report.unknown_allowed { "allowed" } else { "avoided" },
        100.0 * report.unknown_share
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
    if args.ros1 || args.ros2 {
        let (name, live) = if args.ros1 {
            ("ros1", drive_ros1(&args, plan, start)?)
        } else {
            ("ros2", drive_ros2(&args, plan, start)?)
        };
        println!(
            "{name} base: {} after {:.2} s; odometry end ({:.3}, {:.3}, {:.1} deg): {:.3} m and \
             {:.2} deg from the goal; {} odometry messages rejected",
            if live.arrived { "arrived" } else { "gave up" },
            live.seconds,
            live.end.x,
            live.end.y,
            live.end.theta.to_degrees(),
            live.end.distance(&plan.goal),
            sg_robot::kinematics::wrap_angle(live.end.theta - plan.goal.theta).to_degrees(),
            live.rejected_odometry
        );
        if !live.arrived {
            bail!(
                "the base did not reach the goal within {} s",
                args.drive_timeout
            );
        }
    }
    println!("plot: {}", plot.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    //! [`drive_live`] in real time on a [`sg_ros::base::RosBase`] whose other end is a
    //! holonomic robot on its own thread (no middleware: the messages are the ROS 1 bytes):
    //! it integrates the commands it receives at 100 Hz and publishes `nav_msgs/Odometry` at
    //! 50 Hz in an odometry frame of its own (it did not start at the grid's origin).

    use std::sync::mpsc::channel;
    use std::time::{Duration, Instant};

    use sg_robot::nav::NavPlan;
    use sg_robot::{Pose2, Twist};
    use sg_ros::base::{RawOdometry, RosBase, RosBaseConfig};
    use sg_ros::msg::{self, Header, Message, Quaternion, Time, Vector3};
    use sg_ros::node::Encoding;

    use super::drive_live;

    #[test]
    fn a_plan_is_driven_on_a_live_base_through_its_odometry() {
        let (command_sender, commands) = channel::<msg::Twist>();
        let (odometry_sender, odometry) = channel::<RawOdometry>();
        let odometry_start = Pose2::new(5.0, -3.0, 1.0);
        let robot = std::thread::spawn(move || {
            let (mut pose, mut twist) = (odometry_start, Twist::default());
            let started = Instant::now();
            let mut step = 0u64;
            while started.elapsed() < Duration::from_secs(40) {
                while let Ok(m) = commands.try_recv() {
                    twist = Twist::new(m.linear.x, m.linear.y, m.angular.z);
                }
                pose = pose.integrate(twist, 0.01);
                if step % 2 == 0 {
                    let m = msg::Odometry {
                        header: Header::new(Time::from_secs_f64(step as f64 * 0.01), "odom"),
                        child_frame_id: "base_link".into(),
                        pose: msg::Pose {
                            position: Vector3::new(pose.x, pose.y, 0.0),
                            orientation: Quaternion {
                                x: 0.0,
                                y: 0.0,
                                z: (pose.theta / 2.0).sin(),
                                w: (pose.theta / 2.0).cos(),
                            },
                        },
                        ..Default::default()
                    };
                    let raw = RawOdometry {
                        encoding: Encoding::Ros1,
                        bytes: m.to_ros1(),
                    };
                    if odometry_sender.send(raw).is_err() {
                        break;
                    }
                }
                step += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            pose
        });
        let mut base = RosBase::new(
            move |t: &msg::Twist| {
                command_sender
                    .send(*t)
                    .map_err(|_| sg_ros::RosError::Config("robot gone".into()))
            },
            odometry,
            RosBaseConfig::default(),
        );
        // An L-shaped path in the grid frame and a goal heading.
        let start = Pose2::new(0.5, 0.5, 0.0);
        let goal = Pose2::new(1.3, 1.1, 1.2);
        let plan = NavPlan {
            object: sg_robot::nav::NavGoalObject {
                id: 1,
                class: "chair".into(),
                centre_xy: [1.8, 1.6],
                size_xy: [0.4, 0.4],
            },
            goal,
            cells: Vec::new(),
            raw_path: vec![(0.5, 0.5), (1.3, 0.5), (1.3, 1.1)],
            path: vec![(0.5, 0.5), (1.3, 0.5), (1.3, 1.1)],
            cost: 1.4,
        };
        let live = drive_live(&mut base, &plan, start, 30.0).expect("drives");
        drop(base);
        let robot_end = robot.join().expect("robot thread");
        println!("{live:?}; robot at {robot_end:?} in its odometry frame");
        assert!(live.arrived, "{live:?}");
        assert_eq!(live.rejected_odometry, 0);
        // The robot's own end pose, placed in the grid through where it was when driving
        // began (the odometry start, the grid start): at the goal within the follower's
        // tolerances plus one control period of motion.
        let grid_from_odometry = start.to_isometry() * odometry_start.to_isometry().inverse();
        let end = grid_from_odometry * robot_end.to_isometry();
        let (x, y, theta) = (end.translation.x, end.translation.y, end.rotation.angle());
        let position_error = ((x - goal.x).powi(2) + (y - goal.y).powi(2)).sqrt();
        let heading_error = sg_robot::kinematics::wrap_angle(theta - goal.theta).abs();
        let tolerances = sg_robot::nav::FollowerConfig::default();
        assert!(
            position_error <= tolerances.goal_tolerance + 0.02,
            "{position_error}"
        );
        assert!(
            heading_error <= tolerances.heading_tolerance + 0.05,
            "{heading_error}"
        );
    }
}
