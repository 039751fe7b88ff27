//! Approximate time synchronisation of two message streams (colour and depth images), in the
//! spirit of `message_filters`' approximate-time policy but as TUM's `associate.py` pairs a
//! folder: each colour message is paired with the depth message closest in stamp, within
//! `max_difference` seconds, once a later depth message shows that no closer one can come.
//! Messages of either stream that can no longer be paired are dropped and counted; a message
//! older than the last emitted pair (out of order) is dropped and counted too.

use std::collections::VecDeque;

/// What the synchroniser dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SyncStats {
    /// Pairs emitted.
    pub pairs: usize,
    /// Colour messages dropped without a depth message within the tolerance.
    pub unpaired_rgb: usize,
    /// Depth messages dropped without a colour message within the tolerance.
    pub unpaired_depth: usize,
    /// Messages dropped because their stamp was not after the last emitted pair.
    pub out_of_order: usize,
    /// Messages dropped because a queue was full (the other stream stalled).
    pub overflow: usize,
}

/// Pairs two stamped streams (see the [module docs](self)).
#[derive(Debug)]
pub struct ApproximateSync<A, B> {
    max_difference: f64,
    capacity: usize,
    rgb: VecDeque<(f64, A)>,
    depth: VecDeque<(f64, B)>,
    last_emitted: Option<f64>,
    stats: SyncStats,
}

impl<A, B> ApproximateSync<A, B> {
    /// A synchroniser pairing stamps at most `max_difference` seconds apart, keeping at most
    /// `capacity` (at least 1) messages of each stream while waiting.
    pub fn new(max_difference: f64, capacity: usize) -> Self {
        Self {
            max_difference: if max_difference.is_finite() {
                max_difference.abs()
            } else {
                0.0
            },
            capacity: capacity.max(1),
            rgb: VecDeque::new(),
            depth: VecDeque::new(),
            last_emitted: None,
            stats: SyncStats::default(),
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> SyncStats {
        self.stats
    }

    /// Messages waiting (colour, depth).
    pub fn pending(&self) -> (usize, usize) {
        (self.rgb.len(), self.depth.len())
    }

    fn is_stale(&self, stamp: f64) -> bool {
        !stamp.is_finite() || self.last_emitted.is_some_and(|last| stamp <= last)
    }

    /// Adds a colour message stamped `stamp` (seconds); returns the pairs now complete.
    pub fn push_rgb(&mut self, stamp: f64, message: A) -> Vec<(f64, A, B)> {
        if self.is_stale(stamp) || self.rgb.back().is_some_and(|(t, _)| stamp <= *t) {
            self.stats.out_of_order += 1;
            return Vec::new();
        }
        if self.rgb.len() == self.capacity {
            self.rgb.pop_front();
            self.stats.overflow += 1;
        }
        self.rgb.push_back((stamp, message));
        self.drain(false)
    }

    /// Adds a depth message stamped `stamp` (seconds); returns the pairs now complete.
    pub fn push_depth(&mut self, stamp: f64, message: B) -> Vec<(f64, A, B)> {
        if self.is_stale(stamp) || self.depth.back().is_some_and(|(t, _)| stamp <= *t) {
            self.stats.out_of_order += 1;
            return Vec::new();
        }
        if self.depth.len() == self.capacity {
            self.depth.pop_front();
            self.stats.overflow += 1;
        }
        self.depth.push_back((stamp, message));
        self.drain(false)
    }

    /// The end of the streams: pairs what is waiting without waiting for later messages
    /// (what cannot be paired is dropped and counted).
    pub fn flush(&mut self) -> Vec<(f64, A, B)> {
        let out = self.drain(true);
        self.stats.unpaired_rgb += self.rgb.len();
        self.stats.unpaired_depth += self.depth.len();
        self.rgb.clear();
        self.depth.clear();
        out
    }

    fn drain(&mut self, at_end: bool) -> Vec<(f64, A, B)> {
        let mut out = Vec::new();
        while let Some(&(t_rgb, _)) = self.rgb.front() {
            // Depth too old for this colour message (and so for every later one): drop it.
            while self
                .depth
                .front()
                .is_some_and(|(t, _)| *t < t_rgb - self.max_difference)
            {
                self.depth.pop_front();
                self.stats.unpaired_depth += 1;
            }
            // The closest depth so far; it is final once a later depth exists (stamps grow).
            let Some(best) = (0..self.depth.len()).min_by(|&i, &j| {
                (self.depth[i].0 - t_rgb)
                    .abs()
                    .total_cmp(&(self.depth[j].0 - t_rgb).abs())
            }) else {
                break;
            };
            let t_best = self.depth[best].0;
            let later_depth = at_end || self.depth.back().is_some_and(|(t, _)| *t >= t_rgb);
            if (t_best - t_rgb).abs() <= self.max_difference {
                // A later colour message could still claim this depth more closely, as
                // associate.py would give it to the closer one: wait for it when it may come.
                let closer_rgb_possible = !at_end && t_best > t_rgb && self.rgb.len() < 2;
                if !later_depth || closer_rgb_possible {
                    break;
                }
                if let Some(&(t_next, _)) = self.rgb.get(1) {
                    if (t_best - t_next).abs() < (t_best - t_rgb).abs() {
                        // The next colour message is closer to this depth: this one has none.
                        self.rgb.pop_front();
                        self.stats.unpaired_rgb += 1;
                        continue;
                    }
                }
                let Some((_, rgb)) = self.rgb.pop_front() else {
                    break;
                };
                for _ in 0..best {
                    self.depth.pop_front();
                    self.stats.unpaired_depth += 1;
                }
                let Some((_, depth)) = self.depth.pop_front() else {
                    break;
                };
                self.last_emitted = Some(t_rgb.max(t_best));
                self.stats.pairs += 1;
                out.push((t_rgb, rgb, depth));
            } else if later_depth {
                // Every depth is out of tolerance and later ones only get further away.
                self.rgb.pop_front();
                self.stats.unpaired_rgb += 1;
            } else {
                break;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TUM's associate.py on the same stamps: each colour stamp with the closest depth stamp
    /// within the tolerance, closest pairs first, each stamp used once.
    fn associate(rgb: &[f64], depth: &[f64], max: f64) -> Vec<(usize, usize)> {
        let mut candidates = Vec::new();
        for (i, a) in rgb.iter().enumerate() {
            for (j, b) in depth.iter().enumerate() {
                if (a - b).abs() <= max {
                    candidates.push(((a - b).abs(), i, j));
                }
            }
        }
        candidates.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (mut used_a, mut used_b) = (vec![false; rgb.len()], vec![false; depth.len()]);
        let mut pairs = Vec::new();
        for (_, i, j) in candidates {
            if !used_a[i] && !used_b[j] {
                used_a[i] = true;
                used_b[j] = true;
                pairs.push((i, j));
            }
        }
        pairs.sort();
        pairs
    }

    fn run_interleaved(rgb: &[f64], depth: &[f64], max: f64) -> Vec<(usize, usize)> {
        let mut sync = ApproximateSync::new(max, 100);
        let mut events: Vec<(f64, bool, usize)> = rgb
            .iter()
            .enumerate()
            .map(|(i, t)| (*t, true, i))
            .chain(depth.iter().enumerate().map(|(j, t)| (*t, false, j)))
            .collect();
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut pairs = Vec::new();
        for (t, is_rgb, k) in events {
            let got = if is_rgb {
                sync.push_rgb(t, k)
            } else {
                sync.push_depth(t, k)
            };
            pairs.extend(got.into_iter().map(|(_, a, b)| (a, b)));
        }
        pairs
    }

    #[test]
    fn pairs_as_associate_py_on_jittered_streams() {
        // Colour at 30 Hz, depth at 30 Hz offset by a drifting 0-15 ms, a few depth frames
        // missing: every pair associate.py makes, and only those (except possibly the last,
        // which waits for a later message).
        let rgb: Vec<f64> = (0..60).map(|i| 100.0 + i as f64 / 30.0).collect();
        let depth: Vec<f64> = (0..60)
            .filter(|i| i % 17 != 5)
            .map(|i| 100.0 + i as f64 / 30.0 + 0.015 * ((i as f64) * 0.7).sin().abs())
            .collect();
        let expected = associate(&rgb, &depth, 0.02);
        let got = run_interleaved(&rgb, &depth, 0.02);
        assert!(expected.len() > 50);
        assert_eq!(&got[..], &expected[..got.len()]);
        assert!(
            got.len() + 1 >= expected.len(),
            "{} of {}",
            got.len(),
            expected.len()
        );
    }

    #[test]
    fn flush_pairs_the_last_waiting_messages() {
        let mut sync = ApproximateSync::new(0.02, 100);
        assert!(sync.push_depth(2.0, 0).is_empty());
        assert!(sync.push_rgb(1.99, 0).is_empty()); // a closer colour might still come
        let pairs = sync.flush();
        assert_eq!(pairs.len(), 1);
        assert_eq!(sync.pending(), (0, 0));
    }

    #[test]
    fn one_stream_late_by_many_frames_still_pairs() {
        // All colour messages first, then all depth (a slow depth pipeline).
        let rgb: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        let depth: Vec<f64> = (0..10).map(|i| i as f64 * 0.1 + 0.004).collect();
        let mut sync = ApproximateSync::new(0.02, 100);
        for (i, t) in rgb.iter().enumerate() {
            assert!(sync.push_rgb(*t, i).is_empty());
        }
        let mut pairs = Vec::new();
        for (j, t) in depth.iter().enumerate() {
            pairs.extend(sync.push_depth(*t, j).into_iter().map(|(_, a, b)| (a, b)));
        }
        // The last depth could still meet a closer colour message: it waits for the end.
        assert_eq!(pairs, (0..9).map(|i| (i, i)).collect::<Vec<_>>());
        pairs.extend(sync.flush().into_iter().map(|(_, a, b)| (a, b)));
        assert_eq!(pairs, (0..10).map(|i| (i, i)).collect::<Vec<_>>());
    }

    #[test]
    fn unpairable_and_out_of_order_messages_are_dropped_and_counted() {
        let mut sync = ApproximateSync::new(0.02, 100);
        assert!(sync.push_rgb(1.0, "a").is_empty());
        // No depth near 1.0: a depth at 1.5 shows none can come.
        assert!(sync.push_depth(1.5, "x").is_empty());
        assert_eq!(sync.stats().unpaired_rgb, 1);
        assert!(sync.push_rgb(1.51, "b").is_empty());
        let pairs = sync.push_depth(1.6, "y");
        assert_eq!(pairs.len(), 1);
        assert_eq!((pairs[0].1, pairs[0].2), ("b", "x"));
        // Older than the emitted pair, NaN, or not increasing: dropped.
        assert!(sync.push_rgb(1.2, "c").is_empty());
        assert!(sync.push_rgb(f64::NAN, "d").is_empty());
        assert!(sync.push_depth(1.6, "z").is_empty());
        assert_eq!(sync.stats().out_of_order, 3);
        assert_eq!(sync.stats().pairs, 1);
    }

    #[test]
    fn a_stalled_stream_overflows_the_bounded_queue() {
        let mut sync: ApproximateSync<usize, usize> = ApproximateSync::new(0.02, 3);
        for i in 0..5 {
            assert!(sync.push_rgb(i as f64, i).is_empty());
        }
        assert_eq!(sync.pending(), (3, 0));
        assert_eq!(sync.stats().overflow, 2);
    }
}
