//! Kinematics against rigid-body truth, saturation direction, and exact odometry round trips.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::kinematics::{
    wrap_angle, MecanumGeometry, OdometryIntegrator, Pose2, Twist, WheelSpeeds,
};

fn geometries() -> Vec<MecanumGeometry> {
    vec![
        MecanumGeometry::default(),
        MecanumGeometry::new(0.0325, 0.08, 0.095),
        MecanumGeometry::new(0.1, 0.3, 0.25),
    ]
}

fn random_twist(rng: &mut ChaCha8Rng) -> Twist {
    Twist::new(
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        rng.random_range(-4.0..4.0),
    )
}

#[test]
fn twist_wheels_twist_round_trip_is_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for geometry in geometries() {
        for _ in 0..10_000 {
            let twist = random_twist(&mut rng);
            let back = geometry.twist(geometry.wheel_speeds(twist));
            assert!((back.vx - twist.vx).abs() <= 1e-12, "{twist:?} -> {back:?}");
            assert!((back.vy - twist.vy).abs() <= 1e-12, "{twist:?} -> {back:?}");
            assert!((back.wz - twist.wz).abs() <= 1e-12, "{twist:?} -> {back:?}");
        }
    }
}

#[test]
fn wheels_twist_wheels_round_trip_is_exact_for_consistent_wheels() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for geometry in geometries() {
        for _ in 0..10_000 {
            let wheels = geometry.wheel_speeds(random_twist(&mut rng));
            let back = geometry.wheel_speeds(geometry.twist(wheels));
            for (a, b) in wheels.to_array().iter().zip(back.to_array()) {
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                    "{wheels:?} -> {back:?}"
                );
            }
        }
    }
}

/// Independent truth: each wheel's contact point moves with the rigid body, `u = v + w x p`; the
/// wheel rolls along body x and its free rollers allow motion along the roller axis `a`, so the
/// rolling speed is `w r = u_x - u_y a_x / a_y`. X-pattern roller axes seen from above: front-left
/// and rear-right along (1, 1), front-right and rear-left along (1, -1).
#[test]
fn inverse_kinematics_matches_rigid_body_contact_velocities() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for g in geometries() {
        let (lx, ly, r) = (g.half_wheelbase, g.half_track, g.wheel_radius);
        let wheels = [
            ((lx, ly), (1.0, 1.0)),
            ((lx, -ly), (1.0, -1.0)),
            ((-lx, ly), (1.0, -1.0)),
            ((-lx, -ly), (1.0, 1.0)),
        ];
        for _ in 0..1000 {
            let t = random_twist(&mut rng);
            let speeds = g.wheel_speeds(t).to_array();
            for (k, ((px, py), (ax, ay))) in wheels.iter().enumerate() {
                let ux = t.vx - t.wz * py;
                let uy = t.vy + t.wz * px;
                let expected = (ux - uy * ax / ay) / r;
                assert!(
                    (speeds[k] - expected).abs() < 1e-12,
                    "wheel {k}: {} vs {expected}",
                    speeds[k]
                );
            }
        }
    }
}

#[test]
fn pure_motions_have_the_textbook_wheel_patterns() {
    let g = MecanumGeometry::new(0.05, 0.15, 0.17);
    let forward = g.wheel_speeds(Twist::new(0.5, 0.0, 0.0));
    assert_eq!(forward.to_array(), [10.0, 10.0, 10.0, 10.0]);
    let left = g.wheel_speeds(Twist::new(0.0, 0.5, 0.0)).to_array();
    assert_eq!(left, [-10.0, 10.0, 10.0, -10.0]);
    let spin = g.wheel_speeds(Twist::new(0.0, 0.0, 1.0)).to_array();
    let s = 0.32 / 0.05;
    for (got, want) in spin.iter().zip([-s, s, -s, s]) {
        assert!((got - want).abs() < 1e-12);
    }
}

#[test]
fn saturation_keeps_the_twist_direction_and_respects_the_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let g = MecanumGeometry::default();
    let limit = 15.0;
    let mut saturated_count = 0;
    for _ in 0..10_000 {
        let t = random_twist(&mut rng);
        let wheels = g.wheel_speeds(t);
        let limited = g.saturate_twist(t, limit);
        let limited_wheels = g.wheel_speeds(limited);
        assert!(limited_wheels.max_abs() <= limit * (1.0 + 1e-12));
        if wheels.max_abs() <= limit {
            assert!((limited.vx - t.vx).abs() < 1e-12);
            assert!((limited.vy - t.vy).abs() < 1e-12);
            assert!((limited.wz - t.wz).abs() < 1e-12);
            continue;
        }
        saturated_count += 1;
        // The peak wheel sits exactly at the limit.
        assert!((limited_wheels.max_abs() - limit).abs() < 1e-9);
        // Same direction: limited = s * t with one s in (0, 1) for all three components.
        let s = limit / wheels.max_abs();
        assert!(s > 0.0 && s < 1.0);
        let n = (t.vx.powi(2) + t.vy.powi(2) + t.wz.powi(2)).sqrt();
        let m = (limited.vx.powi(2) + limited.vy.powi(2) + limited.wz.powi(2)).sqrt();
        let cosine = (t.vx * limited.vx + t.vy * limited.vy + t.wz * limited.wz) / (n * m);
        assert!(
            (cosine - 1.0).abs() < 1e-12,
            "direction changed: cos {cosine}"
        );
        assert!((limited.vx - s * t.vx).abs() < 1e-12);
        assert!((limited.vy - s * t.vy).abs() < 1e-12);
        assert!((limited.wz - s * t.wz).abs() < 1e-12);
    }
    assert!(
        saturated_count > 1000,
        "the limit must bite in this test ({saturated_count})"
    );
    // Degenerate limits and inputs give zero rather than garbage.
    let w = WheelSpeeds::from_array([1.0, f64::NAN, 0.0, 0.0]);
    assert_eq!(w.saturated(1.0), WheelSpeeds::default());
    assert_eq!(
        WheelSpeeds::from_array([1.0; 4]).saturated(0.0),
        WheelSpeeds::default()
    );
}

#[test]
fn odometry_integration_round_trips_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..10_000 {
        let start = Pose2::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-3.1..3.1),
        );
        let mut twist = random_twist(&mut rng);
        if rng.random_bool(0.2) {
            twist.wz = rng.random_range(-1e-8..1e-8); // near-straight motion uses the series branch
        }
        let dt = rng.random_range(0.001..0.5);
        let end = start.integrate(twist, dt);
        let back = start.twist_to(&end, dt);
        // Twist recovered from the pose change: the error, expressed as the displacement it
        // causes over dt (m and rad), is at rounding level.
        assert!(
            (back.vx - twist.vx).abs() * dt <= 1e-12,
            "{twist:?} {back:?} dt {dt}"
        );
        assert!(
            (back.vy - twist.vy).abs() * dt <= 1e-12,
            "{twist:?} {back:?} dt {dt}"
        );
        assert!(
            (back.wz - twist.wz).abs() * dt <= 1e-12,
            "{twist:?} {back:?} dt {dt}"
        );
        // Pose round trip: integrating the recovered twist lands on the same pose.
        let again = start.integrate(back, dt);
        assert!((again.x - end.x).abs() <= 1e-12 && (again.y - end.y).abs() <= 1e-12);
        assert!(wrap_angle(again.theta - end.theta).abs() <= 1e-12);
        // From the origin (no large coordinates to cancel) the twist itself round-trips to 1e-12.
        let origin = Pose2::default();
        let back = origin.twist_to(&origin.integrate(twist, dt), dt);
        if dt >= 0.01 {
            assert!(
                (back.vx - twist.vx).abs() <= 1e-12,
                "{twist:?} {back:?} dt {dt}"
            );
            assert!(
                (back.vy - twist.vy).abs() <= 1e-12,
                "{twist:?} {back:?} dt {dt}"
            );
            assert!(
                (back.wz - twist.wz).abs() <= 1e-12,
                "{twist:?} {back:?} dt {dt}"
            );
        }
    }
}

#[test]
fn odometry_integration_matches_fine_euler_integration_and_closes_circles() {
    let twist = Twist::new(0.4, 0.1, 0.7);
    let exact = Pose2::new(0.3, -0.2, 0.5).integrate(twist, 3.0);
    // Independent truth: a million small Euler steps of the world-frame velocity.
    let (mut x, mut y, mut th) = (0.3_f64, -0.2_f64, 0.5_f64);
    let n = 1_000_000;
    let h = 3.0 / n as f64;
    for _ in 0..n {
        let mid = th + 0.5 * twist.wz * h;
        x += (mid.cos() * twist.vx - mid.sin() * twist.vy) * h;
        y += (mid.sin() * twist.vx + mid.cos() * twist.vy) * h;
        th += twist.wz * h;
    }
    assert!((exact.x - x).abs() < 1e-9 && (exact.y - y).abs() < 1e-9);
    assert!(wrap_angle(exact.theta - th).abs() < 1e-9);
    // A full turn returns to the start.
    let mut odometry = OdometryIntegrator::new(Pose2::new(1.0, 2.0, 0.3));
    for _ in 0..100 {
        odometry.integrate_twist(Twist::new(0.5, 0.0, std::f64::consts::TAU / 10.0), 0.1);
    }
    let p = odometry.pose();
    assert!(
        (p.x - 1.0).abs() < 1e-12
            && (p.y - 2.0).abs() < 1e-12
            && wrap_angle(p.theta - 0.3).abs() < 1e-12
    );
    // The circumference 0.5 m/s * 10 s.
    assert!((odometry.distance_travelled() - 5.0).abs() < 1e-12);
}
