//! Campbell-diagram mode tracking through a crossing and a veering; thresholds by root-finding.

use freerotor::analysis::campbell::{campbell, Branch};
use freerotor::analysis::linear::Direction;
use freerotor::model::system::System;
use freerotor::reference::fixed_rotor::FixedRotor;

/// Two grounded rotors in one configuration (no element between them): rotor A has symmetric
/// bearings, so its translational and tilting modes are uncoupled and the rising forward tilt
/// branch *crosses* the translational one (at 500 rad/s); rotor B has asymmetric bearings, so the
/// two couple and the branches *veer*.
fn crossing_and_veering() -> System {
    let mut a = FixedRotor::paper(0.0);
    a.a_m = 0.05;
    a.b_m = 0.05;
    let mut b = FixedRotor::paper(0.0);
    b.mass_kg = 12.0;
    b.a_m = 0.075;
    b.b_m = 0.025;
    let mut sys = a.system();
    let sb = b.system();
    sys.bodies.push(freerotor::model::body::RigidBody {
        name: "rotorB".into(),
        ..sb.bodies[0].clone()
    });
    let shift = |an: &freerotor::model::element::Anchor| match an {
        freerotor::model::element::Anchor::Body(_, p) => freerotor::model::element::Anchor::Body(
            freerotor::model::body::BodyId::from_index(1),
            *p,
        ),
        g => g.clone(),
    };
    for mut s in sb.springs {
        s.a = shift(&s.a);
        s.b = shift(&s.b);
        sys.springs.push(s);
    }
    for mut d in sb.dampers {
        d.a = shift(&d.a);
        d.b = shift(&d.b);
        sys.dampers.push(d);
    }
    sys
}

fn forward_lateral(bs: &[Branch]) -> Vec<&Branch> {
    bs.iter()
        .filter(|b| b.direction == Direction::Forward && b.frequency_rad_s.iter().all(|f| *f > 0.0))
        .collect()
}

#[test]
fn tracking_through_a_crossing_and_a_veering() {
    let sys = crossing_and_veering();
    let speeds: Vec<f64> = (0..=200).map(|i| i as f64 * 10.0).collect();
    let c = campbell(&sys, &speeds, &[1.0]).unwrap();
    let fwd = forward_lateral(&c.branches);
    assert_eq!(fwd.len(), 4, "two forward lateral branches per rotor");
    for b in &fwd {
        // every branch spans the whole grid, continuous in shape and in frequency
        assert_eq!(b.speed_index.len(), speeds.len(), "branch {} broken", b.id);
        let min_mac = b.mac.iter().cloned().fold(1.0, f64::min);
        assert!(
            min_mac > 0.95,
            "branch {}: shape jumps (MAC {min_mac})",
            b.id
        );
        for w in b.frequency_rad_s.windows(2) {
            // slopes here are below 1.5 (J_p/J_t): a jump means a wrong assignment
            assert!(
                (w[1] - w[0]).abs() < 1.6 * 10.0,
                "branch {}: frequency jumps {w:?}",
                b.id
            );
        }
    }
    // identify the pairs by their standstill frequencies: each rotor has its tilt mode
    // (about 500 rad/s) below its translational mode (about 1000 rad/s) at standstill
    let mut pairs_crossed = 0;
    let mut pairs_veered = 0;
    for i in 0..fwd.len() {
        for j in i + 1..fwd.len() {
            let d: Vec<f64> = fwd[i]
                .frequency_rad_s
                .iter()
                .zip(&fwd[j].frequency_rad_s)
                .map(|(a, b)| a - b)
                .collect();
            let sign_change = d.windows(2).any(|w| w[0].signum() != w[1].signum());
            let min_gap = d.iter().map(|x| x.abs()).fold(f64::INFINITY, f64::min);
            let f0 = fwd[i].frequency_rad_s[0].min(fwd[j].frequency_rad_s[0]);
            let f1 = fwd[i].frequency_rad_s[0].max(fwd[j].frequency_rad_s[0]);
            let same_rotor = (f0 - 500.0).abs() < 200.0 && (f1 - 1000.0).abs() < 200.0;
            if !same_rotor {
                continue;
            }
            if sign_change {
                pairs_crossed += 1;
            } else if min_gap < 0.15 * f1 {
                pairs_veered += 1;
            }
        }
    }
    assert!(pairs_crossed >= 1, "no crossing found");
    assert!(pairs_veered >= 1, "no veering found");
}

#[test]
fn threshold_speed_by_root_finding_equals_closed_form() {
    // Twin case 2 has only rotating damping on the relative translation: the forward
    // translational mode becomes unstable exactly at its critical speed sqrt(K / m_red),
    // K = 2k + 4k_t = 12000 N/m, m_red = m/2 = 10 kg: 34.641016151377... rad/s.
    let sys = freerotor::reference::twin::paper_case(2);
    let speeds: Vec<f64> = (0..=40).map(|i| i as f64 * 2.5).collect();
    let c = campbell(&sys, &speeds, &[1.0]).unwrap();
    let exact = (12000.0f64 / 10.0).sqrt();
    let t = c
        .thresholds
        .iter()
        .find(|t| t.becomes_unstable() && t.resolved)
        .expect("a threshold");
    assert!(
        (t.speed_rad_s - exact).abs() <= 1e-6 * exact,
        "threshold {} vs closed form {exact}",
        t.speed_rad_s
    );
    // it is not a grid speed: root-finding, not reading off the grid
    assert!(speeds.iter().all(|w| (w - t.speed_rad_s).abs() > 1e-3));
    // and the damped synchronous crossing of the same branch is there too
    assert!(c
        .critical
        .iter()
        .any(|k| (k.speed_rad_s - exact).abs() < 1e-3 * exact));
}
