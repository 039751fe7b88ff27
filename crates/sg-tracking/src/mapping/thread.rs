//! [`LocalMapper`]: local mapping on its own thread.
//!
//! The tracker inserts a keyframe into the shared map and [`submit`](LocalMapper::submit)s its
//! id; the thread takes ids from an unbounded crossbeam channel one at a time and runs
//! [`LocalMapping::process_keyframe`] on each. While it works it does not "accept keyframes"
//! ([`is_idle`](LocalMapper::is_idle) is false), which the tracker's keyframe decision reads
//! as ORB-SLAM2's does. Submitting a keyframe raises the abort flag, so a running bundle
//! adjustment stops after its current iteration and the new keyframe is served first; steps
//! 3-5 are skipped while keyframes wait. Tracking never waits for the thread except through
//! the short map locks; [`wait_idle`](LocalMapper::wait_idle) blocks until the queue is
//! drained (for end of sequence). Dropping the mapper stops and joins the thread.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender};
use parking_lot::Mutex;

use super::{KeyFrameMappingReport, LocalMapping, LocalMappingSettings};
use crate::data::{KeyFrameId, SharedMap};

#[derive(Debug, Default)]
struct Shared {
    abort: AtomicBool,
    stop: AtomicBool,
    /// Keyframes submitted and not yet finished.
    pending: AtomicUsize,
    reports: Mutex<Vec<KeyFrameMappingReport>>,
}

/// Handle to the local-mapping thread (module docs).
#[derive(Debug)]
pub struct LocalMapper {
    sender: Option<Sender<KeyFrameId>>,
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl LocalMapper {
    /// Starts the thread on `map`.
    pub fn spawn(map: SharedMap, settings: LocalMappingSettings) -> std::io::Result<Self> {
        let (sender, receiver) = crossbeam_channel::unbounded::<KeyFrameId>();
        let shared = Arc::new(Shared::default());
        let worker_shared = shared.clone();
        let mapping = LocalMapping::new(map, settings);
        let handle = std::thread::Builder::new()
            .name("sg-local-mapping".into())
            .spawn(move || run(mapping, receiver, worker_shared))?;
        Ok(Self {
            sender: Some(sender),
            shared,
            handle: Some(handle),
        })
    }

    /// Queues keyframe `id` (already in the map) and interrupts a running bundle adjustment.
    pub fn submit(&self, id: KeyFrameId) {
        if let Some(sender) = &self.sender {
            self.shared.pending.fetch_add(1, Ordering::SeqCst);
            self.shared.abort.store(true, Ordering::SeqCst);
            if sender.send(id).is_err() {
                self.shared.pending.fetch_sub(1, Ordering::SeqCst);
            }
        }
    }

    /// True when the thread waits for work (ORB-SLAM2's "accepts keyframes").
    pub fn is_idle(&self) -> bool {
        self.shared.pending.load(Ordering::SeqCst) == 0
    }

    /// Keyframes submitted and not yet taken up by the thread.
    pub fn queued(&self) -> usize {
        self.sender.as_ref().map_or(0, Sender::len)
    }

    /// Asks a running bundle adjustment to stop after its current iteration.
    pub fn interrupt_ba(&self) {
        self.shared.abort.store(true, Ordering::SeqCst);
    }

    /// Blocks until every submitted keyframe has been processed (or the thread has died).
    pub fn wait_idle(&self) {
        while self.shared.pending.load(Ordering::SeqCst) > 0
            && self.handle.as_ref().is_some_and(|h| !h.is_finished())
        {
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// Reports of the keyframes processed so far, in processing order.
    pub fn reports(&self) -> Vec<KeyFrameMappingReport> {
        self.shared.reports.lock().clone()
    }
}

impl Drop for LocalMapper {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.abort.store(true, Ordering::SeqCst);
        // Closing the channel ends the thread's loop; queued keyframes are dropped.
        self.sender = None;
        if let Some(handle) = self.handle.take() {
            // A panic in the thread has already been reported on stderr; nothing to add.
            let _ = handle.join();
        }
    }
}

fn run(mapping: LocalMapping, receiver: Receiver<KeyFrameId>, shared: Arc<Shared>) {
    while let Ok(id) = receiver.recv() {
        if shared.stop.load(Ordering::SeqCst) {
            break;
        }
        shared.abort.store(false, Ordering::SeqCst);
        let more_waiting = || !receiver.is_empty();
        let report = mapping.process_keyframe(id, &more_waiting, Some(&shared.abort));
        shared.reports.lock().push(report);
        shared.pending.fetch_sub(1, Ordering::SeqCst);
    }
}
