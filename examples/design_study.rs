//! A design study in Rust: sweep the joint stiffness of the Table 2 case 1 twin rotor and print
//! the lowest speed at which a mode becomes unstable, for each stiffness.
use freerotor::reference::twin::{TwinData, TABLE2};
use freerotor::study::{grid, Study};
use std::convert::Infallible;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let stiffness_n_m = vec![0.25e6, 0.5e6, 1e6, 2e6, 4e6];
    let build = |k| {
        Ok::<_, Infallible>(
            TwinData {
                k_n_m: k,
                ..TABLE2[0]
            }
            .system(),
        )
    };
    let speeds_rad_s = grid(0.0, 5000.0, 251, false);
    let study = Study::sweep(
        "twin case 1: stiffness",
        speeds_rad_s,
        "k_n_m",
        stiffness_n_m,
        build,
    );
    for p in study.run_in_memory()?.points {
        let k = p.params[0].1;
        match p.margins.threshold_rad_s {
            Some(w) => println!("k = {k:8.2e} N/m: first instability threshold {w:7.1} rad/s"),
            None => println!("k = {k:8.2e} N/m: stable up to 5000 rad/s"),
        }
    }
    Ok(())
}
