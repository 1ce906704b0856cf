//! freerotor as a library: a program that imports the prelude alone builds systems, reads
//! configurations, runs them in closed loop and studies them, and every layer's error reaches
//! its `freerotor::Result` through `?` with the layer's own message.

use freerotor::prelude::*;
use freerotor::reference::twin::TABLE2;
use std::path::{Path, PathBuf};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

#[test]
fn a_study_of_systems_built_in_code_keeps_its_operating_range_orders_and_requirements(
) -> freerotor::Result<()> {
    let points = (1..=2)
        .map(|case| StudyPoint {
            label: format!("case {case}"),
            system: TABLE2[case - 1].system(),
            control: None,
        })
        .collect();
    let speeds: Vec<f64> = (0..=15).map(|k| 100.0 * k as f64).collect();
    let study = Study::of_systems("Table 2, cases 1 and 2", speeds, points)
        .with_operating_rad_s(1000.0)
        .with_operating_range_rad_s([800.0, 1000.0])
        .with_orders(vec![1.0, 2.0])
        .with_requirements(Requirements {
            min_decay_rate_1_s: Some(0.0),
            ..Default::default()
        });
    let report = study.run_in_memory()?;
    assert_eq!(report.study.operating_rad_s, 1000.0);
    assert_eq!(report.study.operating_range_rad_s, [800.0, 1000.0]);
    assert_eq!(report.study.orders, vec![1.0, 2.0]);
    assert_eq!(report.points.len(), 2);
    for p in &report.points {
        let (name, required, actual, pass) = &p.margins.checks[0];
        assert_eq!(name, "min_decay_rate_1_s", "{}", p.label);
        assert_eq!(*required, 0.0);
        assert_eq!(*actual, p.margins.min_decay_rate_1_s);
        assert_eq!(*pass, *actual >= 0.0);
    }
    assert!(
        report.points[0].margins.pass,
        "case 1 is stable at 1000 rad/s"
    );
    Ok(())
}

#[test]
fn a_scenario_takes_a_configurations_state_vector_and_controllers() -> freerotor::Result<()> {
    let cfg = freerotor::config::load(&shipped("closed_loop_case2.toml"))?;
    let (sys, y0) = (cfg.system.unwrap(), cfg.initial_state.unwrap());
    let spec: ControlSpec = cfg.control.unwrap();
    let mut s = Scenario::new(sys);
    assert!(
        s.set_initial(vec![0.0; 3]).is_none(),
        "a state of the wrong length"
    );
    s.set_initial(y0.clone()).unwrap();
    assert_eq!(s.initial().as_slice(), y0.as_slice());
    s.control_spec(&spec)?;
    assert_eq!(
        s.n_controllers(),
        usize::from(spec.attitude.is_some()) + spec.dampers.len()
    );
    s.options.duration_s = 0.005;
    let run = s.run()?;
    assert_eq!(run.traj.y[0], y0);
    assert!(run.command_names.iter().any(|n| n.starts_with("attitude.")));
    Ok(())
}

#[test]
fn an_attitude_controller_points_where_it_is_told_within_its_torque_limit() -> freerotor::Result<()>
{
    let sys = TABLE2[0].system();
    let rotor = sys.body_id("body1").unwrap();
    let spec = AttitudeSpec::new(rotor, 5.0, 0.5, 1000.0)
        .with_direction([0.0, 0.3, 3.0])
        .with_max_torque_n_m(0.2)
        .with_delay_samples(1);
    assert!((spec.direction.norm() - 1.0).abs() < 1e-15);
    assert!(spec.direction.y > 0.0);
    let mut s = Scenario::new(sys.clone());
    for b in [rotor, sys.body_id("body2").unwrap()] {
        s.initial_mut().set(b, Coord::ThetaDot, 1000.0);
    }
    s.attitude(spec);
    s.options.duration_s = 0.01;
    let run = s.run()?;
    // the spin axis is off the commanded direction: the torque is on, and held to its limit
    let torque = |row: &Vec<f64>| row[..3].iter().map(|t| t * t).sum::<f64>().sqrt();
    let most = run.commands.iter().map(torque).fold(0.0, f64::max);
    assert!(most > 0.0 && most <= 0.2 + 1e-12, "{most}");
    Ok(())
}

#[test]
fn states_by_name_and_by_index_are_the_same_numbers() -> freerotor::Result<()> {
    let mut b = SystemBuilder::new();
    let rotor = b.axisymmetric_body("rotor", 20.0, 0.010, 0.015);
    let stator = b.axisymmetric_body("stator", 20.0, 0.010, 0.014);
    b.joint(
        rotor,
        stator,
        &Figure3Joint::isotropic(4e6, 0.25, 45.1, 68.0),
    );
    let sys = b.build()?;
    assert_eq!(sys.body_ids().collect::<Vec<_>>(), vec![rotor, stator]);
    let mut y = sys.initial_state();
    y.set(stator, Coord::PhiX, 0.02);
    y.as_mut_slice()[sys.state_index(rotor, Coord::ThetaDot)] = 1000.0;
    assert_eq!(y.get(rotor, Coord::ThetaDot), 1000.0);
    assert_eq!(y.as_slice()[sys.state_index(stator, Coord::PhiX)], 0.02);
    assert_eq!(y.dissipated_work_j(), 0.0);
    let opts = SimOptions {
        duration_s: 0.01,
        sample_dt_s: 1e-3,
        ..Default::default()
    };
    let traj = integrate(
        &Model::new(&sys, Formulation::Nonlinear),
        0.0,
        y.as_slice(),
        &opts,
    )?;
    let last = freerotor::model::state::StateView::new(&sys, traj.last()).unwrap();
    assert!(
        last.dissipated_work_j() > 0.0,
        "the joint's dampers dissipate"
    );
    Ok(())
}

#[test]
fn every_layers_error_reaches_the_crate_result_with_its_own_message() {
    fn config() -> freerotor::Result<()> {
        freerotor::config::load(Path::new("no/such/file.toml"))?;
        Ok(())
    }
    fn study(dir: &Path) -> freerotor::Result<()> {
        let p = dir.join("bad.study.toml");
        std::fs::write(&p, "title = ")?;
        freerotor::config::study::load(&p)?;
        Ok(())
    }
    fn model() -> freerotor::Result<()> {
        let mut b = SystemBuilder::new();
        b.axisymmetric_body("twice", 1.0, 1.0, 1.0);
        b.axisymmetric_body("twice", 1.0, 1.0, 1.0);
        b.build()?;
        Ok(())
    }
    fn budget() -> freerotor::Result<()> {
        freerotor::numerics::budget::Budget::default().check_dense(1_000_000, "a chain")?;
        Ok(())
    }
    fn distribution() -> freerotor::Result<()> {
        use freerotor::study::uncertainty::Distribution;
        Distribution::Uniform { min: 1.0, max: 0.0 }.check()?;
        Ok(())
    }
    let dir = std::env::temp_dir().join(format!("freerotor-library-use-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let e = config().unwrap_err();
    assert!(matches!(e, Error::Config(_)), "{e:?}");
    assert!(
        e.to_string().starts_with("cannot read `no/such/file.toml`"),
        "{e}"
    );
    let e = study(&dir).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Study(freerotor::study::StudyError::Config(
                freerotor::config::ConfigError::Parse { .. }
            ))
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("bad.study.toml"), "{e}");
    let e = model().unwrap_err();
    assert_eq!(e.to_string(), "two bodies are named `twice`");
    let e = budget().unwrap_err();
    assert!(matches!(e, Error::Budget(_)), "{e:?}");
    assert!(e.to_string().contains("more than the memory limit"), "{e}");
    let e = distribution().unwrap_err();
    assert_eq!(e.to_string(), "the ends must be finite with min < max");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_scenario_continues_its_run_and_is_analysed_as_its_closed_loop() -> freerotor::Result<()> {
    let (sys, y0, spec, _) = crate::common::closed_loop_case(2);
    let setup = || -> freerotor::Result<Scenario> {
        let mut s = Scenario::new(sys.clone());
        s.set_initial(y0.clone());
        s.control_spec(&spec)?;
        s.options.duration_s = 0.01;
        Ok(s)
    };
    // two runs of 10 ms continue each other: the plant where the first ended, the controllers
    // with their held commands; the same end state as one run of 20 ms (to the integrator's
    // tolerance: the second run starts its steps afresh)
    let mut twice = setup()?;
    twice.run()?;
    let second = twice.run()?;
    let mut once = setup()?;
    once.options.duration_s = 0.02;
    let whole = once.run()?;
    let (a, b) = (second.traj.y.last().unwrap(), whole.traj.y.last().unwrap());
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= 1e-6 * scale, "{x} vs {y}");
    }
    assert_eq!(twice.initial().as_slice(), a.as_slice());
    // the scenario's closed loop is the spec's: the same modes at 1000 rad/s
    let from_scenario = setup()?
        .closed_loop()?
        .modes(freerotor::control::Loop::Sampled, 1000.0)?;
    let direct = ClosedLoop::new(&sys, &spec)?.modes(freerotor::control::Loop::Sampled, 1000.0)?;
    assert_eq!(from_scenario.least_decay_1_s(), direct.least_decay_1_s());
    // a controller the analysis does not know: refused with the reason
    let mut custom = setup()?;
    let att = freerotor::control::attitude::AttitudeController::new(
        spec.attitude
            .clone()
            .expect("case 2 has an attitude controller"),
    );
    custom.controller(att);
    let e = custom.closed_loop().unwrap_err().to_string();
    assert!(e.contains("does not know"), "{e}");
    Ok(())
}
