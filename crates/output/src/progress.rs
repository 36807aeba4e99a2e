//! Progress report of a running simulation.
//!
//! On a terminal (stderr is a tty) an indicatif bar shows simulated time / end time, the step,
//! steps per second and the estimated time left; otherwise (log file, CI) a plain line such as
//! `fill: t = 0.1234 s / 1 s (12 %), step 1200, 350 steps/s, ETA 20 s` is written to stderr at
//! most every 5 s of wall time. This is the only thing the crate ever prints.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Resolution of the bar: positions are fractions of the end time in units of 1e-4.
const BAR_LEN: u64 = 10_000;
/// Minimum wall time between two redraws of the bar.
const BAR_REFRESH: Duration = Duration::from_millis(100);
/// Default wall time between two plain lines.
pub const LINE_INTERVAL: Duration = Duration::from_secs(5);

enum Sink {
    Bar(ProgressBar),
    Lines(Box<dyn Write + Send>),
    Hidden,
}

/// Reports the progress of a run towards `end_time` (simulated seconds).
pub struct Progress {
    end_time: f64,
    label: String,
    sink: Sink,
    interval: Duration,
    start: Instant,
    start_state: Option<(f64, u64)>,
    last_report: Option<Instant>,
    last: (f64, u64),
    finished: bool,
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress")
            .field("end_time", &self.end_time)
            .field("label", &self.label)
            .field("last", &self.last)
            .finish_non_exhaustive()
    }
}

impl Progress {
    /// A progress report towards simulated time `end_time` (s), labelled `label` (e.g. the case
    /// name): a bar if stderr is a terminal, plain lines every 5 s otherwise.
    pub fn new(end_time: f64, label: &str) -> Self {
        let sink = if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(Some(BAR_LEN), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template("{prefix} [{bar:30.cyan/blue}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(label.to_string());
            Sink::Bar(bar)
        } else {
            Sink::Lines(Box::new(std::io::stderr()))
        };
        Self::with_sink(end_time, label, sink, LINE_INTERVAL)
    }

    /// A progress report that shows nothing (tests, `--quiet`).
    pub fn hidden(end_time: f64) -> Self {
        Self::with_sink(end_time, "", Sink::Hidden, LINE_INTERVAL)
    }

    /// Plain lines to `writer`, at most one per `interval` of wall time.
    pub fn with_writer(
        end_time: f64,
        label: &str,
        writer: Box<dyn Write + Send>,
        interval: Duration,
    ) -> Self {
        Self::with_sink(end_time, label, Sink::Lines(writer), interval)
    }

    fn with_sink(end_time: f64, label: &str, sink: Sink, interval: Duration) -> Self {
        Self {
            end_time,
            label: label.to_string(),
            sink,
            interval,
            start: Instant::now(),
            start_state: None,
            last_report: None,
            last: (0.0, 0),
            finished: false,
        }
    }

    /// Records that the run reached simulated time `sim_time` (s) at step `step`. Cheap enough
    /// to call every step: the display is refreshed only when due.
    pub fn update(&mut self, sim_time: f64, step: u64) {
        self.last = (sim_time, step);
        let now = Instant::now();
        if self.start_state.is_none() {
            self.start_state = Some((sim_time, step));
            self.start = now;
        }
        let due = match (&self.sink, self.last_report) {
            (Sink::Hidden, _) => false,
            (Sink::Bar(_), None) => true,
            (Sink::Bar(_), Some(t)) => now.duration_since(t) >= BAR_REFRESH,
            (Sink::Lines(_), last) => {
                now.duration_since(last.unwrap_or(self.start)) >= self.interval
            }
        };
        if due {
            self.last_report = Some(now);
            self.report(now);
        }
    }

    fn rates(&self, now: Instant) -> (f64, Option<f64>) {
        let wall = now.duration_since(self.start).as_secs_f64();
        estimate(
            self.start_state.unwrap_or(self.last),
            self.last,
            self.end_time,
            wall,
        )
    }

    fn report(&mut self, now: Instant) {
        let (t, step) = self.last;
        let (steps_per_s, eta) = self.rates(now);
        match &mut self.sink {
            Sink::Hidden => {}
            Sink::Bar(bar) => {
                let fraction = fraction(t, self.end_time);
                bar.set_position((fraction * BAR_LEN as f64) as u64);
                bar.set_message(status_body(t, self.end_time, step, steps_per_s, eta));
            }
            Sink::Lines(w) => {
                let line = status_line(&self.label, t, self.end_time, step, steps_per_s, eta);
                // Progress is best effort: a closed stderr must not stop the run.
                let _ = writeln!(w, "{line}");
                let _ = w.flush();
            }
        }
    }

    /// Ends the report: the bar is completed, or a final line with the wall time is written.
    pub fn finish(&mut self) {
        if self.finished {
            return;
        }
        self.finished = true;
        let now = Instant::now();
        let (t, step) = self.last;
        let wall = now.duration_since(self.start).as_secs_f64();
        let (steps_per_s, _) = self.rates(now);
        let done = format!(
            "t = {} s / {} s, {step} steps in {}, {} steps/s",
            sig(t),
            sig(self.end_time),
            duration(wall),
            sig(steps_per_s)
        );
        match &mut self.sink {
            Sink::Hidden => {}
            Sink::Bar(bar) => {
                bar.set_position((fraction(t, self.end_time) * BAR_LEN as f64) as u64);
                bar.finish_with_message(done);
            }
            Sink::Lines(w) => {
                let prefix = if self.label.is_empty() {
                    String::new()
                } else {
                    format!("{}: ", self.label)
                };
                let _ = writeln!(w, "{prefix}done, {done}");
                let _ = w.flush();
            }
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Sink::Bar(bar) = &self.sink {
            if !self.finished {
                bar.abandon();
            }
        }
    }
}

/// Steps per second and estimated wall time left (s) from the state `(t0, step0)` at the
/// first update, the current state `(t, step)` and the wall time `wall` (s) between them,
/// assuming the simulated time keeps advancing at its average rate so far.
fn estimate(
    first: (f64, u64),
    current: (f64, u64),
    end_time: f64,
    wall: f64,
) -> (f64, Option<f64>) {
    let ((t0, step0), (t, step)) = (first, current);
    if wall <= 0.0 {
        return (0.0, None);
    }
    let steps_per_s = step.saturating_sub(step0) as f64 / wall;
    let sim_rate = (t - t0) / wall;
    let eta = (sim_rate > 0.0).then(|| ((end_time - t) / sim_rate).max(0.0));
    (steps_per_s, eta)
}

fn fraction(t: f64, end: f64) -> f64 {
    if end > 0.0 && t.is_finite() {
        (t / end).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// `x` with 4 significant digits, without trailing zeros (`0.1234`, `1`, `2.5e-6`).
fn sig(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (1e3..1e6).contains(&a) {
        format!("{x:.0}")
    } else if (1e-3..1e3).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        format!("{m}e{e}")
    }
}

/// A wall-clock duration for humans: `20 s`, `3 min 20 s`, `2 h 05 min`.
fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s < 60 {
        format!("{s} s")
    } else if s < 3600 {
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        format!("{} h {:02} min", s / 3600, (s % 3600) / 60)
    }
}

fn status_body(t: f64, end: f64, step: u64, steps_per_s: f64, eta: Option<f64>) -> String {
    let eta = eta.map_or_else(|| "?".to_string(), duration);
    format!(
        "t = {} s / {} s ({:.0} %), step {step}, {} steps/s, ETA {eta}",
        sig(t),
        sig(end),
        100.0 * fraction(t, end),
        sig(steps_per_s)
    )
}

/// The plain progress line, e.g.
/// `fill: t = 0.1234 s / 1 s (12 %), step 1200, 350 steps/s, ETA 20 s`.
pub fn status_line(
    label: &str,
    t: f64,
    end: f64,
    step: u64,
    steps_per_s: f64,
    eta: Option<f64>,
) -> String {
    let body = status_body(t, end, step, steps_per_s, eta);
    if label.is_empty() {
        body
    } else {
        format!("{label}: {body}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl Shared {
        fn text(&self) -> String {
            String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
        }
    }

    #[test]
    fn status_line_format() {
        assert_eq!(
            status_line("fill", 0.1234, 1.0, 1200, 350.0, Some(20.0)),
            "fill: t = 0.1234 s / 1 s (12 %), step 1200, 350 steps/s, ETA 20 s"
        );
        assert_eq!(
            status_line("", 2.6e-6, 1e-4, 3, 12345.6, None),
            "t = 2.6e-6 s / 1e-4 s (3 %), step 3, 12346 steps/s, ETA ?"
        );
        assert_eq!(duration(200.0), "3 min 20 s");
        assert_eq!(duration(7500.0), "2 h 05 min");
        assert_eq!(sig(1.0 / 3.0), "0.3333");
        assert_eq!(sig(-42.0), "-42");
    }

    #[test]
    fn plain_lines_are_throttled() {
        let out = Shared::default();
        // A long interval: no line during the run, only the final one.
        let mut p = Progress::with_writer(
            1.0,
            "case",
            Box::new(out.clone()),
            Duration::from_secs(3600),
        );
        for k in 0..1000 {
            p.update(k as f64 * 1e-3, k);
        }
        assert_eq!(out.text(), "");
        p.finish();
        p.finish();
        let text = out.text();
        assert_eq!(text.lines().count(), 1, "{text}");
        assert!(
            text.starts_with("case: done, t = 0.999 s / 1 s, 999 steps in"),
            "{text}"
        );

        // A zero interval: a line each update, with the documented fields.
        let out = Shared::default();
        let mut p = Progress::with_writer(2.0, "run", Box::new(out.clone()), Duration::ZERO);
        p.update(0.0, 0);
        std::thread::sleep(Duration::from_millis(20));
        p.update(0.5, 100);
        let text = out.text();
        let last = text.lines().last().unwrap();
        assert!(
            last.starts_with("run: t = 0.5 s / 2 s (25 %), step 100, "),
            "{last}"
        );
        assert!(
            last.contains(" steps/s, ETA ") && last.ends_with(" s"),
            "{last}"
        );
    }

    #[test]
    fn rates_and_eta() {
        // 0.2 s of simulated time and 500 steps in 10 s of wall time, 0.6 s left to simulate.
        let (rate, eta) = estimate((0.1, 100), (0.3, 600), 0.9, 10.0);
        assert!((rate - 50.0).abs() < 1e-12);
        assert!((eta.unwrap() - 30.0).abs() < 1e-9);
        assert_eq!(estimate((0.1, 0), (0.1, 0), 1.0, 0.0), (0.0, None));
        assert_eq!(
            estimate((0.1, 0), (0.1, 5), 1.0, 1.0).1,
            None,
            "no progress, no ETA"
        );
        assert_eq!(
            estimate((0.0, 0), (2.0, 5), 1.0, 1.0).1,
            Some(0.0),
            "past the end"
        );
    }

    #[test]
    fn hidden_prints_nothing() {
        let mut p = Progress::hidden(1.0);
        p.update(0.5, 10);
        p.finish();
    }
}
