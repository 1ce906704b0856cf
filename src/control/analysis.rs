//! The closed loop linearized about steady spin (constraints inactive).
//!
//! About the reference of [`crate::analysis::linear`] (every body spinning at `Ω` about `Z`, reference
//! spin angle 0 so that the carrier frame coincides with the inertial frame), each controller is
//! a linear map from the plant state `x = [q, q̇]` to a vector `g` of inertial forces or torques:
//!
//! * **damper** (per point `p` on the spin axis): the target is
//!   `f_p = −c_nr (D_p q̇ + ΔV_p q) + c_x (D_p q̇ + (ΔV_p − Ω[e_z]× D_p) q)` with
//!   `D_p = J_b − J_a` and `ΔV_p = V_b − V_a` the point Jacobians of [`crate::analysis::linear`] (the
//!   inertial and the carrier-frame relative velocity); the unconstrained QP returns
//!   `g = L₁ f + L₂ g_prev`, `L₁ = B (BᵀWB + αI)⁺ BᵀW`, `L₂ = σ B (BᵀWB + αI)⁺ B⁺`, with
//!   `α = ρ` in continuous time and `α = ρ + σ`, `L₂` active, in discrete time. The forces enter
//!   as `Q = Σ_p D_pᵀ g_p`. `L₁` and `L₂` must commute with rotations about the spin axis
//!   (an axisymmetric actuator layout), else the loop is time-periodic and is refused.
//! * **attitude**: `τ_x = −k_p s φy_a − k_d φ̇x_a`, `τ_y = k_p s φx_a − k_d φ̇y_a` on the carrier
//!   `a` (`s` the spin sense), `Q_rot,a = τ`.
//!
//! With `compensate_hold` the damper's discrete-time target is turned by `R3(Ω T (d + ½))`
//! (`d` the configured delay; extra delay added by [`ClosedLoop::delay_margins`](super::ClosedLoop::delay_margins) is not compensated).
//!
//! *Continuous time* (ideal: no sampling, no delay): the gains enter the matrices,
//! `C_cl = C − ∂Q/∂q̇`, `K_c,cl = K_c − ∂Q/∂q`, and [`crate::analysis::linear::modes_of`] gives the
//! classified closed-loop whirl speeds.
//!
//! *Discrete time* with zero-order hold: the state is augmented with each controller's held
//! output `g_c` and its delay line (`d_c` past targets). Between samples
//! `ẋ = A x + Σ B_c g_c` and `ġ_c = S_c g_c`, where `S_c = Ω [e_z]×` for the damper (its forces
//! are held in the carrier frame, which turns) and `0` for the attitude torque (held in inertial
//! axes); delayed targets turn with the carrier likewise. At a sample of controller `c` its
//! output and delay line reset. With periods `T_c = n_c T₀` the monodromy matrix over the
//! hyperperiod `T_h = lcm(n_c) T₀` is the ordered product of `exp(A_aug T₀)` and the resets; its
//! eigenvalues `μ` give `s = ln μ / T_h` (frequencies aliased modulo `2π/T_h`; decay rates
//! exact). Eigenvalues within `1e-6` of 1 are the free rotor's rigid-body motions.

use super::damper::DamperSpec;
use super::ControlError;
use super::ControlSpec;
use super::ControllerId;
use crate::analysis::linear::{whirl_speed, LinearModel};
use crate::model::system::System;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use num_complex::Complex64 as C64;

/// One controller as a linear map.
#[derive(Clone, Debug)]
pub struct LinearController {
    /// Which controller of the loop.
    pub id: ControllerId,
    /// Name.
    pub name: String,
    /// Target map `y = F x` (`n_out × 2 n_dof`).
    pub f: DMatrix<f64>,
    /// Output map of continuous time, `g = L₁ y`.
    pub l1_cont: DMatrix<f64>,
    /// Output map of discrete time, `g_k = L₁ y + L₂ g_{k−1}`.
    pub l1_disc: DMatrix<f64>,
    /// Smoothing map `L₂` of discrete time.
    pub l2_disc: DMatrix<f64>,
    /// Generator of the held output between samples.
    pub s: DMatrix<f64>,
    /// Generalized forces `Q = B_q g` (`n_dof × n_out`).
    pub bq: DMatrix<f64>,
    /// Sample period, s.
    pub period_s: f64,
    /// Delay, samples.
    pub delay_samples: usize,
    /// Actuator lag per sample `α` (0: ideal): the held output becomes
    /// `g_k = α g_{k−1} + (1 − α)(L₁ y + L₂ g_{k−1})`.
    pub lag_alpha: f64,
}

fn point_jacobians(
    nd: usize,
    body: usize,
    p: &Vector3<f64>,
    omega: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    // reference spin angle 0: lever arm ρ = p
    let rho = *p;
    let ez = Vector3::z();
    let sk = -crate::model::scalar::skew(&rho);
    let vq: Matrix3<f64> = (ez * rho.transpose() - rho * ez.transpose()) * omega;
    let mut j = DMatrix::zeros(3, nd);
    let mut v = DMatrix::zeros(3, nd);
    for r in 0..3 {
        j[(r, 6 * body + r)] = 1.0;
        for c in 0..3 {
            j[(r, 6 * body + 3 + c)] = sk[(r, c)];
            v[(r, 6 * body + 3 + c)] = vq[(r, c)];
        }
    }
    (j, v)
}

fn blockdiag_rot(p: usize, angle: f64) -> DMatrix<f64> {
    let (s, c) = angle.sin_cos();
    let mut r = DMatrix::zeros(3 * p, 3 * p);
    for k in 0..p {
        let o = 3 * k;
        r[(o, o)] = c;
        r[(o, o + 1)] = s;
        r[(o + 1, o)] = -s;
        r[(o + 1, o + 1)] = c;
        r[(o + 2, o + 2)] = 1.0;
    }
    r
}

/// `L₁` and `L₂` of a damper for effort weight `alpha` (and smoothing `sigma`).
pub(crate) fn qp_maps(d: &DamperSpec, alpha: f64, sigma: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let b = d.b_matrix();
    let m = b.ncols();
    let w = DMatrix::from_diagonal(&d.w_diag());
    let h = b.transpose() * &w * &b + DMatrix::identity(m, m) * alpha;
    let hp = h
        .clone()
        .pseudo_inverse(1e-12 * h.amax().max(1e-300))
        .expect("svd");
    let l1 = &b * &hp * b.transpose() * &w;
    let l2 = if sigma > 0.0 {
        let bp = b.clone().pseudo_inverse(1e-12).expect("svd");
        &b * &hp * bp * sigma
    } else {
        DMatrix::zeros(b.nrows(), b.nrows())
    };
    (l1, l2)
}

fn check_axisym(name: &str, m: &DMatrix<f64>, p: usize) -> Result<(), ControlError> {
    let r = blockdiag_rot(p, 0.731);
    let d = (&r * m * r.transpose() - m).amax();
    if d > 1e-9 * m.amax().max(1e-300) {
        return Err(ControlError::NotLinearizable(format!(
            "damper `{name}`: the actuator layout is not symmetric about the spin axis (the \
             closed loop is time-periodic)"
        )));
    }
    Ok(())
}

/// The linear maps of every controller of `spec` about steady spin at `omega` (rad/s), with
/// `c_nr` of every damper multiplied by `c_scale`.
pub fn linear_controllers(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
) -> Result<Vec<LinearController>, ControlError> {
    let nd = sys.n_dof();
    let mut out = Vec::new();
    if let Some(a) = &spec.attitude {
        if (a.direction - Vector3::z()).norm() > 1e-12 {
            return Err(ControlError::NotLinearizable(
                "the attitude command must be the spin axis +Z of the reference state".into(),
            ));
        }
        let c = a.carrier.index();
        let s = if omega < 0.0 { -1.0 } else { 1.0 };
        let mut f = DMatrix::zeros(3, 2 * nd);
        f[(0, 6 * c + 4)] = -a.kp_n_m * s;
        f[(0, nd + 6 * c + 3)] = -a.kd_n_m_s;
        f[(1, 6 * c + 3)] = a.kp_n_m * s;
        f[(1, nd + 6 * c + 4)] = -a.kd_n_m_s;
        let mut bq = DMatrix::zeros(nd, 3);
        for r in 0..3 {
            bq[(6 * c + 3 + r, r)] = 1.0;
        }
        out.push(LinearController {
            id: ControllerId::Attitude,
            name: "attitude".into(),
            f,
            l1_cont: DMatrix::identity(3, 3),
            l1_disc: DMatrix::identity(3, 3),
            l2_disc: DMatrix::zeros(3, 3),
            s: DMatrix::zeros(3, 3),
            bq,
            period_s: 1.0 / a.rate_hz,
            delay_samples: a.delay_samples,
            lag_alpha: 0.0,
        });
    }
    for (di, d) in spec.dampers.iter().enumerate() {
        let (pts, _) = d.point_pairs();
        let off_axis = |p: &Vector3<f64>| p.x.abs() > 1e-12 || p.y.abs() > 1e-12;
        if pts.iter().any(|(p, q)| off_axis(p) || off_axis(q)) {
            return Err(ControlError::NotLinearizable(format!(
                "damper `{}`: actuator points off the spin axis make the linearized loop \
                 time-periodic",
                d.name
            )));
        }
        let np = pts.len();
        let mut f = DMatrix::zeros(3 * np, 2 * nd);
        let mut bq = DMatrix::zeros(nd, 3 * np);
        let c_nr = d.c_nr_n_s_m * c_scale;
        let c_x = d.cancel_rotating_n_s_m;
        let ez = crate::model::scalar::skew(&Vector3::z()) * omega;
        let ezm = DMatrix::from_iterator(3, 3, ez.iter().copied());
        for (k, p) in pts.iter().enumerate() {
            let (ja, va) = point_jacobians(nd, d.carrier.index(), &p.0, omega);
            let (jb, vb) = point_jacobians(nd, d.other.index(), &p.1, omega);
            let dj = &jb - &ja;
            let dv = &vb - &va;
            let dv_rot = &dv - &ezm * &dj;
            let fq = &dv * (-c_nr) + &dv_rot * c_x;
            let fqd = &dj * (c_x - c_nr);
            f.view_mut((3 * k, 0), (3, nd)).copy_from(&fq);
            f.view_mut((3 * k, nd), (3, nd)).copy_from(&fqd);
            bq.view_mut((0, 3 * k), (nd, 3)).copy_from(&dj.transpose());
        }
        if d.lag_alpha() > 0.0 && d.sigma > 0.0 {
            return Err(ControlError::NotLinearizable(format!(
                "damper `{}`: an actuator lag (bandwidth_hz) with smoothing sigma > 0 (the QP \
                 then remembers its command, the plant the lagged force: two states the \
                 linear analysis does not hold)",
                d.name
            )));
        }
        let (l1c, _) = qp_maps(d, d.rho, 0.0);
        let (mut l1d, l2d) = qp_maps(d, d.rho + d.sigma, d.sigma);
        for m in [&l1c, &l1d, &l2d] {
            check_axisym(&d.name, m, np)?;
        }
        if d.compensate_hold {
            // the target is turned by R3(Ω T (d + ½)) before the solve
            let turn = omega * (d.delay_samples as f64 + 0.5) / d.rate_hz;
            l1d = &l1d * blockdiag_rot(np, turn);
        }
        let mut s = DMatrix::zeros(3 * np, 3 * np);
        for k in 0..np {
            // d/dt of a vector fixed in the carrier frame, inertial components: Ω e_z × g
            s[(3 * k, 3 * k + 1)] = -omega;
            s[(3 * k + 1, 3 * k)] = omega;
        }
        out.push(LinearController {
            id: ControllerId::Damper(di),
            name: d.name.clone(),
            f,
            l1_cont: l1c,
            l1_disc: l1d,
            l2_disc: l2d,
            s,
            bq,
            period_s: 1.0 / d.rate_hz,
            delay_samples: d.delay_samples,
            lag_alpha: d.lag_alpha(),
        });
    }
    Ok(out)
}

/// The continuous-time closed-loop matrices (ideal controllers) at `omega`.
pub fn closed_loop_model(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
) -> Result<LinearModel, ControlError> {
    let mut lm = LinearModel::new(sys, omega)?;
    let nd = sys.n_dof();
    for c in linear_controllers(sys, spec, omega, c_scale)? {
        let k = &c.bq * &c.l1_cont * &c.f; // Q = k x
        lm.kc -= k.view((0, 0), (nd, nd));
        lm.c -= k.view((0, nd), (nd, nd));
    }
    Ok(lm)
}

/// Hyperperiod of the control rates of `spec` (the least common multiple of the periods, as
/// [`monodromy`] takes it), s; `None` without controllers.
pub fn hyperperiod(spec: &ControlSpec) -> Option<f64> {
    let periods: Vec<f64> = spec
        .attitude
        .iter()
        .map(|a| 1.0 / a.rate_hz)
        .chain(spec.dampers.iter().map(|d| 1.0 / d.rate_hz))
        .collect();
    let t0 = periods.iter().copied().fold(f64::INFINITY, f64::min);
    if !t0.is_finite() {
        return None;
    }
    let n = periods
        .iter()
        .map(|p| (p / t0).round() as u64)
        .fold(1u64, |l, k| l / gcd(l, k) * k);
    Some(n as f64 * t0)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The monodromy matrix of the sampled loop over its hyperperiod, and the hyperperiod (s).
/// `extra_delay[c]` adds samples of delay to controller `c`.
pub fn monodromy(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
    extra_delay: &[usize],
) -> Result<(DMatrix<f64>, f64), ControlError> {
    let lm = LinearModel::new(sys, omega)?;
    let a = lm.state_matrix();
    let nd = sys.n_dof();
    let nx = 2 * nd;
    let mut ctrls = linear_controllers(sys, spec, omega, c_scale)?;
    for (c, e) in ctrls.iter_mut().zip(extra_delay) {
        c.delay_samples += e;
    }
    if ctrls.is_empty() {
        return Err(ControlError::NotLinearizable("no controllers".into()));
    }
    let t0 = ctrls
        .iter()
        .map(|c| c.period_s)
        .fold(f64::INFINITY, f64::min);
    let mut ticks = Vec::new();
    for c in &ctrls {
        let r = c.period_s / t0;
        if (r - r.round()).abs() > 1e-9 * r {
            return Err(ControlError::NotLinearizable(format!(
                "the control periods are not commensurate ({} s against {} s)",
                c.period_s, t0
            )));
        }
        ticks.push(r.round() as u64);
    }
    let hyper = ticks.iter().fold(1u64, |l, &n| l / gcd(l, n) * n);
    if hyper > 10_000 {
        return Err(ControlError::NotLinearizable(
            "the hyperperiod of the control rates exceeds 10000 base periods".into(),
        ));
    }
    // augmented state layout
    let mut off = Vec::new();
    let mut n = nx;
    for c in &ctrls {
        off.push(n);
        n += c.f.nrows() * (1 + c.delay_samples);
    }
    let mut gen = DMatrix::zeros(n, n);
    gen.view_mut((0, 0), (nx, nx)).copy_from(&a);
    let minv = DMatrix::from_diagonal(&lm.m.diagonal().map(|v| 1.0 / v));
    for (c, &o) in ctrls.iter().zip(&off) {
        let no = c.f.nrows();
        let bx = &minv * &c.bq;
        gen.view_mut((nd, o), (nd, no)).copy_from(&bx);
        for blk in 0..=c.delay_samples {
            gen.view_mut((o + blk * no, o + blk * no), (no, no))
                .copy_from(&c.s);
        }
    }
    let e = (gen * t0).exp();
    let resets: Vec<DMatrix<f64>> = ctrls
        .iter()
        .zip(&off)
        .map(|(c, &o)| {
            let no = c.f.nrows();
            let d = c.delay_samples;
            let mut r = DMatrix::identity(n, n);
            // clear the controller's rows
            r.view_mut((o, 0), (no * (1 + d), n)).fill(0.0);
            // the actuator lag: a share 1 − α of the new output, α of the held one
            let a = c.lag_alpha;
            if d == 0 {
                let lf = &c.l1_disc * &c.f * (1.0 - a);
                r.view_mut((o, 0), (no, nx)).copy_from(&lf);
            } else {
                let last = o + d * no;
                r.view_mut((o, last), (no, no))
                    .copy_from(&(&c.l1_disc * (1.0 - a)));
                for i in (2..=d).rev() {
                    r.view_mut((o + i * no, o + (i - 1) * no), (no, no))
                        .fill_with_identity();
                }
                r.view_mut((o + no, 0), (no, nx)).copy_from(&c.f);
            }
            let cur = r.view((o, o), (no, no))
                + &c.l2_disc * (1.0 - a)
                + DMatrix::<f64>::identity(no, no) * a;
            r.view_mut((o, o), (no, no)).copy_from(&cur);
            r
        })
        .collect();
    let mut phi = DMatrix::identity(n, n);
    for j in 0..hyper {
        for (ci, &nt) in ticks.iter().enumerate() {
            if j % nt == 0 {
                phi = &resets[ci] * phi;
            }
        }
        phi = &e * phi;
    }
    Ok((phi, hyper as f64 * t0))
}

/// A closed-loop eigenvalue of the sampled loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscreteMode {
    /// Eigenvalue of the monodromy matrix.
    pub mu: C64,
    /// Whirl speed `λ = Im s − i Re s` of `s = ln μ / T_h`: frequency (aliased), rad/s, and
    /// decay rate, 1/s.
    pub lambda: C64,
}

/// Non-rigid eigenvalues of the sampled loop (sorted by decay rate, least stable first).
pub fn discrete_modes(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
    extra_delay: &[usize],
) -> Result<Vec<DiscreteMode>, ControlError> {
    let (phi, th) = monodromy(sys, spec, omega, c_scale, extra_delay)?;
    let eig = crate::numerics::linalg::real_eigenvalues_faer(&phi)
        .ok_or_else(|| ControlError::NotLinearizable("eigenvalues did not converge".into()))?;
    let mut out: Vec<DiscreteMode> = eig
        .into_iter()
        .filter(|mu| (mu - C64::new(1.0, 0.0)).norm() > 1e-6 && mu.norm() > 1e-300)
        .map(|mu| DiscreteMode {
            mu,
            lambda: whirl_speed(mu.ln() / th),
        })
        .collect();
    out.sort_by(|a, b| a.lambda.im.total_cmp(&b.lambda.im));
    Ok(out)
}

/// The range of the multiplier `κ` of every damper's `c_nr` that keeps the loop stable,
/// searched on `[1e-4, 1e4]` (bounds at the ends of that interval mean "at least as far").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StableRange {
    /// Smallest stable multiplier (0 when stable down to zero damping).
    pub lower: f64,
    /// Largest stable multiplier.
    pub upper: f64,
    /// Whether the configured value (`κ = 1`) is stable.
    pub nominal_stable: bool,
}

/// The damping a damper synthesizes where no constraint binds: the QP returns `g = L₁ f` of the
/// target `f = −c_nr v_rel` (continuous time), and its effort term `ρ‖u‖²` makes `L₁` less than
/// the identity: `L₁ = B (BᵀWB + ρI)⁺ BᵀW`, on an axisymmetric layout `κ` times the identity
/// on the plane the actuators span (`κ = β / (β + ρ)`, `β` the eigenvalue of `BᵀWB` there:
/// 2 for a pair of opposed actuators per axis). The loop then acts as a passive non-rotating
/// damper of `κ c_nr` ([`passive_equivalent`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EffectiveDamping {
    /// Damper name.
    pub damper: String,
    /// Configured `c_nr`, N s/m.
    pub c_nr_n_s_m: f64,
    /// `κ` in the plane normal to the spin axis (the mean over the damper's points).
    pub lateral_gain: f64,
    /// `κ` along the spin axis.
    pub axial_gain: f64,
    /// `β` of the lateral plane (`None` where `ρ = 0` or no actuator acts there).
    pub lateral_beta: Option<f64>,
    /// Whether `L₁` is `diag(κ, κ, κ_z)` at every point, so that the loop is exactly a passive
    /// damper of `κ c_nr` laterally and `κ_z c_nr` axially.
    pub isotropic: bool,
}

impl EffectiveDamping {
    /// Synthesized non-rotating damping in the lateral plane, N s/m.
    pub fn lateral_n_s_m(&self) -> f64 {
        self.lateral_gain * self.c_nr_n_s_m
    }

    /// Synthesized non-rotating damping along the spin axis, N s/m.
    pub fn axial_n_s_m(&self) -> f64 {
        self.axial_gain * self.c_nr_n_s_m
    }
}

/// The effective non-rotating damping of a damper (continuous time, no constraint binding).
pub fn effective_damping(d: &DamperSpec) -> EffectiveDamping {
    let (l1, _) = qp_maps(d, d.rho, 0.0);
    let np = l1.nrows() / 3;
    let (mut lat, mut ax) = (0.0, 0.0);
    let mut isotropic = true;
    let first = (l1[(0, 0)], l1[(2, 2)]);
    let tol = 1e-12 * l1.amax().max(1.0);
    for i in 0..l1.nrows() {
        for j in 0..l1.ncols() {
            if i != j && l1[(i, j)].abs() > tol {
                isotropic = false;
            }
        }
    }
    for k in 0..np {
        let (x, y, z) = (
            l1[(3 * k, 3 * k)],
            l1[(3 * k + 1, 3 * k + 1)],
            l1[(3 * k + 2, 3 * k + 2)],
        );
        if (x - y).abs() > tol || (x - first.0).abs() > tol || (z - first.1).abs() > tol {
            isotropic = false;
        }
        lat += 0.5 * (x + y);
        ax += z;
    }
    let n = np.max(1) as f64;
    let (lateral_gain, axial_gain) = (lat / n, ax / n);
    let lateral_beta = (d.rho > 0.0 && lateral_gain > 0.0 && lateral_gain < 1.0)
        .then(|| d.rho * lateral_gain / (1.0 - lateral_gain));
    EffectiveDamping {
        damper: d.name.clone(),
        c_nr_n_s_m: d.c_nr_n_s_m,
        lateral_gain,
        axial_gain,
        lateral_beta,
        isotropic,
    }
}

/// `sys` with every damper of `spec` replaced by what it synthesizes: at each of its points a
/// passive non-rotating damper of `κ c_nr` between its two bodies (and, for
/// `cancel_rotating_n_s_m`, a rotating one of `−κ c_x` in the carrier's frame). Exact for an
/// isotropic damper with `κ = κ_z` ([`EffectiveDamping::isotropic`]); with `κ_z ≠ κ` (no axial
/// actuator) the lateral motion is still exact, since the linear model decouples it from the
/// axial. Errors for a damper that is not isotropic.
pub fn passive_equivalent(sys: &System, spec: &ControlSpec) -> Result<System, ControlError> {
    passive_dampers(sys, spec, false)
}

/// `sys` with every damper of `spec` replaced by a passive *rotating* damper of the same
/// coefficient `κ c_nr`, dissipating in the carrier's frame (A31–A33) at the damper's points: the
/// passive alternative a designer compares an active non-rotating damper with (above the first
/// critical speed rotating damping drives the forward whirl unstable). Errors as
/// [`passive_equivalent`].
pub fn passive_rotating(sys: &System, spec: &ControlSpec) -> Result<System, ControlError> {
    passive_dampers(sys, spec, true)
}

fn passive_dampers(
    sys: &System,
    spec: &ControlSpec,
    rotating: bool,
) -> Result<System, ControlError> {
    use crate::model::element::{Anchor, Damper, DampingFrame};
    let mut out = sys.clone();
    for d in &spec.dampers {
        let e = effective_damping(d);
        if !e.isotropic {
            return Err(ControlError::NotLinearizable(format!(
                "damper `{}`: its QP map is not isotropic, so it is no passive damper",
                d.name
            )));
        }
        let (pts, _) = d.point_pairs();
        for (k, (p, q)) in pts.iter().enumerate() {
            let (a, b) = (Anchor::Body(d.carrier, *p), Anchor::Body(d.other, *q));
            out.dampers.push(Damper {
                name: format!("{}_passive{k}", d.name),
                a: a.clone(),
                b: b.clone(),
                damping_n_s_m: e.lateral_n_s_m(),
                frame: if rotating {
                    DampingFrame::Body(d.carrier)
                } else {
                    DampingFrame::Inertial
                },
            });
            if d.cancel_rotating_n_s_m != 0.0 && !rotating {
                out.dampers.push(Damper {
                    name: format!("{}_cancel{k}", d.name),
                    a,
                    b,
                    damping_n_s_m: -e.lateral_gain * d.cancel_rotating_n_s_m,
                    frame: DampingFrame::Body(d.carrier),
                });
            }
        }
    }
    Ok(out)
}

/// The steady response of the continuous closed loop to the sensor's constant biases
/// ([`super::sensor::SensorBias`], carrier axes) at steady spin `omega`.
///
/// A bias is an input, not a change of the loop: it moves no eigenvalue. Fixed in the carrier,
/// it offsets each controller's output by a constant in carrier axes (damper:
/// `Δg = L₁ Δf`, `Δf = −c_nr (b_v + Ω_m × b_d) + c_x b_v` at every point, `Ω_m = Ω e_z + b_ω`;
/// attitude: `Δτ = −k_p s (e_z × b_att) − k_d (b_ω − b_ω,z e_z)`, first order), whose inertial
/// image turns with the carrier: a forward synchronous forcing, like an unbalance. The steady
/// state solves `(−Ω² M + iΩ (C + G) + K + K_c) q̂ = Q̂` with the closed-loop matrices; in the
/// carrier it is constant. The axial and spin-axis parts of a bias (a constant force along
/// `e_z` between two free bodies, a torque about the spin axis) have no steady state and are
/// left out.
#[derive(Clone, Debug, PartialEq)]
pub struct BiasResponse {
    /// Spin speed, rad/s.
    pub omega_rad_s: f64,
    /// Steady generalized coordinates, complex amplitudes of the inertial synchronous whirl
    /// (`q(t) = Re(q̂ e^{iΩt})`).
    pub q_hat: Vec<C64>,
    /// Per damper: name, and per point the steady relative displacement and the steady force
    /// on the other body, carrier axes (constant).
    pub dampers: Vec<(String, Vec<SteadyPoint>)>,
    /// Per damper: the steady actuator forces (least-norm split of the steady force over the
    /// actuators, the QP's where no limit binds and `W = I`), N, and their 2-norm.
    pub actuator_forces_n: Vec<(String, Vec<f64>, f64)>,
    /// Steady tilt of the carrier's spin axis, rad (the pointing error the bias leaves).
    pub carrier_tilt_rad: f64,
}

/// At one damper point: the steady relative displacement and the steady force on the other
/// body, carrier axes.
pub type SteadyPoint = (Vector3<f64>, Vector3<f64>);

/// The complex amplitude `ŵ` of `R3(Ωt) v` per 3-vector block (`z` dropped: not synchronous).
fn turning(v: &DVector<f64>) -> DVector<C64> {
    let mut w = DVector::from_element(v.len(), C64::new(0.0, 0.0));
    for k in 0..v.len() / 3 {
        let c = C64::new(v[3 * k], v[3 * k + 1]);
        w[3 * k] = c;
        w[3 * k + 1] = C64::new(0.0, -1.0) * c;
    }
    w
}

/// The steady response to the sensor biases of `spec` (see [`BiasResponse`]); `sampled`: of
/// the sampled loop.
///
/// In the steady state every damper signal is constant in the carrier: measurements, targets
/// and commands. A held constant is exact, a delayed or lagged one unchanged, so the sampled
/// damper acts on it exactly as `L = (I − L₂)⁻¹ L₁` of discrete time (the hold compensation's
/// turn included): the sampled steady state is exact for the dampers. The attitude torque is
/// held in inertial axes, where the steady signal turns: it is taken in continuous time.
pub(crate) fn bias_response(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    sampled: bool,
) -> Result<BiasResponse, ControlError> {
    let b = spec.noise.bias;
    let nd = sys.n_dof();
    let mut ctrls = linear_controllers(sys, spec, omega, 1.0)?;
    if sampled {
        for c in ctrls.iter_mut().filter(|c| c.id != ControllerId::Attitude) {
            let n = c.l2_disc.nrows();
            let inv = (DMatrix::identity(n, n) - &c.l2_disc)
                .try_inverse()
                .ok_or_else(|| {
                    ControlError::NotLinearizable(format!(
                        "damper `{}`: I − L₂ is singular: no steady command",
                        c.name
                    ))
                })?;
            c.l1_cont = inv * &c.l1_disc;
        }
    }
    let mut lm = LinearModel::new(sys, omega)?;
    for c in &ctrls {
        let k = &c.bq * &c.l1_cont * &c.f;
        lm.kc -= k.view((0, 0), (nd, nd));
        lm.c -= k.view((0, nd), (nd, nd));
    }
    let ez = Vector3::z();
    let mut q = DVector::from_element(nd, C64::new(0.0, 0.0));
    // each controller's steady output offset, carrier axes = inertial at spin angle 0
    let mut offsets: Vec<DVector<f64>> = Vec::new();
    for c in &ctrls {
        let dg = if let (ControllerId::Attitude, Some(a)) = (c.id, &spec.attitude) {
            let s = if omega < 0.0 { -1.0 } else { 1.0 };
            let tau = -ez.cross(&b.attitude_rad) * (a.kp_n_m * s)
                - (b.rate_rad_s - ez * b.rate_rad_s.z) * a.kd_n_m_s;
            DVector::from_column_slice(tau.as_slice())
        } else if let ControllerId::Damper(di) = c.id {
            let d = &spec.dampers[di];
            let w = ez * omega + b.rate_rad_s;
            let df = -(b.velocity_m_s + w.cross(&b.displacement_m)) * d.c_nr_n_s_m
                + b.velocity_m_s * d.cancel_rotating_n_s_m;
            let np = c.l1_cont.nrows() / 3;
            let mut f = DVector::zeros(3 * np);
            for k in 0..np {
                f.rows_mut(3 * k, 3).copy_from(&df);
            }
            &c.l1_cont * f
        } else {
            DVector::zeros(c.f.nrows())
        };
        let w = turning(&dg);
        q += c.bq.map(|x| C64::new(x, 0.0)) * &w;
        offsets.push(dg);
    }
    let i = C64::new(0.0, 1.0);
    let cm = |m: &DMatrix<f64>| m.map(|x| C64::new(x, 0.0));
    let dyn_stiff = cm(&(&lm.k + &lm.kc)) - cm(&lm.m) * C64::new(omega * omega, 0.0)
        + cm(&(&lm.c + &lm.g)) * (i * omega);
    let q_hat = dyn_stiff.lu().solve(&q).ok_or_else(|| {
        ControlError::NotLinearizable(format!(
            "the closed loop resonates at the spin speed {omega} rad/s: no steady bias response"
        ))
    })?;
    let mut x_hat = DVector::from_element(2 * nd, C64::new(0.0, 0.0));
    x_hat.rows_mut(0, nd).copy_from(&q_hat);
    x_hat.rows_mut(nd, nd).copy_from(&(&q_hat * (i * omega)));
    // a forward synchronous vector v̂ (v̂_y = −i v̂_x) is the constant (Re v̂_x, Im v̂_x) in the
    // carrier
    let carrier = |vx: C64| Vector3::new(vx.re, vx.im, 0.0);
    let mut dampers = Vec::new();
    let mut actuator_forces_n = Vec::new();
    for (c, dg) in ctrls.iter().zip(&offsets) {
        let ControllerId::Damper(di) = c.id else {
            continue;
        };
        let d = &spec.dampers[di];
        let g_hat = c.l1_cont.map(|x| C64::new(x, 0.0)) * (c.f.map(|x| C64::new(x, 0.0)) * &x_hat)
            + turning(dg);
        let np = c.l1_cont.nrows() / 3;
        let mut pts = Vec::new();
        let mut g_carrier = DVector::zeros(3 * np);
        for k in 0..np {
            // relative displacement: the damper's B_q is the relative point Jacobian's transpose
            let dj = c.bq.columns(3 * k, 3).transpose();
            let r_hat = dj.map(|x| C64::new(x, 0.0)) * &q_hat;
            let g = carrier(g_hat[3 * k]);
            g_carrier.rows_mut(3 * k, 3).copy_from(&g);
            pts.push((carrier(r_hat[0]), g));
        }
        let bm = d.b_matrix();
        let u = bm
            .clone()
            .pseudo_inverse(1e-12)
            .map_err(|e| ControlError::NotLinearizable(e.to_string()))?
            * &g_carrier;
        let norm = u.norm();
        actuator_forces_n.push((d.name.clone(), u.iter().copied().collect(), norm));
        dampers.push((d.name.clone(), pts));
    }
    let ci = spec.carrier.index();
    let carrier_tilt_rad = q_hat[6 * ci + 3].norm().hypot(q_hat[6 * ci + 4].norm()) / 2f64.sqrt();
    Ok(BiasResponse {
        omega_rad_s: omega,
        q_hat: q_hat.iter().copied().collect(),
        dampers,
        actuator_forces_n,
        carrier_tilt_rad,
    })
}

/// Describing function of a mid-tread quantizer of step `q` for a sinusoid of amplitude `a`:
/// the gain of its fundamental, `N(a) = (4q/(πa)) Σᵢ √(1 − ((2i−1) q/(2a))²)` over the levels
/// `(2i−1) q/2 < a`; 0 below `q/2`, at most 1.27 (near `a = 0.71 q`), 1 for `a ≫ q`.
pub fn quantizer_gain(a: f64, q: f64) -> f64 {
    if a <= 0.5 * q || q <= 0.0 {
        return if q <= 0.0 { 1.0 } else { 0.0 };
    }
    let n = (a / q + 0.5).floor() as usize;
    let mut sum = 0.0;
    for i in 1..=n {
        let r = (2 * i - 1) as f64 * q / (2.0 * a);
        if r < 1.0 {
            sum += (1.0 - r * r).sqrt();
        }
    }
    4.0 * q / (std::f64::consts::PI * a) * sum
}

/// What a command resolution does to a damper where the plant without it is unstable
/// (describing-function estimate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantizationLimit {
    /// Least multiplier of `c_nr` that keeps the loop stable (the gain floor).
    pub gain_floor: f64,
    /// Actuator command amplitude of the limit cycle, N (the amplitude on the rising branch of
    /// [`quantizer_gain`] where it equals the gain floor; `None` when the loop is stable without
    /// the damper, so that the motion decays into the dead zone).
    pub command_amplitude_n: Option<f64>,
}
