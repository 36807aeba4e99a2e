//! `resinflow validate` and `resinflow bench`.

use std::process::ExitCode;
use verify::{ErrorKind, Row};

fn format_error(r: &Row) -> String {
    match r.kind {
        ErrorKind::Relative => format!("{:.3} %", 100.0 * r.error),
        ErrorKind::Absolute => format!("{:.3e}", r.error),
    }
}

fn format_tolerance(r: &Row) -> String {
    match r.kind {
        ErrorKind::Relative => format!("{:.3} %", 100.0 * r.tolerance),
        ErrorKind::Absolute => format!("{:.3e}", r.tolerance),
    }
}

/// The verification table as text, one row per compared quantity.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<28} {:<44} {:>13} {:>13} {:>11} {:>11}  {}\n",
        "case", "quantity", "reference", "result", "error", "tolerance", "status"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:<44} {:>13.6e} {:>13.6e} {:>11} {:>11}  {}\n",
            r.case,
            r.quantity,
            r.reference,
            r.result,
            format_error(r),
            format_tolerance(r),
            if r.passed() { "PASS" } else { "FAIL" }
        ));
    }
    let notes: Vec<&Row> = rows.iter().filter(|r| !r.note.is_empty()).collect();
    if !notes.is_empty() {
        s.push_str("\nnotes:\n");
        for r in notes {
            s.push_str(&format!("  {} / {}: {}\n", r.case, r.quantity, r.note));
        }
    }
    s
}

pub fn main(quick: bool, name: Option<&str>, list: bool) -> ExitCode {
    let cases = verify::select(name.unwrap_or(""));
    if list {
        for c in &cases {
            println!("{:<28} {}", c.name, c.description);
        }
        return ExitCode::SUCCESS;
    }
    if cases.is_empty() {
        eprintln!("error: no verification case matches {:?} (see `resinflow validate --list`)", name.unwrap_or(""));
        return ExitCode::from(crate::EXIT_INPUT);
    }
    let mut rows = Vec::new();
    for c in &cases {
        let t = std::time::Instant::now();
        eprintln!("running {} ...", c.name);
        let r = (c.run)(quick);
        eprintln!("  {} done in {:.1} s", c.name, t.elapsed().as_secs_f64());
        rows.extend(r);
    }
    print!("{}", table(&rows));
    let failed = rows.iter().filter(|r| !r.passed()).count();
    println!("\n{} passed, {} failed", rows.len() - failed, failed);
    if failed > 0 {
        ExitCode::from(crate::EXIT_RUNTIME)
    } else {
        ExitCode::SUCCESS
    }
}

pub fn bench(quick: bool, name: Option<&str>) -> ExitCode {
    let _ = (quick, name);
    eprintln!("error: no benchmarks are built yet");
    ExitCode::from(crate::EXIT_RUNTIME)
}
