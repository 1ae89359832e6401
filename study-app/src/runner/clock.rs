//! The runner's clock: monotonic seconds for the session's timing, and the wall-clock time
//! its records carry. The lab window and the study server run on [`SystemClock`]; the
//! simulator and tests set a [`ManualClock`], so their sessions are reproducible to the byte.

use std::time::Instant;

/// Where a runner reads the time.
pub trait Clock {
    /// Monotonic seconds since the clock started.
    fn now_s(&self) -> f64;
    /// The wall-clock time now, as RFC 3339 UTC.
    fn utc(&self) -> String;
}

/// The computer's clocks: [`Instant`] since the session started, and the system's UTC time.
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    started: Instant,
}

impl SystemClock {
    pub fn new() -> Self {
        Self {
            started: Instant::now(),
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn utc(&self) -> String {
        crate::storage::utc_now()
    }
}

/// A clock that moves only when told: monotonic seconds from 0, and a wall clock that is
/// `epoch` plus those seconds.
#[derive(Debug, Clone, Copy)]
pub struct ManualClock {
    now_s: f64,
    epoch: time::OffsetDateTime,
}

impl ManualClock {
    /// A clock at 0 s whose wall-clock time starts at `epoch`.
    pub fn new(epoch: time::OffsetDateTime) -> Self {
        Self { now_s: 0.0, epoch }
    }

    /// Sets the time (monotonic seconds from the clock's start).
    pub fn set(&mut self, now_s: f64) {
        self.now_s = now_s;
    }
}

impl Clock for ManualClock {
    fn now_s(&self) -> f64 {
        self.now_s
    }

    fn utc(&self) -> String {
        (self.epoch + time::Duration::seconds_f64(self.now_s))
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default()
    }
}
