//! A criterion measurement of the process's CPU time (`CLOCK_PROCESS_CPUTIME_ID`: every thread
//! of the process, the OpenCV pool's and our helpers' included), so that figures taken on a
//! machine loaded by other work compare the work done, not the share of the cores obtained.

use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};

/// Process CPU time as a criterion measurement (reported like wall time, in time units).
pub struct ProcessCpuTime;

fn process_cpu() -> Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for clock_gettime to fill.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

impl Measurement for ProcessCpuTime {
    type Intermediate = Duration;
    type Value = Duration;

    fn start(&self) -> Self::Intermediate {
        process_cpu()
    }

    fn end(&self, start: Self::Intermediate) -> Self::Value {
        process_cpu().saturating_sub(start)
    }

    fn add(&self, a: &Self::Value, b: &Self::Value) -> Self::Value {
        *a + *b
    }

    fn zero(&self) -> Self::Value {
        Duration::ZERO
    }

    fn to_f64(&self, value: &Self::Value) -> f64 {
        value.as_nanos() as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        WallTime.formatter()
    }
}
