//! The output events of a run (rows, frames, checkpoints, the end time) and the dense output
//! between two steps: the state at an event time is the cubic Hermite interpolant of the states
//! and velocities at the step's ends ([`crate::integrate::explicit::hermite`], third order), so
//! output times never shorten a step (the module docs of [`crate::run::driver`]).

use crate::model::system::{SimError, System};
use crate::scene::Scene;
use crate::Vec3;

/// The output events of a run: rows, frames, checkpoints, and the end time.
pub(super) struct Events {
    pub every: f64,
    pub frames_every: f64,
    pub checkpoint_every: f64,
    pub t_max: f64,
    /// Events within this of each other, or of a step's end, are one.
    pub tol: f64,
    pub next_row: u64,
    pub next_frame: u64,
    pub next_ck: u64,
}

/// Which events fire at an event time ([`Events::due`]).
pub(super) struct Due {
    /// A row of the row interval.
    pub on_row: bool,
    /// The end time `t_max` (a row too).
    pub at_end: bool,
    /// A row: `on_row || at_end`.
    pub is_row: bool,
    pub is_frame: bool,
    pub is_ck: bool,
}

impl Events {
    /// A fresh run's events (the first row and frame at 0, the first checkpoint after one
    /// interval).
    pub fn new(scene: &Scene) -> Events {
        let t_max = scene.stop.t_max;
        Events {
            every: scene.output.every,
            frames_every: scene.output.frames_every,
            checkpoint_every: scene.output.checkpoint_every,
            t_max,
            // Relative to the row interval, but never above 1e-9 t_max: with `output.every` far
            // above `t_max` (1e10 with t_max = 50), a tolerance of the interval's size would end
            // the run early and report t_max reached.
            tol: 1e-9 * scene.output.every.min(t_max),
            next_row: 0,
            next_frame: 0,
            next_ck: 1,
        }
    }

    pub fn row_time(&self, k: u64) -> f64 {
        k as f64 * self.every
    }

    pub fn frame_time(&self, k: u64) -> f64 {
        if self.frames_every > 0.0 {
            k as f64 * self.frames_every
        } else if k == 0 {
            0.0
        } else {
            f64::INFINITY
        }
    }

    pub fn ck_time(&self, k: u64) -> f64 {
        if self.checkpoint_every > 0.0 {
            k as f64 * self.checkpoint_every
        } else {
            f64::INFINITY
        }
    }

    /// Mark every row, frame and checkpoint at or before `t` (within the tolerance) done.
    /// Closed form, not one event at a time: an interval far below the time (a checkpoint
    /// interval of 1e-300, say) must not loop for ever.
    pub fn skip_past(&mut self, t: f64) {
        let t = t + self.tol;
        self.next_row = first_after(self.every, t, self.next_row);
        self.next_ck = first_after(self.checkpoint_every, t, self.next_ck);
        self.next_frame = if self.frames_every > 0.0 {
            first_after(self.frames_every, t, self.next_frame)
        } else if self.next_frame == 0 && t >= 0.0 {
            1
        } else {
            self.next_frame
        };
    }

    /// The next event time.
    pub fn next(&self) -> f64 {
        self.row_time(self.next_row)
            .min(self.frame_time(self.next_frame))
            .min(self.ck_time(self.next_ck))
            .min(self.t_max)
    }

    /// The events due at `te` (the earliest pending one): every kind due within the tolerance
    /// fires now.
    pub fn due(&self, te: f64) -> Due {
        let on_row = self.row_time(self.next_row) <= te + self.tol;
        let at_end = self.t_max <= te + self.tol;
        Due {
            on_row,
            at_end,
            is_row: on_row || at_end,
            is_frame: self.frame_time(self.next_frame) <= te + self.tol,
            is_ck: self.ck_time(self.next_ck) <= te + self.tol,
        }
    }
}

/// The first `k >= k0` with `k * interval > t` (`k0` for an interval that is not positive and
/// finite). From `floor(t / interval)`, corrected for round-off by a bounded number of steps:
/// never a loop over the events themselves (`output.every = 1e308` or a tiny interval).
pub(super) fn first_after(interval: f64, t: f64, k0: u64) -> u64 {
    if !(interval > 0.0 && interval.is_finite() && t.is_finite()) {
        return k0;
    }
    // `as` saturates: a quotient beyond u64 is u64::MAX, and a negative one 0
    let mut k = ((t / interval).floor() as u64).max(k0);
    for _ in 0..4 {
        if k > k0 && (k - 1) as f64 * interval > t {
            k -= 1;
        } else if k as f64 * interval <= t && k < u64::MAX {
            k += 1;
        } else {
            break;
        }
    }
    k
}

/// One step's ends for dense output: state and time before and after, derivatives when known.
pub(super) struct Interval<'a> {
    pub t0: f64,
    pub x0: &'a [Vec3],
    pub f0: Option<&'a [Vec3]>,
    pub t1: f64,
    pub x1: &'a [Vec3],
    pub f1: Option<&'a [Vec3]>,
}

/// The dense output of one step: the velocities at its ends, evaluated once when an event
/// between them needs them.
pub(super) struct Dense {
    f: [Vec<Vec3>; 2],
    have: [bool; 2],
}

impl Dense {
    /// Buffers for `n` nodes.
    pub fn new(n: usize) -> Dense {
        Dense { f: [vec![[0.0; 3]; n], vec![[0.0; 3]; n]], have: [false; 2] }
    }

    /// Start the interval `iv`: its known end derivatives.
    pub fn begin(&mut self, iv: &Interval<'_>) {
        self.have = [iv.f0.is_some(), iv.f1.is_some()];
        if let Some(f) = iv.f0 {
            self.f[0].copy_from_slice(f);
        }
        if let Some(f) = iv.f1 {
            self.f[1].copy_from_slice(f);
        }
    }

    /// The state at `te` in `iv` into `xe`: an end state within `tol` of an end (or for an
    /// interval of no length), else the cubic Hermite interpolant (velocities evaluated by
    /// `sys` where not known).
    pub fn state_at(
        &mut self,
        iv: &Interval<'_>,
        te: f64,
        tol: f64,
        sys: &mut System,
        xe: &mut [Vec3],
    ) -> Result<(), SimError> {
        let h = iv.t1 - iv.t0;
        if (iv.t1 - te).abs() <= tol || h <= 0.0 {
            xe.copy_from_slice(iv.x1);
        } else if (te - iv.t0).abs() <= tol {
            xe.copy_from_slice(iv.x0);
        } else {
            for (k, x) in [iv.x0, iv.x1].into_iter().enumerate() {
                if !self.have[k] {
                    sys.velocity(x, &mut self.f[k])?;
                    self.have[k] = true;
                }
            }
            let theta = ((te - iv.t0) / h).clamp(0.0, 1.0);
            crate::integrate::explicit::hermite(iv.x0, &self.f[0], iv.x1, &self.f[1], h, theta, xe);
        }
        Ok(())
    }
}
