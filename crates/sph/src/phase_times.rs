//! Where the wall-clock time of the steps goes: the seconds of each phase of
//! [`crate::Simulation::step`] (neighbour grid, wall pass, momentum, continuity, ...) summed
//! over the steps since the start or the last [`PhaseTimes::reset`], for run summaries and
//! performance work. One clock read per phase (tens of nanoseconds per step).

use std::time::Instant;

/// Seconds per phase of the steps, in the order the phases first ran.
#[derive(Debug, Clone, Default)]
pub struct PhaseTimes {
    last: Option<Instant>,
    totals: Vec<(&'static str, f64)>,
    steps: u64,
}

impl PhaseTimes {
    /// Starts the clock of a step.
    pub(crate) fn start_step(&mut self) {
        self.steps += 1;
        self.last = Some(Instant::now());
    }

    /// Books the time since the last mark (or the step's start) to `phase`.
    pub(crate) fn mark(&mut self, phase: &'static str) {
        let now = Instant::now();
        if let Some(t) = self.last {
            let dt = (now - t).as_secs_f64();
            match self.totals.iter_mut().find(|e| e.0 == phase) {
                Some(e) => e.1 += dt,
                None => self.totals.push((phase, dt)),
            }
        }
        self.last = Some(now);
    }

    /// Forgets the times so far (e.g. after warm-up steps).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// `(phase, seconds)` summed over the steps.
    pub fn phases(&self) -> &[(&'static str, f64)] {
        &self.totals
    }

    /// Steps timed.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Sum over the phases (s).
    pub fn total(&self) -> f64 {
        self.totals.iter().map(|e| e.1).sum()
    }

    /// One line: each phase's milliseconds per step and share of the total.
    pub fn report(&self) -> String {
        let total = self.total();
        let per_step = 1e3 / (self.steps.max(1) as f64);
        let mut s: Vec<String> = self
            .totals
            .iter()
            .map(|&(name, t)| {
                format!(
                    "{name} {:.2} ms ({:.1} %)",
                    t * per_step,
                    100.0 * t / total.max(f64::MIN_POSITIVE)
                )
            })
            .collect();
        s.push(format!("step {:.2} ms", total * per_step));
        s.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_book_the_time_between_them() {
        let mut t = PhaseTimes::default();
        t.mark("ignored before a step");
        assert!(t.phases().is_empty());
        for _ in 0..2 {
            t.start_step();
            std::thread::sleep(std::time::Duration::from_millis(2));
            t.mark("a");
            t.mark("b");
        }
        assert_eq!(t.steps(), 2);
        let p = t.phases();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].0, "a");
        assert!(p[0].1 >= 0.004, "{p:?}");
        assert!(p[1].1 < p[0].1);
        assert!((t.total() - p[0].1 - p[1].1).abs() < 1e-15);
        assert!(t.report().contains("a "), "{}", t.report());
        t.reset();
        assert!(t.phases().is_empty() && t.steps() == 0);
    }
}
