//! Frame protocol: CRC check value, encode/decode round trips, streaming decoder counters.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::kinematics::Twist;
use sg_robot::protocol::{
    crc8, decode_frame, encode, BatteryFeedback, FrameDecoder, FrameError, Message,
    OdometryFeedback, VelocityCommand, HEADER, TAIL,
};

fn random_message(rng: &mut ChaCha8Rng) -> Message {
    let velocity = VelocityCommand {
        vx_mm_s: rng.random(),
        vy_mm_s: rng.random(),
        wz_mrad_s: rng.random(),
    };
    match rng.random_range(0..4) {
        0 => Message::Velocity(velocity),
        1 => Message::Stop,
        2 => Message::Odometry(OdometryFeedback {
            time_ms: rng.random(),
            velocity,
        }),
        _ => Message::Battery(BatteryFeedback {
            millivolts: rng.random(),
            flags: rng.random(),
        }),
    }
}

#[test]
fn crc8_matches_the_published_check_value() {
    // CRC-8/SMBUS (poly 0x07, init 0): check value of "123456789" is 0xF4.
    assert_eq!(crc8(b"123456789"), 0xF4);
    assert_eq!(crc8(&[]), 0x00);
}

#[test]
fn documented_layout_of_a_velocity_frame() {
    let frame = encode(&Message::Velocity(VelocityCommand {
        vx_mm_s: 300,
        vy_mm_s: -2,
        wz_mrad_s: 1000,
    }));
    assert_eq!(frame.len(), 12);
    assert_eq!(&frame[..4], &[0xAA, 0x55, 0x01, 0x06]);
    assert_eq!(&frame[4..10], &[0x2C, 0x01, 0xFE, 0xFF, 0xE8, 0x03]);
    assert_eq!(frame[10], crc8(&frame[2..10]));
    assert_eq!(frame[11], 0x0D);
}

#[test]
fn every_message_round_trips_including_extremes() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut messages: Vec<Message> = (0..5000).map(|_| random_message(&mut rng)).collect();
    for v in [i16::MIN, -1, 0, 1, i16::MAX] {
        let velocity = VelocityCommand {
            vx_mm_s: v,
            vy_mm_s: v,
            wz_mrad_s: v,
        };
        messages.push(Message::Velocity(velocity));
        messages.push(Message::Odometry(OdometryFeedback {
            time_ms: u32::MAX,
            velocity,
        }));
    }
    for message in messages {
        let frame = encode(&message);
        let (decoded, used) = decode_frame(&frame).expect("own frame decodes");
        assert_eq!(decoded, message);
        assert_eq!(used, frame.len());
    }
}

#[test]
fn twists_convert_to_millimetres_and_back() {
    let twist = Twist::new(0.2504, -1.0, 0.0005);
    let command = VelocityCommand::from_twist(twist).expect("in range");
    assert_eq!(
        command,
        VelocityCommand {
            vx_mm_s: 250,
            vy_mm_s: -1000,
            wz_mrad_s: 1
        }
    );
    assert_eq!(command.to_twist(), Twist::new(0.25, -1.0, 0.001));
    assert!(VelocityCommand::from_twist(Twist::new(32.8, 0.0, 0.0)).is_err());
    assert!(VelocityCommand::from_twist(Twist::new(0.0, f64::NAN, 0.0)).is_err());
}

#[test]
fn single_frame_errors_are_typed() {
    let good = encode(&Message::Battery(BatteryFeedback {
        millivolts: 12_000,
        flags: 0,
    }));
    let mut bad = good.clone();
    bad[5] ^= 0x10;
    assert!(matches!(
        decode_frame(&bad),
        Err(FrameError::BadChecksum { .. })
    ));
    let mut bad = good.clone();
    *bad.last_mut().expect("non-empty") = 0x00;
    assert_eq!(decode_frame(&bad), Err(FrameError::BadTail(0x00)));
    assert!(matches!(
        decode_frame(&good[..5]),
        Err(FrameError::Truncated { .. })
    ));
    let mut bad = good.clone();
    bad[3] = 4;
    assert!(matches!(
        decode_frame(&bad),
        Err(FrameError::BadLength { .. })
    ));
    let mut bad = good;
    bad[2] = 0x33;
    assert_eq!(decode_frame(&bad), Err(FrameError::UnknownType(0x33)));
}

/// A stream of good frames with known damage mixed in, fed in random chunks: every good frame
/// comes out in order and every damaged one is counted under its cause.
#[test]
fn streaming_decoder_rejects_and_counts_damage_in_any_chunking() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for round in 0..50 {
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        let (mut checksum, mut truncated, mut garbage) = (0u64, 0u64, 0u64);
        for _ in 0..200 {
            let message = random_message(&mut rng);
            let frame = encode(&message);
            match rng.random_range(0..10) {
                0 => {
                    // Flip one payload bit (or the checksum itself): bad checksum.
                    let mut bad = frame.clone();
                    let at = rng.random_range(4..bad.len() - 1);
                    bad[at] ^= 1 << rng.random_range(0..8);
                    // A flip that turns the frame into something else entirely (a header or
                    // tail byte pattern) is skipped to keep the expectation exact.
                    if bad[2..bad.len() - 1].windows(2).any(|w| w == HEADER) {
                        continue;
                    }
                    stream.extend(bad);
                    checksum += 1;
                }
                1 => {
                    // Cut short, followed directly by the next good frame.
                    let cut = rng.random_range(2..frame.len() - 1);
                    if frame[2..cut].windows(2).any(|w| w == HEADER) {
                        continue;
                    }
                    stream.extend(&frame[..cut]);
                    truncated += 1;
                    let follow = random_message(&mut rng);
                    let follow_frame = encode(&follow);
                    // The cut frame's would-be tail position must not fall on a tail byte of the
                    // follower that makes it look complete; checked by the decoder's counts below.
                    stream.extend(&follow_frame);
                    expected.push(follow);
                }
                2 => {
                    // Stray bytes that contain no header start.
                    let n = rng.random_range(1..8);
                    for _ in 0..n {
                        let mut b: u8 = rng.random();
                        if b == HEADER[0] {
                            b = 0x00;
                        }
                        stream.push(b);
                    }
                    garbage += n as u64;
                    stream.extend(&frame);
                    expected.push(message);
                }
                _ => {
                    stream.extend(&frame);
                    expected.push(message);
                }
            }
        }
        let mut decoder = FrameDecoder::new();
        let mut got = Vec::new();
        let mut at = 0;
        while at < stream.len() {
            let n = rng.random_range(1..40).min(stream.len() - at);
            got.extend(decoder.push(&stream[at..at + n]));
            at += n;
        }
        decoder.finish();
        let stats = decoder.stats();
        assert_eq!(got, expected, "round {round}: good frames lost or invented");
        assert_eq!(stats.frames_ok, expected.len() as u64);
        assert_eq!(
            stats.bad_checksum + stats.truncated + stats.malformed,
            checksum + truncated,
            "round {round}: {stats:?}"
        );
        assert_eq!(stats.bad_checksum, checksum, "round {round}: {stats:?}");
        assert_eq!(stats.truncated, truncated, "round {round}: {stats:?}");
        assert_eq!(stats.garbage_bytes, garbage, "round {round}: {stats:?}");
        assert_eq!(decoder.pending(), 0);
    }
    let _ = TAIL;
}

#[test]
fn finish_counts_a_frame_left_incomplete() {
    let frame = encode(&Message::Stop);
    let mut decoder = FrameDecoder::new();
    assert!(decoder.push(&frame[..4]).is_empty());
    decoder.finish();
    assert_eq!(decoder.stats().truncated, 1);
    assert_eq!(decoder.push(&frame), vec![Message::Stop]);
}
