//! Steady-state detection of the mean velocity.

use crate::UnitCellError;
use std::collections::VecDeque;

/// Declares steady state when the relative spread of the sampled quantity over the last
/// `window` seconds of simulated time, `(max - min) / |latest|`, is below `tolerance`.
///
/// The window must be fully covered by samples, so the detector never stops before `window`
/// seconds have been sampled. For a start-up `u(t) = U (1 - exp(-t / tau))` the spread over the
/// window is `exp(-t/tau) (exp(w/tau) - 1) / (1 - exp(-t/tau))`, monotonically decreasing: the
/// detector stops at the first sample where that is below `tolerance`, never during the
/// transient.
#[derive(Debug, Clone)]
pub struct SteadyStateDetector {
    /// Window of simulated time (s).
    pub window: f64,
    /// Largest accepted relative spread over the window (-).
    pub tolerance: f64,
    samples: VecDeque<(f64, f64)>,
}

impl SteadyStateDetector {
    /// A detector over `window` seconds with relative tolerance `tolerance`.
    pub fn new(window: f64, tolerance: f64) -> Result<Self, UnitCellError> {
        if !(window.is_finite() && window > 0.0) {
            return Err(UnitCellError::InvalidOptions(format!(
                "steady-state window must be positive, found {window} s"
            )));
        }
        if !(tolerance.is_finite() && tolerance > 0.0 && tolerance < 1.0) {
            return Err(UnitCellError::InvalidOptions(format!(
                "steady-state tolerance must be in (0, 1), found {tolerance}"
            )));
        }
        Ok(Self {
            window,
            tolerance,
            samples: VecDeque::new(),
        })
    }

    /// Forgets every sample (e.g. after the drive changed).
    pub fn reset(&mut self) {
        self.samples.clear();
    }

    /// Relative spread over the window, `None` until the window is covered.
    pub fn relative_change(&self) -> Option<f64> {
        let (&(t0, _), &(t1, u1)) = (self.samples.front()?, self.samples.back()?);
        if t1 - t0 < self.window * (1.0 - 1e-12) {
            return None;
        }
        let (lo, hi) = self
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
                (a.min(s.1), b.max(s.1))
            });
        Some((hi - lo) / u1.abs().max(f64::MIN_POSITIVE))
    }

    /// Adds the sample `(time (s), value)` and returns true when steady.
    pub fn push(&mut self, time: f64, value: f64) -> bool {
        self.samples.push_back((time, value));
        // The relative slack keeps uniformly spaced samples from widening the window by one sample
        // through rounding.
        while self.samples.len() >= 2 && self.samples[1].0 <= time - self.window * (1.0 - 1e-9) {
            self.samples.pop_front();
        }
        self.relative_change()
            .is_some_and(|c| c.is_finite() && c < self.tolerance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exponential start-up: the detector stops within one sample of the analytic first time
    /// the windowed spread falls below the tolerance, never before.
    #[test]
    fn stops_once_converged_not_during_transient() {
        let (tau, w, tol, ds) = (0.3, 0.5, 1e-3, 0.001);
        let mut d = SteadyStateDetector::new(w, tol).unwrap();
        let spread = |t: f64| (-t / tau).exp() * ((w / tau).exp() - 1.0) / (1.0 - (-t / tau).exp());
        let mut stop = None;
        for i in 1..100_000 {
            let t = i as f64 * ds;
            if d.push(t, 1.0 - (-t / tau).exp()) {
                stop = Some(t);
                break;
            }
            assert!(t < w || spread(t) >= tol * (1.0 - 1e-9) || t - w < ds);
        }
        let stop = stop.expect("converges");
        // Analytic first crossing: exp(-t/tau)(exp(w/tau) - 1) ~ tol (1 - exp(-t/tau)).
        let mut t_star = w;
        while spread(t_star) >= tol {
            t_star += ds / 10.0;
        }
        assert!(
            (stop - t_star).abs() <= 1.5 * ds,
            "stop {stop}, expected {t_star}"
        );
    }

    #[test]
    fn needs_a_full_window_and_valid_settings() {
        let mut d = SteadyStateDetector::new(1.0, 1e-3).unwrap();
        assert!(!d.push(0.0, 1.0));
        assert!(!d.push(0.5, 1.0));
        assert!(d.push(1.0, 1.0));
        d.reset();
        assert!(d.relative_change().is_none());
        assert!(SteadyStateDetector::new(0.0, 1e-3).is_err());
        assert!(SteadyStateDetector::new(1.0, 2.0).is_err());
    }
}
