//! The detection worker against deliberately failing, panicking, slow and stuck detectors.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, Sender};
use sg_detect::{
    BoundingBox, ClassTable, DetectError, Detection, DetectionInput, DetectionStatus,
    DetectionWorker, Detector, ErrorKind, RgbImage, WorkerConfig,
};

/// What the scripted detector does on a frame.
#[derive(Clone, Copy)]
enum Behaviour {
    Answer,
    Fail,
    Panic,
    Sleep(Duration),
}

/// Answers frame `k` with one box at `x = k` (so a stale answer is recognisable), unless the
/// script says otherwise.
struct Scripted {
    classes: ClassTable,
    script: fn(u64) -> Behaviour,
    started: Option<Sender<u64>>,
    gate: Option<Receiver<()>>,
}

impl Scripted {
    fn new(script: fn(u64) -> Behaviour) -> Self {
        Self {
            classes: ClassTable::voc(),
            script,
            started: None,
            gate: None,
        }
    }
}

impl Detector for Scripted {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        if let Some(started) = &self.started {
            let _ = started.send(input.frame_id);
        }
        if let Some(gate) = &self.gate {
            let _ = gate.recv();
        }
        match (self.script)(input.frame_id) {
            Behaviour::Answer => {}
            Behaviour::Fail => {
                return Err(DetectError::custom(
                    ErrorKind::Backend,
                    format!("scripted failure on {}", input.frame_id),
                ))
            }
            Behaviour::Panic => panic!("scripted panic on frame {}", input.frame_id),
            Behaviour::Sleep(d) => std::thread::sleep(d),
        }
        let x = input.frame_id as f64;
        Ok(vec![Detection::new(
            14,
            "person",
            0.9,
            BoundingBox::new(x, 0.0, 5.0, 5.0),
        )])
    }

    fn classes(&self) -> &ClassTable {
        &self.classes
    }
}

fn image() -> Arc<RgbImage> {
    Arc::new(RgbImage::new(8, 8))
}

fn config(timeout_ms: u64) -> WorkerConfig {
    WorkerConfig {
        queue_capacity: 4,
        timeout: Duration::from_millis(timeout_ms),
        shutdown_timeout: Duration::from_secs(2),
        thread_name: "test-detect".into(),
    }
}

fn assert_answer_of(result: &sg_detect::FrameDetections, frame: u64) {
    assert_eq!(result.frame_id, frame);
    assert_eq!(result.status, DetectionStatus::Ok, "frame {frame}");
    assert_eq!(result.detections.len(), 1);
    assert_eq!(
        result.detections[0].bbox.x, frame as f64,
        "answer of another frame"
    );
}

#[test]
fn every_frame_gets_its_own_detections() {
    let mut worker =
        DetectionWorker::spawn(Scripted::new(|_| Behaviour::Answer), config(5_000)).unwrap();
    for k in 0..20u64 {
        assert!(worker.submit(k, k as f64, image()));
        let result = worker.detections_for(k);
        assert_answer_of(&result, k);
    }
    let stats = worker.shutdown();
    assert_eq!(
        (
            stats.submitted,
            stats.completed,
            stats.failed,
            stats.timed_out
        ),
        (20, 20, 0, 0)
    );
}

#[test]
fn asking_out_of_order_never_gives_a_stale_frame() {
    let mut worker =
        DetectionWorker::spawn(Scripted::new(|_| Behaviour::Answer), config(5_000)).unwrap();
    for k in 0..4u64 {
        assert!(worker.submit(k, 0.0, image()));
    }
    // Frame 2 first: 0 and 1 are given up, 3 is kept for later.
    assert_answer_of(&worker.detections_for(2), 2);
    assert_answer_of(&worker.detections_for(3), 3);
    let old = worker.detections_for(1);
    assert_eq!(old.status, DetectionStatus::Superseded);
    assert!(old.detections.is_empty());
    assert_eq!(
        worker.detections_for(9).status,
        DetectionStatus::NotSubmitted
    );
    let stats = worker.shutdown();
    assert_eq!(
        stats.late + stats.skipped,
        2,
        "frames 0 and 1 were computed-and-discarded or skipped: {stats:?}"
    );
}

#[test]
fn errors_and_panics_give_flagged_empty_results_and_the_worker_carries_on() {
    let script = |k: u64| match k % 3 {
        1 => Behaviour::Fail,
        2 if k == 2 => Behaviour::Panic,
        _ => Behaviour::Answer,
    };
    let mut worker = DetectionWorker::spawn(Scripted::new(script), config(5_000)).unwrap();
    let mut failures = 0;
    for k in 0..12u64 {
        worker.submit(k, 0.0, image());
        let result = worker.detections_for(k);
        assert_eq!(result.frame_id, k);
        match script(k) {
            Behaviour::Fail => {
                failures += 1;
                assert!(result.detections.is_empty());
                match &result.status {
                    DetectionStatus::Failed { kind, message } => {
                        assert_eq!(*kind, ErrorKind::Backend);
                        assert!(message.contains(&format!("failure on {k}")), "{message}");
                    }
                    other => panic!("frame {k}: {other:?}"),
                }
            }
            Behaviour::Panic => {
                failures += 1;
                assert!(result.detections.is_empty());
                assert!(
                    matches!(&result.status, DetectionStatus::Panicked(m) if m.contains("frame 2")),
                    "{:?}",
                    result.status
                );
            }
            _ => assert_answer_of(&result, k),
        }
    }
    let stats = worker.shutdown();
    assert_eq!(stats.failed, failures);
    assert_eq!(stats.completed, 12 - failures);
}

#[test]
fn a_slow_frame_times_out_and_later_frames_are_served() {
    let script = |k: u64| {
        if k == 1 {
            Behaviour::Sleep(Duration::from_millis(600))
        } else {
            Behaviour::Answer
        }
    };
    let mut worker = DetectionWorker::spawn(Scripted::new(script), config(150)).unwrap();
    worker.submit(0, 0.0, image());
    assert_answer_of(&worker.detections_for(0), 0);
    worker.submit(1, 0.0, image());
    let asked = Instant::now();
    let slow = worker.detections_for(1);
    let waited = asked.elapsed();
    assert_eq!(slow.status, DetectionStatus::TimedOut);
    assert!(slow.detections.is_empty());
    // Bounded by the deadline (150 ms after submission), not by the 600 ms detector: generous
    // margin for a loaded machine, but far below the detector's time.
    assert!(waited < Duration::from_millis(550), "waited {waited:?}");
    // Let the slow frame finish, then later frames are answered with their own boxes.
    std::thread::sleep(Duration::from_millis(700));
    for k in 2..6u64 {
        worker.submit(k, 0.0, image());
        assert_answer_of(&worker.detections_for(k), k);
    }
    let stats = worker.shutdown();
    assert_eq!(stats.timed_out, 1);
    assert_eq!(
        stats.late, 1,
        "the slow frame's answer arrived late and was discarded: {stats:?}"
    );
}

#[test]
fn a_full_queue_drops_frames_with_a_flag() {
    let (started_tx, started_rx) = bounded::<u64>(16);
    let (gate_tx, gate_rx) = bounded::<()>(16);
    let mut detector = Scripted::new(|_| Behaviour::Answer);
    detector.started = Some(started_tx);
    detector.gate = Some(gate_rx);
    let mut worker = DetectionWorker::spawn(
        detector,
        WorkerConfig {
            queue_capacity: 1,
            ..config(5_000)
        },
    )
    .unwrap();
    assert!(worker.submit(0, 0.0, image()));
    assert_eq!(started_rx.recv_timeout(Duration::from_secs(5)).unwrap(), 0);
    assert!(
        worker.submit(1, 0.0, image()),
        "one frame fits in the queue"
    );
    assert!(!worker.submit(2, 0.0, image()), "the queue is full");
    for _ in 0..3 {
        gate_tx.send(()).unwrap();
    }
    assert_answer_of(&worker.detections_for(0), 0);
    assert_answer_of(&worker.detections_for(1), 1);
    let dropped = worker.detections_for(2);
    assert_eq!(dropped.status, DetectionStatus::Dropped);
    assert!(worker.submit(3, 0.0, image()));
    assert_answer_of(&worker.detections_for(3), 3);
    assert_eq!(worker.shutdown().dropped, 1);
}

#[test]
fn shutdown_does_not_hang_on_a_stuck_detector() {
    let (gate_tx, gate_rx) = bounded::<()>(1);
    let (started_tx, started_rx) = bounded::<u64>(4);
    let mut detector = Scripted::new(|_| Behaviour::Answer);
    detector.gate = Some(gate_rx);
    detector.started = Some(started_tx);
    let mut worker = DetectionWorker::spawn(
        detector,
        WorkerConfig {
            shutdown_timeout: Duration::from_millis(200),
            ..config(100)
        },
    )
    .unwrap();
    worker.submit(0, 0.0, image());
    started_rx.recv_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!(worker.detections_for(0).status, DetectionStatus::TimedOut);
    let stopping = Instant::now();
    let stats = worker.shutdown();
    assert!(
        stopping.elapsed() < Duration::from_secs(2),
        "shutdown took {:?}",
        stopping.elapsed()
    );
    assert_eq!(stats.timed_out, 1);
    // Release the detached thread so it ends with the test process cleanly.
    drop(gate_tx);
}

#[test]
fn a_boxed_trait_object_runs_in_the_worker() {
    let boxed: Box<dyn Detector> = Box::new(Scripted::new(|_| Behaviour::Answer));
    let mut worker = DetectionWorker::spawn(boxed, config(5_000)).unwrap();
    worker.submit(5, 0.0, image());
    assert_answer_of(&worker.detections_for(5), 5);
}

#[test]
fn bad_configurations_are_rejected() {
    let zero_queue = WorkerConfig {
        queue_capacity: 0,
        ..config(100)
    };
    let err = DetectionWorker::spawn(Scripted::new(|_| Behaviour::Answer), zero_queue)
        .err()
        .unwrap();
    assert_eq!(err.kind(), ErrorKind::InvalidConfig);
    let err = DetectionWorker::spawn(Scripted::new(|_| Behaviour::Answer), config(0))
        .err()
        .unwrap();
    assert_eq!(err.kind(), ErrorKind::InvalidConfig);
}
