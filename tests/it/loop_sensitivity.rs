//! The closed loop's sensitivity functions against closed forms written by hand, and the
//! ISO 14839-3 zones.
//!
//! The reference loop: two free bodies, an active damper between their centres of mass with
//! opposed actuator pairs along x and y. The relative translation `r` obeys
//! `m_r r̈ + k r = g` (`m_r` the reduced mass, `k` a spring between the centres, if any), and
//! the damper feeds back `g = −κ c_nr ṙ` per lateral axis, `κ = β/(β + ρ)` with `β = 2` for an
//! opposed pair: each lateral channel is a velocity feedback on a mass.
//!
//! * continuous, no spring: `S(jω) = jω / (jω + a)`, `a = κ c_nr / m_r`;
//! * sampled at `T`, zero-order hold: `v_{k+1} = v_k + (T/m_r) u_k`; without delay
//!   `S(z) = (z − 1)/(z − 1 + g)`, peak `2/(2 − g)` at the Nyquist frequency; with one sample
//!   of delay `S(z) = z(z − 1)/(z² − z + g)`, `g = κ c_nr T / m_r`, whose peak is
//!   `(1 − 3g + 2g^{3/2})^{−1/2}` at `cos ωT = 1 − √g/2` (`|S|²` is `2/(4gw + 2 − 6g + g²/w)`
//!   in `w = 1 − cos ωT`);
//! * continuous, with a spring `k` and a passive damper `c_r` rotating with the carrier between
//!   the centres at spin `Ω` (its force `−c_r (ṙ − Ω J r)`, `J = [e_z]×` in the plane):
//!   `S = (a′I + bJ)⁻¹(aI + bJ)`, `a = m_r s² + c_r s + k`, `a′ = a + κ c_nr s`, `b = −c_r Ω`;
//!   supercritical, the loop peaks near the critical speed's whirl.

use freerotor::control::damper::{ActuatorSpec, DamperSpec};
use freerotor::control::sensitivity::{SensitivityError, Zone};
use freerotor::control::{ClosedLoop, ControlError, ControlSpec, Loop};
use freerotor::model::body::{BodyId, RigidBody};
use freerotor::model::element::{Anchor, Damper, DampingFrame, Spring};
use freerotor::model::system::System;
use nalgebra::Vector3;
use num_complex::Complex64 as C64;

const M_A: f64 = 3.0;
const M_B: f64 = 1.5;
const RHO: f64 = 0.5;

fn reduced_mass() -> f64 {
    M_A * M_B / (M_A + M_B)
}

fn kappa() -> f64 {
    2.0 / (2.0 + RHO)
}

/// Two free axisymmetric bodies, and a spring of `k` N/m between their centres (none for 0).
fn twin(k: f64) -> System {
    let mut s = System::default();
    for (name, m) in [("a", M_A), ("b", M_B)] {
        s.bodies.push(RigidBody {
            name: name.into(),
            mass_kg: m,
            inertia_kg_m2: [0.02, 0.02, 0.03],
        });
    }
    if k > 0.0 {
        s.springs.push(Spring {
            name: "k".into(),
            a: Anchor::Body(BodyId::from_index(0), Vector3::zeros()),
            b: Anchor::Body(BodyId::from_index(1), Vector3::zeros()),
            stiffness_n_m: k,
        });
    }
    s
}

/// The damper between the centres: opposed pairs along x and y, effort weight `ρ`.
fn damper(c_nr: f64, rate_hz: f64, delay: usize) -> DamperSpec {
    let mut d = DamperSpec::new(
        "centre",
        BodyId::from_index(0),
        BodyId::from_index(1),
        c_nr,
        rate_hz,
    )
    .with_weights(RHO, 0.0)
    .with_delay_samples(delay);
    for (n, dir) in [
        ("px", [1.0, 0.0, 0.0]),
        ("mx", [-1.0, 0.0, 0.0]),
        ("py", [0.0, 1.0, 0.0]),
        ("my", [0.0, -1.0, 0.0]),
    ] {
        d = d.actuator(ActuatorSpec::new(n, [0.0; 3], dir));
    }
    d
}

fn loop_of(sys: &System, d: DamperSpec) -> ClosedLoop {
    ClosedLoop::new(sys, &ControlSpec::new(BodyId::from_index(0)).with_damper(d)).unwrap()
}

fn grid(from: f64, to: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| from + (to - from) * i as f64 / (n - 1) as f64)
        .collect()
}

fn close(x: C64, y: C64, tol: f64) -> bool {
    (x - y).norm() <= tol * y.norm()
}

/// The lateral channels only (no actuator along z), named after the damper's point.
fn assert_lateral_channels(s: &freerotor::control::sensitivity::Sensitivity) {
    let names: Vec<&str> = s.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["centre.p0.f_x", "centre.p0.f_y"]);
}

#[test]
fn continuous_velocity_feedback_on_a_mass_matches_its_closed_form() {
    let c_nr = 40.0;
    let cl = loop_of(&twin(0.0), damper(c_nr, 1000.0, 0));
    let w = grid(0.5, 200.0, 97);
    let s = cl.sensitivity(0.0, &w, Loop::Continuous).unwrap();
    assert_lateral_channels(&s);
    assert_eq!(s.period_s, None);
    let a = kappa() * c_nr / reduced_mass();
    for (k, &wk) in w.iter().enumerate() {
        let jw = C64::new(0.0, wk);
        let exact = jw / (jw + a);
        for ch in 0..2 {
            let v = s.values[k][(ch, ch)];
            assert!(close(v, exact, 1e-9), "ω = {wk}: {v} against {exact}");
        }
        assert_eq!(s.diagonal(1)[k], s.values[k][(1, 1)]);
        // x and y do not couple at standstill
        assert!(s.values[k][(0, 1)].norm() <= 1e-12);
    }
    // |S| rises to 1: the peak is the grid's end, and σ̄ equals it
    let top = *w.last().unwrap();
    let exact_peak = top / (top * top + a * a).sqrt();
    for p in s.peaks.iter().chain([&s.mimo_peak]) {
        assert!(p.at_grid_end);
        assert_eq!(p.frequency_rad_s, top);
        assert!((p.magnitude - exact_peak).abs() <= 1e-9 * exact_peak);
        assert_eq!(p.zone, Zone::A);
    }
    assert_eq!(s.zone(), Zone::A);
}

#[test]
fn sampled_velocity_feedback_on_a_mass_matches_the_discrete_closed_form() {
    let (c_nr, rate) = (40.0, 100.0);
    let t = 1.0 / rate;
    let g = kappa() * c_nr * t / reduced_mass();
    assert!(g < 1.0);
    let nyquist = std::f64::consts::PI / t;
    let w = grid(1.0, nyquist, 121);
    // no delay: S(z) = (z − 1)/(z − 1 + g), rising to 2/(2 − g) at the Nyquist frequency
    let s0 = loop_of(&twin(0.0), damper(c_nr, rate, 0))
        .sensitivity(0.0, &w, Loop::Sampled)
        .unwrap();
    assert_lateral_channels(&s0);
    assert_eq!(s0.period_s, Some(t));
    // one sample of delay: S(z) = z(z − 1)/(z² − z + g)
    let s1 = loop_of(&twin(0.0), damper(c_nr, rate, 1))
        .sensitivity(0.0, &w, Loop::Sampled)
        .unwrap();
    for (k, &wk) in w.iter().enumerate() {
        let z = C64::new(0.0, wk * t).exp();
        let one = C64::new(1.0, 0.0);
        let exact0 = (z - one) / (z - one + g);
        let exact1 = z * (z - one) / (z * z - z + g);
        for ch in 0..2 {
            let (v0, v1) = (s0.values[k][(ch, ch)], s1.values[k][(ch, ch)]);
            assert!(close(v0, exact0, 1e-9), "ω = {wk}: {v0} against {exact0}");
            assert!(close(v1, exact1, 1e-9), "ω = {wk}: {v1} against {exact1}");
        }
    }
    let p0 = s0.peaks[0];
    assert!(p0.at_grid_end);
    assert!((p0.magnitude - 2.0 / (2.0 - g)).abs() <= 1e-9 * p0.magnitude);
    // the delayed loop's peak is inside the band, refined off the grid
    let peak = (1.0 - 3.0 * g + 2.0 * g.powf(1.5)).powf(-0.5);
    let w_peak = (1.0 - 0.5 * g.sqrt()).acos() / t;
    assert!(peak > 1.0 && w_peak < nyquist);
    for p in s1.peaks.iter().chain([&s1.mimo_peak]) {
        assert!(!p.at_grid_end);
        assert!(
            (p.magnitude - peak).abs() <= 1e-9 * peak,
            "peak {} against {peak}",
            p.magnitude
        );
        assert!(
            (p.frequency_rad_s - w_peak).abs() <= 1e-5 * w_peak,
            "peak at {} rad/s against {w_peak}",
            p.frequency_rad_s
        );
    }
}

/// `S` of the loop around a rotating damper at `ω`: `(S_xx, S_xy)`, from
/// `S = (a′I + bJ)⁻¹ (aI + bJ)` with `a = m_r s² + c_r s + k`, `a′ = a + κ c_nr s`,
/// `b = −c_r Ω`, `J = [[0, −1], [1, 0]]`.
fn around_rotating_damper(w: f64, k: f64, c_r: f64, c_nr: f64, omega: f64) -> (C64, C64) {
    let s = C64::new(0.0, w);
    let a = s * s * reduced_mass() + s * c_r + k;
    let a1 = a + s * (kappa() * c_nr);
    let b = C64::new(-c_r * omega, 0.0);
    let det = a1 * a1 + b * b;
    // (a′I + bJ)⁻¹ = (a′I − bJ)/(a′² + b²), J² = −I
    ((a1 * a + b * b) / det, -(b * (a1 - a)) / det)
}

/// The largest of `f` on `[from, to]`: a dense scan, then golden sections on the bracket.
fn maximum(f: &dyn Fn(f64) -> f64, from: f64, to: f64) -> (f64, f64) {
    let scan = grid(from, to, 20_001);
    let i = (1..scan.len() - 1)
        .max_by(|&a, &b| f(scan[a]).total_cmp(&f(scan[b])))
        .unwrap();
    let (mut lo, mut hi) = (scan[i - 1], scan[i + 1]);
    for _ in 0..200 {
        let (x1, x2) = (hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo));
        if f(x1) > f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let x = 0.5 * (lo + hi);
    (x, f(x))
}

/// Two bodies on a spring with a passive damper rotating with the carrier between their
/// centres: above the critical speed `√(k/m_r)` the rotating damping drives the forward whirl
/// unstable, and the active damper `c_nr` stabilizes it.
fn rotating_damper_twin(k: f64, c_r: f64) -> System {
    let mut s = twin(k);
    s.dampers.push(Damper {
        name: "rotating".into(),
        a: Anchor::Body(BodyId::from_index(0), Vector3::zeros()),
        b: Anchor::Body(BodyId::from_index(1), Vector3::zeros()),
        damping_n_s_m: c_r,
        frame: DampingFrame::Body(BodyId::from_index(0)),
    });
    s
}

#[test]
fn a_loop_stabilizing_supercritical_whirl_peaks_as_its_closed_form() {
    // ω_n = 100 rad/s, spin 3 ω_n; stable closed loop: c_r Ω < (c_r + κ c_nr) ω_n
    let (k, c_r, c_nr, omega) = (1e4, 20.0, 60.0, 300.0);
    assert!(c_r * omega < (c_r + kappa() * c_nr) * 100.0);
    let cl = loop_of(&rotating_damper_twin(k, c_r), damper(c_nr, 1000.0, 0));
    let w = grid(20.5, 250.5, 231);
    let s = cl.sensitivity(omega, &w, Loop::Continuous).unwrap();
    assert_lateral_channels(&s);
    for (i, &wi) in w.iter().enumerate() {
        let (xx, xy) = around_rotating_damper(wi, k, c_r, c_nr, omega);
        let v = &s.values[i];
        let scale = xx.norm().max(xy.norm());
        assert!((v[(0, 0)] - xx).norm() <= 1e-9 * scale, "S_xx at {wi}");
        assert!((v[(1, 1)] - xx).norm() <= 1e-9 * scale, "S_yy at {wi}");
        assert!((v[(0, 1)] - xy).norm() <= 1e-9 * scale, "S_xy at {wi}");
        assert!((v[(1, 0)] + xy).norm() <= 1e-9 * scale, "S_yx at {wi}");
    }
    // the channel's peak, and σ̄ = max |S_xx ± i S_xy| (S commutes with J: its singular
    // values are the moduli of its eigenvalues, the whirls' sensitivities)
    let f_xx = |x: f64| around_rotating_damper(x, k, c_r, c_nr, omega).0.norm();
    let f_sigma = |x: f64| {
        let (xx, xy) = around_rotating_damper(x, k, c_r, c_nr, omega);
        let i = C64::new(0.0, 1.0);
        (xx + i * xy).norm().max((xx - i * xy).norm())
    };
    for (p, f) in [
        (s.peaks[0], &f_xx as &dyn Fn(f64) -> f64),
        (s.peaks[1], &f_xx),
        (s.mimo_peak, &f_sigma),
    ] {
        let (w_peak, exact) = maximum(f, 20.5, 250.5);
        assert!(exact > 2.0, "the rotating damping lifts the peak: {exact}");
        assert!(!p.at_grid_end);
        assert!(
            (p.magnitude - exact).abs() <= 1e-9 * exact,
            "peak {} against {exact}",
            p.magnitude
        );
        assert!((p.frequency_rad_s - w_peak).abs() <= 1e-5 * w_peak);
        assert_eq!(p.zone, Zone::of(exact));
    }
    assert!(s.mimo_peak.magnitude > s.peaks[0].magnitude);
    assert_eq!(
        s.zone(),
        Zone::of(s.peaks[0].magnitude.max(s.peaks[1].magnitude))
    );
    assert!(s.zone() < s.mimo_peak.zone);
}

#[test]
fn a_fast_sampled_loop_approaches_the_continuous_one_with_its_hold_turning() {
    // a rotating damper and its cancellation by the damper: the hold turns with the carrier
    let (k, c_r, c_nr, omega) = (1e4, 20.0, 60.0, 300.0);
    let w = grid(40.5, 200.5, 33);
    let gap = |rate: f64| {
        let mut d = damper(c_nr, rate, 0);
        d.cancel_rotating_n_s_m = 0.5 * c_r;
        let cl = loop_of(&rotating_damper_twin(k, c_r), d);
        let c = cl.sensitivity(omega, &w, Loop::Continuous).unwrap();
        let s = cl.sensitivity(omega, &w, Loop::Sampled).unwrap();
        c.values
            .iter()
            .zip(&s.values)
            .map(|(vc, vs)| (vc - vs).camax() / vc.camax())
            .fold(0.0, f64::max)
    };
    let (slow, fast) = (gap(1e4), gap(1e5));
    assert!(fast < 5e-3, "sampled against continuous: {fast:e}");
    // the zero-order hold's error is of first order in the period
    let ratio = slow / fast;
    assert!((5.0..20.0).contains(&ratio), "{slow:e} / {fast:e}");
}

#[test]
fn iso_zone_boundaries_are_applied() {
    for (p, z) in [
        (1.0, Zone::A),
        (2.999_999, Zone::A),
        (3.0, Zone::B),
        (3.999_999, Zone::B),
        (4.0, Zone::C),
        (4.999_999, Zone::C),
        (5.0, Zone::D),
        (40.0, Zone::D),
        (f64::NAN, Zone::D),
    ] {
        assert_eq!(Zone::of(p), z, "peak {p}");
        if p.is_finite() {
            assert!(p < z.upper_bound());
        }
    }
    // through the sampled loop: c_nr set so that the delayed loop's peak is a chosen value
    let rate = 100.0;
    let t = 1.0 / rate;
    let peak_of = |g: f64| (1.0 - 3.0 * g + 2.0 * g.powf(1.5)).powf(-0.5);
    let w = grid(1.0, std::f64::consts::PI / t, 201);
    for (target, zone) in [
        (2.9, Zone::A),
        (3.1, Zone::B),
        (3.9, Zone::B),
        (4.1, Zone::C),
        (4.9, Zone::C),
        (5.2, Zone::D),
    ] {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if peak_of(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let g = 0.5 * (lo + hi);
        let c_nr = g * reduced_mass() / (kappa() * t);
        let s = loop_of(&twin(0.0), damper(c_nr, rate, 1))
            .sensitivity(0.0, &w, Loop::Sampled)
            .unwrap();
        for p in &s.peaks {
            assert!((p.magnitude - target).abs() <= 1e-8 * target);
            assert_eq!(p.zone, zone, "peak {}", p.magnitude);
            assert!((p.magnitude_db() - 20.0 * target.log10()).abs() < 1e-7);
        }
        assert_eq!(s.zone(), zone);
    }
}

#[test]
fn bad_requests_are_clear_errors() {
    let sys = twin(0.0);
    let cl = loop_of(&sys, damper(40.0, 1000.0, 0));
    let sens = |w: &[f64], of| match cl.sensitivity(0.0, w, of) {
        Err(ControlError::Sensitivity(e)) => e,
        other => panic!("expected a sensitivity error, got {other:?}"),
    };
    assert_eq!(sens(&[], Loop::Continuous), SensitivityError::NoFrequencies);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            sens(&[1.0, bad], Loop::Sampled),
            SensitivityError::BadFrequency { .. }
        ));
    }
    assert!(matches!(
        sens(&[2.0, 1.0], Loop::Continuous),
        SensitivityError::NotAscending { .. }
    ));
    // a spring between the centres leaves the axial relative mode undamped, a closed-loop
    // pole at jω with ω² = k / m_r = 100² exactly
    assert_eq!(reduced_mass(), 1.0);
    let sprung = loop_of(&twin(1e4), damper(40.0, 1000.0, 0));
    assert!(matches!(
        sprung.sensitivity(0.0, &[50.0, 100.0], Loop::Continuous),
        Err(ControlError::Sensitivity(SensitivityError::Singular { frequency_rad_s, .. }))
            if frequency_rad_s == 100.0
    ));
    // two rates: the sampled loop is refused, the continuous one is defined
    let spec = ControlSpec::new(BodyId::from_index(0))
        .with_damper(damper(40.0, 1000.0, 0))
        .with_damper(damper(40.0, 500.0, 0));
    let two = ClosedLoop::new(&sys, &spec).unwrap();
    match two.sensitivity(0.0, &[10.0], Loop::Sampled) {
        Err(ControlError::Sensitivity(SensitivityError::SeveralRates { rates_hz })) => {
            assert_eq!(rates_hz, [1000.0, 500.0])
        }
        other => panic!("expected SeveralRates, got {other:?}"),
    }
    let c = two
        .sensitivity(0.0, &[10.0, 20.0], Loop::Continuous)
        .unwrap();
    assert_eq!(c.channels.len(), 4);
    // no feedback: no loop to break
    let off = loop_of(&sys, damper(0.0, 1000.0, 0));
    assert!(matches!(
        off.sensitivity(0.0, &[1.0], Loop::Continuous),
        Err(ControlError::Sensitivity(SensitivityError::NoChannels))
    ));
}

/// `freerotor modes --sensitivity`: the peaks it prints are the library's, each zone the
/// peak's, and `sensitivity.csv` is tidy, a row per speed, loop, channel and frequency, never
/// above the refined peak.
#[cfg(feature = "cli")]
#[test]
fn modes_sensitivity_prints_peaks_and_writes_a_tidy_csv() {
    use std::collections::HashMap;
    use std::process::Command;
    let out = crate::common::fresh_temp_dir("loop_sensitivity_cli");
    let run = |args: &[&str]| {
        Command::new(crate::common::freerotor_bin())
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("freerotor runs")
    };
    let o = run(&[
        "modes",
        "config/closed_loop_case2.toml",
        "--speed",
        "1000",
        "--speed",
        "500",
        "--sensitivity",
        "--frequencies",
        "10:3000:60",
        "--out",
        out.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let loops = j["sensitivity"].as_array().unwrap();
    assert_eq!(loops.len(), 4, "two speeds, two loops");
    // the library's peaks
    let (cfg, spec) = freerotor::config::control::load_with_control(std::path::Path::new(
        "config/closed_loop_case2.toml",
    ))
    .unwrap();
    let cl = ClosedLoop::new(&cfg.system.unwrap(), &spec.unwrap()).unwrap();
    let (a, b) = (10f64.ln(), 3000f64.ln());
    let w: Vec<f64> = (0..60)
        .map(|i| match i {
            0 => 10.0,
            59 => 3000.0,
            _ => (a + (b - a) * i as f64 / 59.0).exp(),
        })
        .collect();
    let mut peaks: HashMap<(String, String, String), f64> = HashMap::new();
    for l in loops {
        let speed = l["speed_rad_s"].as_f64().unwrap();
        let of = match l["loop"].as_str().unwrap() {
            "continuous" => Loop::Continuous,
            _ => Loop::Sampled,
        };
        let s = cl.sensitivity(speed, &w, of).unwrap();
        assert_eq!(l["zone"], s.zone().name());
        let chans = l["channels"].as_array().unwrap();
        assert_eq!(chans.len(), s.channels.len());
        for (c, (ch, p)) in chans.iter().zip(s.channels.iter().zip(&s.peaks)) {
            assert_eq!(c["channel"], ch.name.as_str());
            let m = c["peak"]["magnitude"].as_f64().unwrap();
            assert!((m - p.magnitude).abs() <= 1e-12 * m);
            assert_eq!(c["peak"]["zone"], Zone::of(m).name());
            peaks.insert((speed.to_string(), of.name().into(), ch.name.clone()), m);
        }
        let m = l["sigma_max"]["magnitude"].as_f64().unwrap();
        assert!((m - s.mimo_peak.magnitude).abs() <= 1e-12 * m);
        peaks.insert((speed.to_string(), of.name().into(), "sigma_max".into()), m);
    }
    let csv = std::fs::read_to_string(out.join("sensitivity.csv")).unwrap();
    let mut r = csv::Reader::from_reader(csv.as_bytes());
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>(),
        [
            "speed_rad_s",
            "loop",
            "channel",
            "frequency_rad_s",
            "magnitude",
            "magnitude_db"
        ]
    );
    let mut n = 0;
    for rec in r.records() {
        let rec = rec.unwrap();
        let key = (rec[0].to_string(), rec[1].to_string(), rec[2].to_string());
        let peak = peaks[&key];
        let (m, db): (f64, f64) = (rec[4].parse().unwrap(), rec[5].parse().unwrap());
        assert!(
            m <= peak * (1.0 + 1e-11),
            "{key:?}: {m} above the peak {peak}"
        );
        assert!((db - 20.0 * m.log10()).abs() < 1e-9);
        n += 1;
    }
    assert_eq!(n, 60 * peaks.len());
    let svg = std::fs::read_to_string(out.join("sensitivity.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("zone"));
    // a file without controllers has no loop to break
    let o = run(&["modes", "config/twin_case2.toml", "--sensitivity"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no [control] section"));
    let _ = std::fs::remove_dir_all(&out);
}
