//! Studies analysed in process against the paper's stability statements.
//!
//! The default study reproduces the paper's stability statements, and a study with
//! controllers reports open and closed loop side by side.

use freerotor::analysis::linear::{Direction, ModeKind};
use freerotor::study::{analyse, default_study};
use std::path::Path;

#[test]
fn default_study_reproduces_the_papers_stability_statements() {
    let st = default_study();
    assert_eq!(st.n_points(), 4);
    let r: Vec<_> = (0..4).map(|i| analyse(&st, i).unwrap()).collect();
    let at_op =
        |i: usize| freerotor::analysis::linear::modes(&st.system(i).unwrap(), 1000.0).unwrap();
    // case 1: stable up to its translational critical speed (1549 rad/s), so over the paper's
    // range and at 1000 rad/s; above it rotating damping destabilizes the translational whirl
    let c1 = &r[0];
    let first = c1
        .campbell
        .thresholds
        .iter()
        .filter(|t| t.becomes_unstable())
        .map(|t| t.speed_rad_s)
        .fold(f64::INFINITY, f64::min);
    assert!(
        (first - 1549.193338).abs() < 1e-3,
        "case 1 first threshold {first}"
    );
    assert!(c1.margins.min_decay_rate_1_s > 0.0);
    // case 2: translational forward mode unstable above its critical speed 34.64 rad/s
    let t2 = r[1]
        .campbell
        .thresholds
        .iter()
        .find(|t| t.becomes_unstable() && t.resolved)
        .unwrap();
    assert!(
        (t2.speed_rad_s - 34.641016151377).abs() < 1e-6 * 34.64,
        "{}",
        t2.speed_rad_s
    );
    let b = &r[1].campbell.branches[t2.branch];
    assert_eq!(
        (b.kind, b.direction),
        (ModeKind::Translational, Direction::Forward)
    );
    // case 3: the first forward rotational mode weakly unstable at 1000 rad/s
    let m3 = at_op(2);
    let weakest = m3
        .modes
        .iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s))
        .unwrap();
    assert_eq!(
        (weakest.kind, weakest.direction),
        (ModeKind::Rotational, Direction::Forward)
    );
    assert!(weakest.decay_rate_1_s < 0.0 && weakest.decay_rate_1_s > -1e-3);
    assert!((r[2].margins.min_decay_rate_1_s - weakest.decay_rate_1_s).abs() < 1e-12);
    // case 4: every forward mode unstable at 1000 rad/s
    let m4 = at_op(3);
    let fwd: Vec<_> = m4
        .modes
        .iter()
        .filter(|m| m.direction == Direction::Forward)
        .collect();
    assert_eq!(fwd.len(), 3);
    assert!(fwd.iter().all(|m| m.decay_rate_1_s < 0.0), "{fwd:?}");
}

#[test]
fn study_with_controllers_reports_open_and_closed_loop_side_by_side() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/closed_loop_case2.study.toml");
    let st = freerotor::config::study::load(&path).unwrap();
    assert_eq!(st.n_points(), 3);
    let r: Vec<_> = (0..3).map(|i| analyse(&st, i).unwrap()).collect();
    for p in &r {
        // the plant (open loop) is the same at every point: unstable at 1000 rad/s
        assert!(
            (p.margins.min_decay_rate_1_s + 10.7265).abs() < 1e-3,
            "{}",
            p.margins.min_decay_rate_1_s
        );
    }
    let cl: Vec<_> = r
        .iter()
        .map(|p| p.margins.closed_loop.clone().expect("closed-loop margins"))
        .collect();
    // c_nr = 0: the controller adds nothing, closed loop = open loop
    assert!((cl[0].min_decay_rate_1_s - r[0].margins.min_decay_rate_1_s).abs() < 1e-9);
    // more non-rotating damping, more decay; the default c_nr = 500 stabilizes the rotor,
    // continuous and sampled
    assert!(cl[1].min_decay_rate_1_s > cl[0].min_decay_rate_1_s);
    assert!(cl[2].min_decay_rate_1_s > 0.0 && cl[2].sampled_min_decay_rate_1_s > 0.0);
    // over the speed range (0-1200 rad/s): the closed loop's own Campbell diagram, equal at the
    // operating speed to the single-speed analysis, and different for each c_nr
    let range: Vec<_> = r
        .iter()
        .map(|p| p.closed_loop.clone().expect("closed loop over the range"))
        .collect();
    let op = st
        .speeds_rad_s
        .iter()
        .position(|w| *w == st.operating_rad_s)
        .unwrap();
    for (p, (c, m)) in r.iter().zip(range.iter().zip(&cl)) {
        assert!(
            (c.campbell.least_decay_continuous_1_s[op] - m.min_decay_rate_1_s).abs() < 1e-9,
            "{}: {} vs {}",
            p.label,
            c.campbell.least_decay_continuous_1_s[op],
            m.min_decay_rate_1_s
        );
        assert!(
            (c.campbell.least_decay_sampled_1_s[op] - m.sampled_min_decay_rate_1_s).abs() < 1e-9
        );
        assert_eq!(
            c.campbell.least_decay_continuous_1_s.len(),
            st.speeds_rad_s.len()
        );
    }
    assert!(
        range[1].campbell.least_decay_continuous_1_s[op]
            < range[2].campbell.least_decay_continuous_1_s[op]
    );
    // the shipped damper: 499.75 N s/m synthesized, and the pointing mode turning stable at
    // 170.976 rad/s (continuous loop), as the closed-loop Campbell diagram of the config finds
    assert!((range[2].effective_damping[0].1 - 499.750124937).abs() < 1e-6);
    assert!(range[2]
        .campbell
        .continuous
        .thresholds
        .iter()
        .any(|t| !t.becomes_unstable() && (t.speed_rad_s - 170.976).abs() < 1e-3));
    // the requirement (decay >= 0) is checked on the closed loop
    assert_eq!(
        r.iter().map(|p| p.margins.pass).collect::<Vec<_>>(),
        [false, false, true]
    );
}

#[test]
fn sweep_of_a_counted_field_builds_each_chain() {
    // the number of boom segments swept (the base names segment 50 in [initial]): each point's
    // system has that many segments and the hub
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let src = "base = \"spacecraft_boom.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 10.0\n\
               points = 3\n[[sweep]]\npath = \"chain.n_segments\"\nvalues = [50, 60]\n";
    let st = freerotor::config::study::parse(&dir.join("n.study.toml"), src).unwrap();
    assert_eq!(st.n_points(), 2);
    let n: Vec<usize> = (0..2)
        .map(|i| st.system_and_control(i).unwrap().0.bodies.len())
        .collect();
    assert_eq!(n, vec![51, 61]);
}
