//! [`DetectionWorker`]: a detector on its own thread, fed by a bounded channel.
//!
//! The tracking thread submits frame `k` ([`DetectionWorker::submit`]), extracts ORB features
//! and tracks LK flow meanwhile, then asks for the detections of frame `k`
//! ([`DetectionWorker::detections_for`]) and gets exactly those:
//!
//! - results are tagged with their frame id; a result of any other frame is never returned for
//!   `k` (older ones are discarded, newer ones kept for later);
//! - a detector error, a detector panic, a full queue or a result that does not arrive by
//!   `submitted_at + timeout` yields an **empty, flagged** result ([`DetectionStatus`]), counted in
//!   [`WorkerStats`] and logged with `tracing`, never a hang;
//! - frames nobody waits for any more (older than the newest frame asked for) are skipped by the
//!   worker instead of being computed late;
//! - [`DetectionWorker::shutdown`] (or drop) stops the thread and waits for it at most
//!   `shutdown_timeout` (a detector stuck forever is detached, not joined).
//!
//! ```
//! use std::sync::Arc;
//! use std::time::Duration;
//! use sg_detect::{
//!     BoundingBox, ClassTable, DetectError, Detection, DetectionInput, DetectionWorker,
//!     Detector, RgbImage, WorkerConfig,
//! };
//!
//! struct Fixed(ClassTable);
//! impl Detector for Fixed {
//!     fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
//!         let x = input.frame_id as f64;
//!         Ok(vec![Detection::new(14, "person", 0.9, BoundingBox::new(x, 0.0, 10.0, 10.0))])
//!     }
//!     fn classes(&self) -> &ClassTable { &self.0 }
//! }
//!
//! let config = WorkerConfig {
//!     queue_capacity: 4,
//!     timeout: Duration::from_secs(5),
//!     ..WorkerConfig::default()
//! };
//! let mut worker = DetectionWorker::spawn(Fixed(ClassTable::voc()), config).unwrap();
//! let image = Arc::new(RgbImage::new(16, 16));
//! for k in 0..3 {
//!     worker.submit(k, k as f64 / 30.0, image.clone());
//! }
//! let result = worker.detections_for(2);
//! assert!(result.is_ok());
//! assert_eq!(result.detections[0].bbox.x, 2.0);
//! let stats = worker.shutdown();
//! assert_eq!(stats.failed, 0);
//! ```

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use image::RgbImage;

use crate::{DetectError, Detection, DetectionInput, Detector, ErrorKind};

/// Settings of a [`DetectionWorker`].
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Frames that may wait in the input queue (>= 1). A frame submitted to a full queue is
    /// not queued; its result is [`DetectionStatus::Dropped`].
    pub queue_capacity: usize,
    /// Longest time between submitting a frame and receiving its result; later results are
    /// [`DetectionStatus::TimedOut`].
    pub timeout: Duration,
    /// Longest wait for the thread to finish on shutdown.
    pub shutdown_timeout: Duration,
    /// Name of the thread.
    pub thread_name: String,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        Self {
            queue_capacity: 2,
            timeout: Duration::from_millis(200),
            shutdown_timeout: Duration::from_secs(2),
            thread_name: "sg-detect".to_string(),
        }
    }
}

/// How the detections of a frame came about.
#[derive(Debug, Clone, PartialEq)]
pub enum DetectionStatus {
    /// The detector ran and answered in time.
    Ok,
    /// The detector returned an error (its kind and message); no detections.
    Failed {
        /// Kind of the error.
        kind: ErrorKind,
        /// Its message.
        message: String,
    },
    /// The detector panicked on this frame; no detections (the worker carries on).
    Panicked(String),
    /// No result by the deadline; no detections.
    TimedOut,
    /// The frame was not queued (queue full or worker stopped); no detections.
    Dropped,
    /// A newer frame had already been asked for, so this one was given up.
    Superseded,
    /// The frame was never submitted.
    NotSubmitted,
}

/// The detections of one frame, tagged with its id.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameDetections {
    /// The frame these detections belong to.
    pub frame_id: u64,
    /// The detections (empty unless `status` is [`DetectionStatus::Ok`]).
    pub detections: Vec<Detection>,
    /// How they came about.
    pub status: DetectionStatus,
    /// Time the detector spent on the frame (zero when it did not run).
    pub detector_time: Duration,
}

impl FrameDetections {
    fn empty(frame_id: u64, status: DetectionStatus) -> Self {
        Self {
            frame_id,
            detections: Vec::new(),
            status,
            detector_time: Duration::ZERO,
        }
    }

    /// Whether the detector ran and answered in time (the result is not flagged).
    pub fn is_ok(&self) -> bool {
        self.status == DetectionStatus::Ok
    }
}

/// Counters of a [`DetectionWorker`] (a snapshot).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerStats {
    /// Frames accepted into the queue.
    pub submitted: u64,
    /// Frames the detector answered successfully.
    pub completed: u64,
    /// Frames the detector failed on (error or panic).
    pub failed: u64,
    /// Frames whose result missed its deadline.
    pub timed_out: u64,
    /// Frames not queued (queue full or worker stopped).
    pub dropped: u64,
    /// Queued frames the worker skipped because nobody waited for them any more.
    pub skipped: u64,
    /// Results that arrived after their frame had been given up (discarded).
    pub late: u64,
}

#[derive(Default)]
struct SharedCounters {
    submitted: AtomicU64,
    completed: AtomicU64,
    failed: AtomicU64,
    timed_out: AtomicU64,
    dropped: AtomicU64,
    skipped: AtomicU64,
    late: AtomicU64,
    /// Frames with a smaller id are no longer wanted (+1 so that 0 means "none").
    wanted_from_plus_one: AtomicU64,
}

impl SharedCounters {
    fn snapshot(&self) -> WorkerStats {
        WorkerStats {
            submitted: self.submitted.load(Ordering::Relaxed),
            completed: self.completed.load(Ordering::Relaxed),
            failed: self.failed.load(Ordering::Relaxed),
            timed_out: self.timed_out.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            skipped: self.skipped.load(Ordering::Relaxed),
            late: self.late.load(Ordering::Relaxed),
        }
    }
}

struct Job {
    frame_id: u64,
    timestamp: f64,
    image: Arc<RgbImage>,
}

/// What the consumer knows about a frame it submitted and has not collected yet.
enum Pending {
    /// Queued at this instant; its result is due by `deadline`.
    Queued { deadline: Instant },
    /// Not queued; its result is known now.
    Dropped,
}

/// A detector running on its own thread (see the [module docs](self)).
pub struct DetectionWorker {
    jobs: Option<Sender<Job>>,
    results: Receiver<FrameDetections>,
    finished: Receiver<()>,
    handle: Option<JoinHandle<()>>,
    counters: Arc<SharedCounters>,
    pending: BTreeMap<u64, Pending>,
    arrived: BTreeMap<u64, FrameDetections>,
    config: WorkerConfig,
    detector_name: String,
}

impl DetectionWorker {
    /// Moves `detector` onto a new thread.
    ///
    /// Errors with [`ErrorKind::InvalidConfig`] for a zero queue capacity or timeout, and with
    /// [`ErrorKind::Other`] when the thread cannot be created.
    pub fn spawn<D: Detector + 'static>(
        mut detector: D,
        config: WorkerConfig,
    ) -> Result<Self, DetectError> {
        if config.queue_capacity == 0 {
            return Err(DetectError::config(
                None,
                "worker queue capacity must be at least 1",
            ));
        }
        if config.timeout.is_zero() {
            return Err(DetectError::config(None, "worker timeout must be positive"));
        }
        let (job_tx, job_rx) = bounded::<Job>(config.queue_capacity);
        // Results: at most one per queued frame plus the one in progress, so the worker never
        // blocks on sending even when nobody collects for a while.
        let (result_tx, result_rx) = bounded::<FrameDetections>(config.queue_capacity + 1);
        let (finished_tx, finished_rx) = bounded::<()>(1);
        let counters = Arc::new(SharedCounters::default());
        let thread_counters = counters.clone();
        let detector_name = detector.name();
        let name = detector_name.clone();
        let handle = std::thread::Builder::new()
            .name(config.thread_name.clone())
            .spawn(move || {
                run_worker(&mut detector, &name, job_rx, result_tx, &thread_counters);
                let _ = finished_tx.send(());
            })
            .map_err(|e| {
                DetectError::custom(
                    ErrorKind::Other,
                    format!("cannot start the detection thread: {e}"),
                )
            })?;
        Ok(Self {
            jobs: Some(job_tx),
            results: result_rx,
            finished: finished_rx,
            handle: Some(handle),
            counters,
            pending: BTreeMap::new(),
            arrived: BTreeMap::new(),
            config,
            detector_name,
        })
    }

    /// Queues frame `frame_id` for detection without blocking. Returns `false` (and counts the
    /// frame as dropped) when the queue is full or the worker has stopped; the frame's result is
    /// then [`DetectionStatus::Dropped`].
    ///
    /// Frame ids should increase; re-submitting an id replaces its pending entry.
    pub fn submit(&mut self, frame_id: u64, timestamp: f64, image: Arc<RgbImage>) -> bool {
        let job = Job {
            frame_id,
            timestamp,
            image,
        };
        self.arrived.remove(&frame_id);
        let sent = match &self.jobs {
            Some(jobs) => match jobs.try_send(job) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    tracing::warn!(frame_id, detector = %self.detector_name, "detection queue full: frame dropped");
                    false
                }
                Err(TrySendError::Disconnected(_)) => {
                    tracing::warn!(frame_id, detector = %self.detector_name, "detection thread stopped: frame dropped");
                    false
                }
            },
            None => false,
        };
        if sent {
            self.counters.submitted.fetch_add(1, Ordering::Relaxed);
            self.pending.insert(
                frame_id,
                Pending::Queued {
                    deadline: Instant::now() + self.config.timeout,
                },
            );
        } else {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            self.pending.insert(frame_id, Pending::Dropped);
        }
        sent
    }

    /// The detections of frame `frame_id`: waits for them at most until the frame's deadline
    /// (submission time + timeout) and never returns another frame's result.
    ///
    /// Asking for frame `k` also gives up every older frame not yet collected (their late
    /// results are discarded and the worker skips them if still queued).
    pub fn detections_for(&mut self, frame_id: u64) -> FrameDetections {
        let previous = self
            .counters
            .wanted_from_plus_one
            .fetch_max(frame_id.saturating_add(1), Ordering::Relaxed);
        if frame_id.saturating_add(1) < previous {
            return FrameDetections::empty(frame_id, DetectionStatus::Superseded);
        }
        self.forget_older_than(frame_id);
        if let Some(result) = self.arrived.remove(&frame_id) {
            self.pending.remove(&frame_id);
            return result;
        }
        let deadline = match self.pending.remove(&frame_id) {
            None => return FrameDetections::empty(frame_id, DetectionStatus::NotSubmitted),
            Some(Pending::Dropped) => {
                return FrameDetections::empty(frame_id, DetectionStatus::Dropped)
            }
            Some(Pending::Queued { deadline }) => deadline,
        };
        loop {
            let now = Instant::now();
            let wait = deadline.saturating_duration_since(now);
            match self.results.recv_timeout(wait) {
                Ok(result) if result.frame_id == frame_id => return result,
                Ok(result) => self.store_arrival(result, frame_id),
                Err(RecvTimeoutError::Timeout) => {
                    self.counters.timed_out.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(
                        frame_id,
                        detector = %self.detector_name,
                        timeout_ms = self.config.timeout.as_secs_f64() * 1e3,
                        "detection timed out: frame gets no detections"
                    );
                    return FrameDetections::empty(frame_id, DetectionStatus::TimedOut);
                }
                Err(RecvTimeoutError::Disconnected) => {
                    // The thread is gone (it cannot be: it only stops when the job channel
                    // closes), but never hang on it.
                    self.counters.failed.fetch_add(1, Ordering::Relaxed);
                    return FrameDetections::empty(
                        frame_id,
                        DetectionStatus::Failed {
                            kind: ErrorKind::Other,
                            message: "detection thread stopped".to_string(),
                        },
                    );
                }
            }
        }
    }

    fn store_arrival(&mut self, result: FrameDetections, wanted: u64) {
        if result.frame_id < wanted || !self.pending.contains_key(&result.frame_id) {
            // Given up already (older than what is asked for, or collected as timed out).
            self.counters.late.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(
                frame_id = result.frame_id,
                "late detection result discarded"
            );
        } else {
            self.arrived.insert(result.frame_id, result);
        }
    }

    fn forget_older_than(&mut self, frame_id: u64) {
        let newer_pending = self.pending.split_off(&frame_id);
        self.pending = newer_pending;
        let newer_arrived = self.arrived.split_off(&frame_id);
        let discarded = self.arrived.len() as u64;
        if discarded > 0 {
            self.counters.late.fetch_add(discarded, Ordering::Relaxed);
        }
        self.arrived = newer_arrived;
        // Drain what has already arrived, without waiting.
        while let Ok(result) = self.results.try_recv() {
            if result.frame_id == frame_id
                || (result.frame_id > frame_id && self.pending.contains_key(&result.frame_id))
            {
                self.arrived.insert(result.frame_id, result);
            } else {
                self.counters.late.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> WorkerStats {
        self.counters.snapshot()
    }

    /// Stops the thread: closes the queue (queued frames are still processed, their results
    /// discarded) and waits at most `shutdown_timeout` for the thread to finish. A thread stuck
    /// in its detector is detached and logged. Returns the final counters.
    pub fn shutdown(mut self) -> WorkerStats {
        self.stop();
        self.counters.snapshot()
    }

    fn stop(&mut self) {
        // Nobody wants queued frames any more: let the worker skip them.
        self.counters
            .wanted_from_plus_one
            .store(u64::MAX, Ordering::Relaxed);
        self.jobs = None;
        let Some(handle) = self.handle.take() else {
            return;
        };
        let deadline = Instant::now() + self.config.shutdown_timeout;
        loop {
            // Keep the result channel drained so the worker never blocks on it.
            while self.results.try_recv().is_ok() {}
            match self.finished.recv_timeout(Duration::from_millis(5)) {
                Ok(()) | Err(RecvTimeoutError::Disconnected) => {
                    if handle.join().is_err() {
                        tracing::error!(detector = %self.detector_name, "detection thread panicked");
                    }
                    return;
                }
                Err(RecvTimeoutError::Timeout) if Instant::now() >= deadline => {
                    tracing::error!(
                        detector = %self.detector_name,
                        "detection thread did not stop within {:?}; detached",
                        self.config.shutdown_timeout
                    );
                    return;
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
        }
    }
}

impl Drop for DetectionWorker {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run_worker(
    detector: &mut dyn Detector,
    name: &str,
    jobs: Receiver<Job>,
    results: Sender<FrameDetections>,
    counters: &SharedCounters,
) {
    for job in jobs.iter() {
        let wanted_from = counters
            .wanted_from_plus_one
            .load(Ordering::Relaxed)
            .saturating_sub(1);
        if job.frame_id < wanted_from {
            counters.skipped.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(frame_id = job.frame_id, "frame no longer wanted: skipped");
            continue;
        }
        let started = Instant::now();
        let input = DetectionInput::new(job.frame_id, job.timestamp, &job.image);
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| detector.detect(&input)));
        let detector_time = started.elapsed();
        let result = match outcome {
            Ok(Ok(detections)) => {
                counters.completed.fetch_add(1, Ordering::Relaxed);
                FrameDetections {
                    frame_id: job.frame_id,
                    detections,
                    status: DetectionStatus::Ok,
                    detector_time,
                }
            }
            Ok(Err(error)) => {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(frame_id = job.frame_id, detector = name, kind = %error.kind(), "detector failed: {error}");
                FrameDetections {
                    frame_id: job.frame_id,
                    detections: Vec::new(),
                    status: DetectionStatus::Failed {
                        kind: error.kind(),
                        message: error.to_string(),
                    },
                    detector_time,
                }
            }
            Err(panic) => {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                let message = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".to_string());
                tracing::error!(
                    frame_id = job.frame_id,
                    detector = name,
                    "detector panicked: {message}"
                );
                FrameDetections {
                    frame_id: job.frame_id,
                    detections: Vec::new(),
                    status: DetectionStatus::Panicked(message),
                    detector_time,
                }
            }
        };
        if results.send(result).is_err() {
            return;
        }
    }
}
