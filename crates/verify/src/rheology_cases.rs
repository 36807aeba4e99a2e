//! Verification of the non-Newtonian laws (paper 2.2 eq 7, 3.4): body-force-driven plane
//! channel flow at steady state against semi-analytic and closed-form profiles, and the
//! start-up ramps.
//!
//! Channel: walls at y = 0 and H, periodic along x, body force g along x, density rho. At steady
//! state the shear stress is `tau(y) = rho g (H/2 - y)` and the law gives the shear rate through
//! `mu(E) E = |tau|` (simple shear: `E = |du/dy|`, [`sph::terms::strain_rate`]). The
//! semi-analytic profile solves that for E(y) by bisection on a fine grid and integrates
//! `u(y) = int_0^y E dy'` (trapezoid rule), symmetric about H/2. The power law has the closed form
//! `u(y) = n/(n+1) (rho g / K)^(1/n) [(H/2)^(1+1/n) - |H/2 - y|^(1+1/n)]`.

use crate::{failed_row, Case, ErrorKind, Row};
use sph::channel::PlaneChannel;
use sph::{
    ArtificialViscosity, Carreau, Cross, Murnaghan, ParticleKind, PowerLaw, Rheology, Simulation,
    StartUpRamp, Viscosity,
};

pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "rheology/carreau_channel",
            description:
                "Carreau (eq 7) plane channel at steady state vs the semi-analytic profile",
            run: carreau_channel,
        },
        Case {
            name: "rheology/power_law_channel",
            description:
                "power-law plane channel (n = 0.5, 1.5) at steady state vs the closed form",
            run: power_law_channel,
        },
        Case {
            name: "rheology/cross_channel",
            description: "Cross plane channel at steady state vs the semi-analytic profile",
            run: cross_channel,
        },
        Case {
            name: "rheology/start_up_ramp",
            description:
                "start-up ramp (3.4): linear AV and law blends, same steady Carreau profile",
            run: start_up_ramp,
        },
    ]
}

/// Channel width H (m), density rho (kg/m^3) and body force g (m/s^2): the Morris et al. (1997)
/// channel of the Newtonian cases.
const H: f64 = 1.0e-3;
const RHO: f64 = 1000.0;
const G: f64 = 2.0e-4;
/// Smoothing length over particle spacing.
const H_FACTOR: f64 = 1.3;

/// Strongly shear-thinning Carreau set: mu goes from mu_0 at the centre to ~mu_0 / 7 at the
/// walls (wall shear rate ~0.7 1/s, xi E ~ 56 there: deep in the power-law branch).
const CARREAU: Carreau = Carreau {
    mu_0: 1.0e-3,
    mu_inf: 1.0e-5,
    xi: 80.0,
    alpha: 2.0,
    beta: 0.5,
};

/// Cross set: mu varies by ~6.2x across the channel.
const CROSS: Cross = Cross {
    mu_0: 1.0e-3,
    mu_inf: 1.0e-5,
    xi: 50.0,
    m: 0.5,
};

/// Shear-thinning power law n = 0.5, wall viscosity ~1e-4 Pa s; the cap mu_max = 1e-3 Pa s
/// (10x the wall value) acts only in the central 10 % of the channel, where the closed-form shear
/// rate is below 1 % of the wall value (it moves the centre line by 0.05 % of u_max).
const POWER_THIN: PowerLaw = PowerLaw {
    consistency: 1.0e-4,
    n: 0.5,
    mu_max: 1.0e-3,
};

/// Shear-thickening power law n = 1.5, wall viscosity ~4.6e-4 Pa s, cap 1e-3 Pa s (not reached
/// at steady state).
const POWER_THICK: PowerLaw = PowerLaw {
    consistency: 1.0e-3,
    n: 1.5,
    mu_max: 1.0e-3,
};

/// Shear rate E >= 0 with `mu(E) E = tau` (tau >= 0, Pa) by bisection; `mu(E) E` must increase
/// strictly with E (true for the laws here: Carreau with beta > 0 or mu_inf > 0, Cross with
/// m < 1 or mu_inf > 0, the power law).
pub fn shear_rate_for_stress(law: &dyn Rheology, tau: f64) -> f64 {
    if tau <= 0.0 {
        return 0.0;
    }
    let f = |e: f64| law.viscosity(e) * e;
    let mut hi = 1.0;
    while f(hi) < tau {
        hi *= 2.0;
        if hi > 1e30 {
            return f64::INFINITY;
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if f(mid) < tau {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Steady channel profile of a law, tabulated on `n` intervals of the half channel.
pub struct ChannelProfile {
    dy: f64,
    /// u at y = i dy, i = 0..=n (m/s).
    u: Vec<f64>,
    /// Smallest and largest viscosity across the channel (Pa s).
    pub mu_range: (f64, f64),
}

impl ChannelProfile {
    /// Solves `mu(E) E = rho g (H/2 - y)` on `n` intervals of `[0, H/2]` and integrates E.
    pub fn semi_analytic(law: &dyn Rheology, rho: f64, g: f64, width: f64, n: usize) -> Self {
        let half = 0.5 * width;
        let dy = half / n as f64;
        let e: Vec<f64> = (0..=n)
            .map(|i| shear_rate_for_stress(law, rho * g * (half - i as f64 * dy)))
            .collect();
        let mut u = vec![0.0; n + 1];
        for i in 0..n {
            u[i + 1] = u[i] + 0.5 * (e[i] + e[i + 1]) * dy;
        }
        let mus = e.iter().map(|&x| law.viscosity(x));
        let mu_range = mus.fold((f64::INFINITY, 0.0f64), |(a, b), m| (a.min(m), b.max(m)));
        Self { dy, u, mu_range }
    }

    /// Velocity (m/s) at `y` in [0, H] (linear interpolation, symmetric about H/2).
    pub fn velocity(&self, y: f64) -> f64 {
        let half = self.dy * (self.u.len() - 1) as f64;
        let s = if y > half { 2.0 * half - y } else { y }.clamp(0.0, half);
        let x = s / self.dy;
        let i = (x.floor() as usize).min(self.u.len() - 2);
        let f = x - i as f64;
        self.u[i] * (1.0 - f) + self.u[i + 1] * f
    }

    /// Centre-line velocity (m/s).
    pub fn max_velocity(&self) -> f64 {
        *self.u.last().expect("non-empty profile")
    }
}

/// Closed-form power-law channel velocity (m/s) at `y` (uncapped law).
pub fn power_law_velocity(p: &PowerLaw, rho: f64, g: f64, width: f64, y: f64) -> f64 {
    let half = 0.5 * width;
    let k = 1.0 + 1.0 / p.n;
    p.n / (p.n + 1.0)
        * (rho * g / p.consistency).powf(1.0 / p.n)
        * (half.powf(k) - (half - y).abs().powf(k))
}

/// The periodic 2D channel with `n` particles across, at rest, with `law`; the EOS sound speed
/// is 10 x `u_max` (the expected centre-line speed); `corrected`: the kernel gradient correction
/// of the viscous terms ([`sph::SphConfig::kernel_gradient_correction`]).
fn channel(n: usize, law: Viscosity, u_max: f64, corrected: bool) -> Simulation<2> {
    let dp = H / n as f64;
    let h = H_FACTOR * dp;
    let channel = PlaneChannel {
        width: H,
        across: n,
        // two kernel supports along the periodic axis (the flow is uniform along x)
        along: ((2.0 * 2.0 * h / dp).ceil() as usize).max(6),
        wall_layers: (2.0 * h / dp - 1e-9).ceil() as usize,
        smoothing_ratio: H_FACTOR,
        density: RHO,
    };
    let eos = Murnaghan::for_max_velocity(RHO, 0.0, u_max, 10.0, 7.0).expect("valid EOS");
    let mut c = channel.config(eos, law, G);
    c.kernel_gradient_correction = corrected;
    let p = channel.particles().expect("valid channel lattice");
    Simulation::new(p, c).expect("valid channel scene")
}

/// L2 error of the fluid velocity against `exact(y)` relative to `u_ref` (both components).
fn profile_error(sim: &Simulation<2>, exact: &dyn Fn(f64) -> f64, u_ref: f64) -> f64 {
    let p = &sim.particles;
    let (mut se, mut cnt) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let u = p.velocity[i];
            se += (u[0] - exact(p.position[i][1])).powi(2) + u[1].powi(2);
            cnt += 1.0;
        }
    }
    (se / cnt).sqrt() / u_ref
}

/// How a run reached steady state.
struct Steady {
    time: f64,
    steps: u64,
    /// Change of the mean fluid velocity over the last window, relative to u_ref.
    last_change: f64,
}

/// Mean x velocity of the fluid (m/s): the flow rate per unit width over H.
fn mean_velocity(sim: &Simulation<2>) -> f64 {
    let p = &sim.particles;
    let (mut s, mut n) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            s += p.velocity[i][0];
            n += 1.0;
        }
    }
    s / n
}

/// Runs until the mean fluid velocity (the flow rate, insensitive to particle noise) changes by
/// less than `tol * u_ref` over a window of `window` s (or `t_max`, reported as an error).
fn run_to_steady(
    sim: &mut Simulation<2>,
    u_ref: f64,
    window: f64,
    tol: f64,
    t_max: f64,
) -> Result<Steady, String> {
    let mut last = mean_velocity(sim);
    loop {
        let t_next = sim.time() + window;
        while sim.time() < t_next {
            sim.step().map_err(|e| e.to_string())?;
        }
        let now = mean_velocity(sim);
        let change = (now - last).abs() / u_ref;
        last = now;
        if change < tol {
            return Ok(Steady {
                time: sim.time(),
                steps: sim.step_count(),
                last_change: change,
            });
        }
        if sim.time() > t_max {
            return Err(format!(
                "no steady state by t = {:.3} s: mean velocity change {:.2e} of u_max over {window} s",
                sim.time(),
                change
            ));
        }
    }
}

/// Window (s) of the steady-state test and its tolerance: the mean velocity changes by less
/// than 1e-5 u_max per 0.1 s. The slowest decay times of these channels are ~1-1.5 s, so at
/// most ~1.5e-4 u_max of the transient remains (with 1e-4, ~1.5e-3 u_max remained and was
/// part of the 40-across error: power law n = 0.5 gave 0.110 % there, 0.245 % at 1e-5).
const WINDOW: f64 = 0.1;
const STEADY_TOL: f64 = 1e-5;
const T_MAX: f64 = 30.0;

/// One law in the channel at the given resolutions vs `exact`: the L2 error at the finest
/// resolution (2 %) and, for each refinement, the error ratio, which must be below 1 (observed
/// order > 0); every resolution's error and the orders in the note. `corrected`: the kernel
/// gradient correction (without it the lattice moment of the cubic spline at h = 1.3 dp leaves
/// a resolution-independent viscosity and strain-rate error and the error grows from 20 to 40
/// across).
#[allow(clippy::too_many_arguments)]
fn channel_rows(
    name: &str,
    label: &str,
    law: Viscosity,
    exact: &dyn Fn(f64) -> f64,
    u_ref: f64,
    mu_range: (f64, f64),
    resolutions: &[usize],
    start_up: Option<StartUpRamp>,
    corrected: bool,
) -> Vec<Row> {
    let tol = 0.02;
    let mut results = Vec::new();
    for &n in resolutions {
        let mut sim = channel(n, law, u_ref, corrected);
        sim.config.start_up = start_up;
        if let Err(e) = sim.config.validate() {
            return failed_row(name, "config", e.to_string());
        }
        let steady = match run_to_steady(&mut sim, u_ref, WINDOW, STEADY_TOL, T_MAX) {
            Ok(s) => s,
            Err(e) => return failed_row(name, &format!("{label}: run ({n} across)"), e),
        };
        results.push((n, profile_error(&sim, exact, u_ref), steady));
    }
    let mut note = format!(
        "{label}: mu from {:.3e} to {:.3e} Pa s across the channel (ratio {:.1}); ",
        mu_range.0,
        mu_range.1,
        mu_range.1 / mu_range.0
    );
    for (n, e, s) in &results {
        note.push_str(&format!(
            "{n} across: L2 error {:.3} %, steady at t = {:.2} s after {} steps (last change \
             {:.1e}); ",
            100.0 * e,
            s.time,
            s.steps,
            s.last_change
        ));
    }
    let mut ratio_rows = Vec::new();
    for w in results.windows(2) {
        let order = (w[0].1 / w[1].1).ln() / (w[1].0 as f64 / w[0].0 as f64).ln();
        note.push_str(&format!("order {} -> {}: {order:.2}; ", w[0].0, w[1].0));
        ratio_rows.push(Row::absolute(
            name,
            &format!(
                "{label}: L2 error ratio {}/{} across (observed order {order:.2}; < 1: falls \
                 with refinement)",
                w[1].0, w[0].0
            ),
            0.0,
            w[1].1 / w[0].1,
            1.0,
        ));
    }
    let (n, e, _) = results.last().expect("one resolution");
    let mut rows = vec![Row::with_error(
        name,
        &format!("{label}: steady L2 velocity error / u_max ({n} across)"),
        u_ref,
        u_ref * (1.0 + e),
        *e,
        ErrorKind::Relative,
        tol,
    )
    .note(note)];
    rows.extend(ratio_rows);
    rows
}

fn resolutions(quick: bool) -> &'static [usize] {
    if quick {
        &[10, 20]
    } else {
        &[10, 20, 40]
    }
}

/// Semi-analytic table resolution (intervals of the half channel).
const TABLE: usize = 20_000;

fn carreau_channel(quick: bool) -> Vec<Row> {
    semi_analytic_channel(
        "rheology/carreau_channel",
        "Carreau",
        Viscosity::Carreau(CARREAU),
        quick,
    )
}

fn cross_channel(quick: bool) -> Vec<Row> {
    semi_analytic_channel(
        "rheology/cross_channel",
        "Cross",
        Viscosity::Cross(CROSS),
        quick,
    )
}

/// Channel rows of a law against its semi-analytic profile (the law integrated across the
/// channel, [`ChannelProfile::semi_analytic`]).
fn semi_analytic_channel(name: &str, label: &str, law: Viscosity, quick: bool) -> Vec<Row> {
    let prof = ChannelProfile::semi_analytic(&law, RHO, G, H, TABLE);
    channel_rows(
        name,
        label,
        law,
        &|y| prof.velocity(y),
        prof.max_velocity(),
        prof.mu_range,
        resolutions(quick),
        None,
        true,
    )
}

fn power_law_channel(quick: bool) -> Vec<Row> {
    let mut rows = Vec::new();
    for (label, p) in [("n = 0.5", POWER_THIN), ("n = 1.5", POWER_THICK)] {
        let law = Viscosity::PowerLaw(p);
        let exact = move |y: f64| power_law_velocity(&p, RHO, G, H, y);
        let u_ref = exact(0.5 * H);
        // viscosity range of the capped law (semi-analytic), for the note
        let capped = ChannelProfile::semi_analytic(&law, RHO, G, H, TABLE);
        rows.extend(channel_rows(
            "rheology/power_law_channel",
            &format!("power law {label}"),
            law,
            &exact,
            u_ref,
            capped.mu_range,
            resolutions(quick),
            None,
            true,
        ));
    }
    rows
}

/// Start-up ramp: (1) the artificial viscosity and the effective viscosity the simulation uses
/// follow the stated linear blends exactly: mid-ramp, one step of the ramped run equals bitwise
/// one step of a copy configured with the explicit blended values and no ramp; (2) the ramped
/// Carreau channel (AV from alpha = 0.5 to 0, law from mu_0) reaches the same steady profile.
fn start_up_ramp(quick: bool) -> Vec<Row> {
    let name = "rheology/start_up_ramp";
    let law = Viscosity::Carreau(CARREAU);
    let prof = ChannelProfile::semi_analytic(&law, RHO, G, H, TABLE);
    let u_ref = prof.max_velocity();
    let duration = 0.2;
    let ramp = StartUpRamp {
        duration,
        initial_artificial_viscosity: ArtificialViscosity::new(0.5, 0.1),
    };
    let mut rows = Vec::new();

    // (1) exactness of the blends inside the simulation.
    let mut sim = channel(10, law, u_ref, true);
    sim.config.start_up = Some(ramp);
    let mut worst_alpha: f64 = 0.0;
    let mut worst_mu: f64 = 0.0;
    let mut mismatch = 0usize;
    let mut checks = 0usize;
    while sim.time() < 1.2 * duration {
        let t = sim.time();
        let s = (t / duration).min(1.0);
        let av = sim.config.artificial_viscosity_at(t);
        let alpha = 0.5 + s * (0.0 - 0.5);
        let beta = 0.1 + s * (0.0 - 0.1);
        worst_alpha = worst_alpha
            .max((av.alpha - alpha).abs())
            .max((av.beta - beta).abs());
        let v = sim.config.viscosity_at(t);
        for e in [0.0, 0.1, 1.0, 10.0] {
            let expect = (1.0 - s) * CARREAU.mu_0 + s * CARREAU.viscosity(e);
            worst_mu = worst_mu.max((v.viscosity(e) - expect).abs() / expect);
        }
        if sim.step_count() % 25 == 7 {
            // the simulation uses exactly these values: compare with an explicit copy
            let mut copy = sim.clone();
            copy.config.start_up = None;
            copy.config.artificial_viscosity = av;
            copy.config.viscosity = v;
            let mut ramped = sim.clone();
            if let (Ok(_), Ok(_)) = (ramped.step(), copy.step()) {
                checks += 1;
                let same = ramped
                    .particles
                    .velocity
                    .iter()
                    .zip(&copy.particles.velocity)
                    .all(|(x, y)| {
                        x[0].to_bits() == y[0].to_bits() && x[1].to_bits() == y[1].to_bits()
                    });
                if !same {
                    mismatch += 1;
                }
            }
        }
        if let Err(e) = sim.step() {
            return failed_row(name, "ramp run", e.to_string());
        }
    }
    rows.push(
        Row::absolute(
            name,
            "largest abs(alpha(t) - linear blend), abs(beta(t) - linear blend) over the ramp",
            0.0,
            worst_alpha,
            1e-15,
        )
        .note(format!(
            "ramp of {duration} s from alpha = 0.5, beta = 0.1 to 0"
        )),
    );
    rows.push(Row::absolute(
        name,
        "largest relative abs(mu(E, t) - ((1 - s) mu_0 + s mu(E))) over the ramp",
        0.0,
        worst_mu,
        1e-14,
    ));
    rows.push(
        Row::absolute(
            name,
            "mid-ramp steps differing from the explicitly blended configuration (bitwise)",
            0.0,
            mismatch as f64,
            0.0,
        )
        .note(format!("{checks} steps compared")),
    );
    if checks == 0 {
        rows.push(failed_row(name, "no step compared", String::new()).remove(0));
    }

    // (2) same steady state with the ramp.
    let n: &[usize] = if quick { &[20] } else { &[20, 40] };
    rows.extend(channel_rows(
        name,
        "Carreau with start-up ramp",
        law,
        &|y| prof.velocity(y),
        u_ref,
        prof.mu_range,
        n,
        Some(ramp),
        true,
    ));
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semi_analytic_profile_matches_closed_forms() {
        // Newtonian: u = rho g y (H - y) / (2 mu)
        let mu = 1e-3;
        let newt = Viscosity::Newtonian { mu };
        let p = ChannelProfile::semi_analytic(&newt, RHO, G, H, 2000);
        for y in [0.0, 1e-4, 3.3e-4, 5e-4, 8e-4] {
            let exact = RHO * G * y * (H - y) / (2.0 * mu);
            assert!((p.velocity(y) - exact).abs() < 1e-9 * p.max_velocity());
        }
        // Carreau with mu_0 = mu_inf is the same Newtonian parabola
        let flat = Viscosity::Carreau(Carreau {
            mu_inf: CARREAU.mu_0,
            ..CARREAU
        });
        let q = ChannelProfile::semi_analytic(&flat, RHO, G, H, 2000);
        assert!((q.max_velocity() - p.max_velocity()).abs() < 1e-9 * p.max_velocity());
        // uncapped-equivalent power law (huge cap) vs the closed form
        for n in [0.5, 1.5] {
            let pl = PowerLaw {
                consistency: 1e-4,
                n,
                mu_max: 1e30,
            };
            let prof = ChannelProfile::semi_analytic(&Viscosity::PowerLaw(pl), RHO, G, H, TABLE);
            let umax = power_law_velocity(&pl, RHO, G, H, 0.5 * H);
            for y in [0.0, 1e-4, 2.5e-4, 4.9e-4, 5e-4, 7e-4] {
                let e = (prof.velocity(y) - power_law_velocity(&pl, RHO, G, H, y)).abs() / umax;
                assert!(e < 1e-6, "n = {n}, y = {y}: {e}");
            }
        }
        // the chosen sets are strongly shear thinning
        let c = ChannelProfile::semi_analytic(&Viscosity::Carreau(CARREAU), RHO, G, H, TABLE);
        assert!(c.mu_range.1 / c.mu_range.0 > 5.0);
        let x = ChannelProfile::semi_analytic(&Viscosity::Cross(CROSS), RHO, G, H, TABLE);
        assert!(x.mu_range.1 / x.mu_range.0 > 5.0);
    }

    #[test]
    fn capped_power_law_differs_little_from_the_closed_form() {
        let law = Viscosity::PowerLaw(POWER_THIN);
        let prof = ChannelProfile::semi_analytic(&law, RHO, G, H, TABLE);
        let umax = power_law_velocity(&POWER_THIN, RHO, G, H, 0.5 * H);
        let e = (prof.max_velocity() - umax).abs() / umax;
        assert!(e < 1e-3, "cap moves the centre line by {e}");
    }

    /// Convergence study (run with `--ignored --nocapture`): RH_N resolutions, RH_KGC=1 for the
    /// kernel gradient correction, RH_LAW carreau|thin|thick|cross.
    #[test]
    #[ignore = "study"]
    fn channel_study() {
        let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.into());
        let ns: Vec<usize> = env("RH_N", "10,20,40")
            .split(',')
            .map(|x| x.parse().unwrap())
            .collect();
        let kgc = env("RH_KGC", "1") == "1";
        for lawname in env("RH_LAW", "carreau,thin,cross").split(',') {
            let clock = std::time::Instant::now();
            let rows = match lawname {
                "carreau" | "cross" => {
                    let (label, law) = if lawname == "carreau" {
                        ("Carreau", Viscosity::Carreau(CARREAU))
                    } else {
                        ("Cross", Viscosity::Cross(CROSS))
                    };
                    let prof = ChannelProfile::semi_analytic(&law, RHO, G, H, TABLE);
                    channel_rows(
                        "s",
                        label,
                        law,
                        &|y| prof.velocity(y),
                        prof.max_velocity(),
                        prof.mu_range,
                        &ns,
                        None,
                        kgc,
                    )
                }
                _ => {
                    let p = if lawname == "thin" {
                        POWER_THIN
                    } else {
                        POWER_THICK
                    };
                    let law = Viscosity::PowerLaw(p);
                    let exact = move |y: f64| power_law_velocity(&p, RHO, G, H, y);
                    channel_rows(
                        "s",
                        lawname,
                        law,
                        &exact,
                        exact(0.5 * H),
                        (0.0, 1.0),
                        &ns,
                        None,
                        kgc,
                    )
                }
            };
            println!(
                "{lawname} ({:.0} s): {}",
                clock.elapsed().as_secs_f64(),
                rows[0].note
            );
        }
    }
}
