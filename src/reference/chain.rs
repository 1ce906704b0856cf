//! Reference systems beyond the twin rotor of [`crate::reference::twin`], shared by tests and benchmarks.
//!
//! [`free_chain`]: the free chain of identical axisymmetric segments along the spin axis joined
//! by Figure-3 joints, the large system of the Campbell-diagram benchmark.

use crate::model::body::RigidBody;
use crate::model::builder::SystemBuilder;
use crate::model::joint::{Figure3Joint, JointFrame};
use crate::model::system::System;

/// A free chain of `n` segments (mass 2 kg, `J_t` 0.004 kg m², `J_p` 0.005 kg m², 0.1 m apart on
/// the spin axis) joined by `n − 1` isotropic Figure-3 joints: six springs of 1e5 N/m at
/// `(0, 0, ±a)`, `(±a, 0, 0)`, `(0, ±a, 0)` (`a` = 0.04 m) about the joint point, each with a
/// damper beside it (2 N s/m axially, 1.5 N s/m otherwise) rotating with the lower segment.
pub fn free_chain(n: usize) -> System {
    let (h, m, jt, jp) = (0.1, 2.0, 0.004, 0.005);
    let mut b = SystemBuilder::new();
    let segs: Vec<_> = (0..n)
        .map(|i| {
            let seg = RigidBody::axisymmetric(&format!("seg{}", i + 1), m, jt, jp);
            b.body_at(seg, [0.0, 0.0, i as f64 * h])
        })
        .collect();
    let joint = Figure3Joint {
        frame: JointFrame::Lower,
        ..Figure3Joint::isotropic(1e5, 0.04, 2.0, 1.5)
    };
    for (i, pair) in segs.windows(2).enumerate() {
        b.joint_at_points(
            pair[0],
            [0.0, 0.0, h / 2.0],
            pair[1],
            [0.0, 0.0, -h / 2.0],
            &joint,
            |_| (format!("k{i}"), format!("c{i}")),
        );
    }
    b.build_unchecked()
}
