//! Table 1: the fixed rotor's standstill frequencies and critical speed.
//!
//! Against the printed values and against the closed form.

use approx::assert_relative_eq;
use freerotor::reference::fixed_rotor::FixedRotor;

#[test]
fn paper_table1_standstill_frequencies_and_critical_speed() {
    let r = FixedRotor::paper(0.0);
    let (lat, axial) = r.standstill_frequencies();
    assert_eq!(lat.len(), 2);
    assert!((lat[0] / 921.2 - 1.0).abs() < 1e-3, "{}", lat[0]);
    assert!((lat[1] / 1628.0 - 1.0).abs() < 1e-3, "{}", lat[1]);
    assert_relative_eq!(axial, 1000.0, max_relative = 1e-12);
    // closed form: (2k − m ω²)(k(a²+b²) − (Jt − Jp) ω²) − k²(a − b)² = 0 in x = ω²
    let (m, k, a, b, d): (f64, f64, f64, f64, f64) = (10.0, 5e6, 0.1, 0.2, 0.1 - 0.15);
    let qa = m * d;
    let qb = -(2.0 * k * d + k * (a * a + b * b) * m);
    let qc = 2.0 * k * k * (a * a + b * b) - k * k * (a - b) * (a - b);
    let x = (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    let crit = r.critical_speeds();
    assert_eq!(crit.len(), 1);
    assert_relative_eq!(crit[0], x.sqrt(), max_relative = 1e-12);
    // a forward whirl speed equals the spin speed there (undamped)
    let w = r.undamped_whirl_speeds(crit[0]);
    assert!(
        w.iter().any(|l| (l - crit[0]).abs() < 1e-6 * crit[0]),
        "{w:?}"
    );
}
