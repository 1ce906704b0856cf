//! The linearized model as a time-domain [`Dynamics`](crate::numerics::integrate::Dynamics)
//! in the system's state layout ([`LinearSim`]).

use super::assembly::{LinearError, LinearModel};
use crate::model::system::System;
use nalgebra::{DMatrix, DVector};

/// The linearized model as a time-domain [`crate::numerics::integrate::Dynamics`] in the system's state
/// layout `[q, q̇, W]`: the spin angles are `θ = Ωt + ψ`, the spin rates `Ω + ψ̇`.
#[derive(Clone, Debug)]
pub struct LinearSim {
    /// The matrices.
    pub model: LinearModel,
    a: DMatrix<f64>,
    scratch: std::cell::RefCell<LinearScratch>,
}

/// Buffers of [`LinearSim`]'s right-hand side, allocated once.
#[derive(Clone, Debug)]
struct LinearScratch {
    x: DVector<f64>,
    xd: DVector<f64>,
    xt: nalgebra::RowDVector<f64>,
    xt_d: nalgebra::RowDVector<f64>,
    p: DMatrix<f64>,
}

impl LinearSim {
    /// The linearized `sys` at spin speed `omega`.
    pub fn new(sys: &System, omega: f64) -> Result<Self, LinearError> {
        let model = LinearModel::new(sys, omega)?;
        let a = model.state_matrix();
        let n2 = a.nrows();
        let scratch = std::cell::RefCell::new(LinearScratch {
            x: DVector::zeros(n2),
            xd: DVector::zeros(n2),
            xt: nalgebra::RowDVector::zeros(n2),
            xt_d: nalgebra::RowDVector::zeros(n2),
            p: DMatrix::zeros(1, 1),
        });
        Ok(Self { model, a, scratch })
    }
}

impl crate::numerics::integrate::Dynamics for LinearSim {
    fn dim(&self) -> usize {
        self.a.nrows() + 1
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let n2 = self.a.nrows();
        let nd = n2 / 2;
        let w = self.model.omega_rad_s;
        let mut guard = self.scratch.borrow_mut();
        let LinearScratch { x, xd, xt, xt_d, p } = &mut *guard;
        x.copy_from_slice(&y[..n2]);
        for i in (5..nd).step_by(6) {
            x[i] -= w * t;
            x[nd + i] -= w;
        }
        // the products of `A x` and `xᵀ D x`, in place (the same kernels as the operators)
        xd.gemm(1.0, &self.a, x, 0.0);
        for i in 0..n2 {
            dy[i] = xd[i];
        }
        for i in (5..nd).step_by(6) {
            dy[i] += w;
        }
        x.transpose_to(xt);
        xt_d.gemm(1.0, xt, &self.model.diss, 0.0);
        p.gemm(1.0, xt_d, x, 0.0);
        dy[n2] = p[(0, 0)];
    }
}
