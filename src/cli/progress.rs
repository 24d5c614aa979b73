//! The progress display of the long commands (`run`, `steady`, `continue`, `sweep`).
//!
//! On a terminal (stderr is a TTY and `TERM` is not `dumb`) a bar at the bottom of the screen:
//! its position is the fraction done towards the stop that will come, its message the state,
//! with an ETA where the fraction grows steadily; log lines are printed above it
//! ([`Display::line`]). Elsewhere (a log file, a batch job) no bar: the same information as plain
//! log lines, at the command's own events. `-q` shows neither (errors and the final summary stay).
//!
//! ETA: `elapsed (1 - f) / f` for the fraction `f` done, shown once `f >= 2%` and 2 s have
//! passed. For a run, `f = max(f_t, f_r)`: `f_t = (t - t0) / (t_max - t0)` the time towards
//! `stop.t_max`, `f_r = ln(r0 / r) / ln(r0 / steady_tol)` the steady-state residual's way down
//! (log scale) from its largest value `r0` so far to `stop.steady_tol`. A steady state is
//! approached exponentially (`r ~ e^(-s t)`, `s` the slowest decay rate), so `f_r` grows
//! linearly in time and the ETA is that of the residual test (the `stop.steady_window` after
//! it adds at most that much time). `f` is kept monotone.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// A progress display (see the module docs).
pub struct Display {
    bar: Option<ProgressBar>,
    quiet: bool,
    start: Instant,
    frac: f64,
}

/// Whether a bar can be drawn: stderr is a terminal that is not `dumb`.
pub fn is_terminal() -> bool {
    std::io::stderr().is_terminal() && std::env::var("TERM").map(|t| t != "dumb").unwrap_or(true)
}

impl Display {
    /// A display; a bar only on a terminal and when not `quiet`.
    pub fn new(quiet: bool) -> Display {
        let bar = (!quiet && is_terminal()).then(|| {
            let b = ProgressBar::new(1000);
            b.set_style(
                ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            b.enable_steady_tick(std::time::Duration::from_millis(500));
            b
        });
        Display { bar, quiet, start: Instant::now(), frac: 0.0 }
    }

    /// Whether there is a bar (else progress goes into plain lines).
    pub fn has_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// Print a line (above the bar), unless quiet.
    pub fn line(&self, s: &str) {
        if !self.quiet {
            super::eprint_line(self.bar.as_ref(), s);
        }
    }

    /// Set the fraction done (kept monotone; `None`: unknown) and the bar's message.
    pub fn set(&mut self, frac: Option<f64>, msg: &str) {
        if let Some(f) = frac.filter(|f| f.is_finite()) {
            self.frac = self.frac.max(f.clamp(0.0, 1.0));
        }
        if let Some(b) = &self.bar {
            b.set_position((self.frac * 1000.0) as u64);
            b.set_message(msg.to_string());
        }
    }

    /// The estimated time left, as text (`ETA 1m 05s`), when it can be estimated.
    pub fn eta(&self) -> Option<String> {
        let el = self.start.elapsed().as_secs_f64();
        if self.frac < 0.02 || el < 2.0 || self.frac >= 1.0 {
            return None;
        }
        Some(format!("ETA {}", duration(el * (1.0 - self.frac) / self.frac)))
    }

    /// Remove the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// `42 s`, `3m 05s`, `2h 10m`.
pub fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// The fraction of the way from residual `r0` down to `tol` that `r` has gone, on a log scale.
pub fn log_fraction(r0: f64, r: f64, tol: f64) -> Option<f64> {
    (r0 > tol && r > 0.0 && tol > 0.0).then(|| ((r0 / r).ln() / (r0 / tol).ln()).clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_and_durations() {
        assert_eq!(log_fraction(1.0, 1e-2, 1e-4), Some(0.5));
        assert_eq!(log_fraction(1e-5, 1e-6, 1e-4), None);
        assert_eq!(duration(65.0), "1m 05s");
        assert_eq!(duration(7300.0), "2h 01m");
        let mut d = Display::new(true);
        d.set(Some(0.5), "");
        d.set(Some(0.2), "");
        assert_eq!(d.frac, 0.5);
    }
}
