//! Reference systems beyond the twin rotor of [`crate::reference::twin`], shared by tests and benchmarks.
//!
//! [`free_chain`]: the free chain of identical axisymmetric segments along the spin axis joined
//! by Figure-3 joints, the large system of the Campbell-diagram benchmark.

use crate::model::body::RigidBody;
use crate::model::element::{Anchor, Damper, DampingFrame, Spring};
use crate::model::system::System;
use nalgebra::Vector3;

/// A free chain of `n` segments (mass 2 kg, `J_t` 0.004 kg m², `J_p` 0.005 kg m², 0.1 m apart on
/// the spin axis) joined by `n − 1` isotropic Figure-3 joints: six springs of 1e5 N/m at
/// `(0, 0, ±a)`, `(±a, 0, 0)`, `(0, ±a, 0)` (`a` = 0.04 m) about the joint point, each with a
/// damper beside it (2 N s/m axially, 1.5 N s/m otherwise) rotating with the lower segment.
pub fn free_chain(n: usize) -> System {
    let (h, m, jt, jp) = (0.1, 2.0, 0.004, 0.005);
    let mut s = System::default();
    for i in 0..n {
        s.bodies
            .push(RigidBody::axisymmetric(&format!("seg{}", i + 1), m, jt, jp));
        s.rest_positions_m
            .push(Vector3::new(0.0, 0.0, i as f64 * h));
    }
    let a = 0.04;
    for i in 0..n.saturating_sub(1) {
        let top = Vector3::new(0.0, 0.0, h / 2.0);
        let bot = Vector3::new(0.0, 0.0, -h / 2.0);
        for (k, off, c) in [
            (1e5, Vector3::new(0.0, 0.0, a), 2.0),
            (1e5, Vector3::new(0.0, 0.0, -a), 2.0),
            (1e5, Vector3::new(a, 0.0, 0.0), 1.5),
            (1e5, Vector3::new(-a, 0.0, 0.0), 1.5),
            (1e5, Vector3::new(0.0, a, 0.0), 1.5),
            (1e5, Vector3::new(0.0, -a, 0.0), 1.5),
        ] {
            let (pa, pb) = (Anchor::Body(i, top + off), Anchor::Body(i + 1, bot + off));
            s.springs.push(Spring {
                name: format!("k{i}"),
                a: pa.clone(),
                b: pb.clone(),
                stiffness_n_m: k,
            });
            s.dampers.push(Damper {
                name: format!("c{i}"),
                a: pa,
                b: pb,
                damping_n_s_m: c,
                frame: DampingFrame::Body(i),
            });
        }
    }
    s
}
