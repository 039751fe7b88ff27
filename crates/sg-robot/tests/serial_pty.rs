//! The serial base against a simulated STM32 motor board over a pseudo-terminal pair.
#![cfg(unix)]

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};
use sg_robot::base::{Base, Error as _, ErrorKind};
use sg_robot::kinematics::{Pose2, Twist};
use sg_robot::protocol::{
    encode, BatteryFeedback, DecoderStats, FrameDecoder, Message, OdometryFeedback,
    VelocityCommand, FLAG_EMERGENCY_STOP,
};
use sg_robot::serial::{SerialBase, SerialConfig, SerialError};

/// What the simulated board did, for comparison with what the host saw.
struct BoardLog {
    /// Valid odometry frames sent.
    odometry_frames: u64,
    /// The board's own integration of exactly the velocities it reported.
    pose: Pose2,
    /// Commands received, in order.
    commands: Vec<Message>,
    /// The board's decoder counters (host-to-board direction).
    stats: DecoderStats,
}

const PERIOD_MS: u32 = 20;

/// Reports odometry every PERIOD_MS of board time (the velocity it was last commanded, as an
/// ideal motor would), a battery frame at tick 3, and scripted damage: a bad-checksum odometry
/// frame at tick 5, a truncated frame at tick 8 (immediately followed by the normal one) and 5
/// garbage bytes at tick 11.
fn board(mut port: TTYPort, done: Arc<AtomicBool>) -> BoardLog {
    let mut decoder = FrameDecoder::new();
    let mut commanded = VelocityCommand::default();
    let mut log = BoardLog {
        odometry_frames: 0,
        pose: Pose2::default(),
        commands: Vec::new(),
        stats: DecoderStats::default(),
    };
    let mut buf = [0u8; 256];
    let mut tick: u32 = 0;
    while !done.load(Ordering::SeqCst) {
        while port.bytes_to_read().unwrap_or(0) > 0 {
            let n = port.read(&mut buf).unwrap_or(0);
            if n == 0 {
                break;
            }
            for message in decoder.push(&buf[..n]) {
                match message {
                    Message::Velocity(v) => commanded = v,
                    Message::Stop => commanded = VelocityCommand::default(),
                    _ => {}
                }
                log.commands.push(message);
            }
        }
        let report = |velocity| {
            encode(&Message::Odometry(OdometryFeedback {
                time_ms: tick * PERIOD_MS,
                velocity,
            }))
        };
        let mut out = Vec::new();
        match tick {
            3 => out.extend(encode(&Message::Battery(BatteryFeedback {
                millivolts: 12_345,
                flags: 0,
            }))),
            5 => {
                let mut bad = report(VelocityCommand {
                    vx_mm_s: 999,
                    vy_mm_s: 999,
                    wz_mrad_s: 999,
                });
                bad[6] ^= 0x40;
                out.extend(bad);
            }
            8 => out.extend(&report(commanded)[..7]),
            11 => out.extend([0x01, 0x02, 0x03, 0x04, 0x05]),
            _ => {}
        }
        out.extend(report(commanded));
        if log.odometry_frames > 0 {
            // The host integrates each report's velocity over the time since the previous one.
            log.pose = log
                .pose
                .integrate(commanded.to_twist(), f64::from(PERIOD_MS) / 1000.0);
        }
        log.odometry_frames += 1;
        port.write_all(&out).expect("board write");
        port.flush().expect("board flush");
        tick += 1;
        thread::sleep(Duration::from_millis(u64::from(PERIOD_MS) / 2));
    }
    // Drain what the host sent before it raised `done`.
    while port.bytes_to_read().unwrap_or(0) > 0 {
        let n = port.read(&mut buf).unwrap_or(0);
        if n == 0 {
            break;
        }
        log.commands.extend(decoder.push(&buf[..n]));
    }
    log.stats = decoder.stats();
    log
}

fn poll_for(base: &mut SerialBase<TTYPort>, duration: Duration) {
    let end = std::time::Instant::now() + duration;
    while std::time::Instant::now() < end {
        base.poll().expect("poll");
        thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn serial_base_talks_to_a_simulated_motor_board_over_a_pty() {
    let (host_port, board_port) = TTYPort::pair().expect("pseudo-terminal pair");
    let done = Arc::new(AtomicBool::new(false));
    let board_done = Arc::clone(&done);
    let board_thread = thread::spawn(move || board(board_port, board_done));

    let mut base = SerialBase::new(host_port, SerialConfig::default());
    base.wait_for_odometry(2, Duration::from_secs(5))
        .expect("first reports");
    let twists = [
        Twist::new(0.3, 0.1, 0.5),
        Twist::new(-0.2, 0.25, -0.3),
        Twist::new(0.0, 0.0, 1.2),
    ];
    for twist in twists {
        base.set_twist(twist).expect("command");
        poll_for(&mut base, Duration::from_millis(150));
    }
    // Make sure the scripted damage (up to tick 11) has been sent.
    base.wait_for_odometry(14, Duration::from_secs(10))
        .expect("reports");
    // Garbage and a corrupted frame towards the board: its decoder must reject them.
    base.port_mut()
        .write_all(&[0x42, 0x42, 0x42])
        .expect("write");
    let mut bad = encode(&Message::Velocity(VelocityCommand {
        vx_mm_s: 5,
        vy_mm_s: 5,
        wz_mrad_s: 5,
    }));
    bad[4] ^= 0x01;
    base.port_mut().write_all(&bad).expect("write");
    base.stop().expect("stop");
    // Wait until the board reports standing still (it has processed the stop).
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while base.odometry().expect("odometry").twist != Twist::ZERO {
        assert!(
            std::time::Instant::now() < deadline,
            "the board never reported the stop"
        );
        thread::sleep(Duration::from_millis(2));
    }
    let status = base.status().expect("status");
    done.store(true, Ordering::SeqCst);
    let log = board_thread.join().expect("board thread");
    base.wait_for_odometry(log.odometry_frames, Duration::from_secs(5))
        .expect("every report arrives");

    // The host saw exactly the valid frames and rejected exactly the scripted damage.
    let stats = base.decoder_stats();
    assert_eq!(base.odometry_frames(), log.odometry_frames);
    assert_eq!(
        stats.frames_ok,
        log.odometry_frames + 1,
        "odometry + one battery frame"
    );
    assert_eq!(stats.bad_checksum, 1, "{stats:?}");
    assert_eq!(stats.truncated, 1, "{stats:?}");
    assert_eq!(stats.malformed, 0, "{stats:?}");
    assert_eq!(stats.garbage_bytes, 5, "{stats:?}");
    assert_eq!(status.rejected_frames, 2);
    assert_eq!(status.battery_voltage, Some(12.345));

    // The board received exactly the saturated, rounded commands and the stop.
    let mut expected: Vec<Message> = twists
        .iter()
        .map(|&t| Message::Velocity(VelocityCommand::from_twist(t).expect("in range")))
        .collect();
    expected.push(Message::Stop);
    assert_eq!(log.commands, expected);
    assert_eq!(log.stats.bad_checksum, 1, "{:?}", log.stats);
    assert_eq!(log.stats.garbage_bytes, 3, "{:?}", log.stats);

    // Odometry: the host's integration equals the board's own integration of what it reported.
    let odometry = base.odometry().expect("odometry");
    assert!(
        odometry.pose.distance(&log.pose) < 1e-12,
        "{:?} vs {:?}",
        odometry.pose,
        log.pose
    );
    assert!((odometry.pose.theta - log.pose.theta).abs() < 1e-12);
    assert!(
        odometry.pose.distance(&Pose2::default()) > 0.01,
        "the robot moved"
    );
    assert_eq!(odometry.twist, Twist::ZERO, "stopped at the end");
}

#[test]
fn serial_base_refuses_motion_during_an_emergency_stop() {
    let (host_port, mut board_port) = TTYPort::pair().expect("pseudo-terminal pair");
    let mut base = SerialBase::new(host_port, SerialConfig::default());
    board_port
        .write_all(&encode(&Message::Battery(BatteryFeedback {
            millivolts: 11_000,
            flags: FLAG_EMERGENCY_STOP,
        })))
        .expect("write");
    board_port.flush().expect("flush");
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while base.battery().is_none() && std::time::Instant::now() < deadline {
        base.poll().expect("poll");
        thread::sleep(Duration::from_millis(2));
    }
    let error = base
        .set_twist(Twist::new(0.1, 0.0, 0.0))
        .expect_err("refused");
    assert!(matches!(error, SerialError::EmergencyStop));
    assert_eq!(error.kind(), ErrorKind::EmergencyStop);
    assert!(base.status().expect("status").emergency_stop);
    // Stop is always allowed.
    base.stop().expect("stop");
    let out = encode(&Message::Stop);
    let mut received = vec![0u8; out.len()];
    board_port
        .set_timeout(Duration::from_secs(2))
        .expect("timeout");
    board_port.read_exact(&mut received).expect("stop frame");
    assert_eq!(received, out);
    // Non-finite commands are rejected before anything is sent.
    let error = base
        .set_twist(Twist::new(f64::NAN, 0.0, 0.0))
        .expect_err("nan");
    assert_eq!(error.kind(), ErrorKind::InvalidCommand);
}
