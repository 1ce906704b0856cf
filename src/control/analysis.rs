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
//! * **attitude**: `τ_x = −k_p' s φy_a − k_r φx_a − k_d φ̇x_a`,
//!   `τ_y = k_p' s φx_a − k_r φy_a − k_d φ̇y_a` on the carrier `a` (`s` the spin sense, `k_p'` the
//!   precession gain at the speed, [`super::attitude::AttitudeSpec::precession_gain`]),
//!   `Q_rot,a = τ`.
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
use crate::numerics::expm::{expm, ExpScalar};
use faer::linalg::matmul::matmul;
use faer::{Accum, Par};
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

/// The speed-independent parts of every controller of a spec, checked and prepared once: the
/// attitude command's direction, the dampers' actuator points (on the spin axis), and per
/// damper the QP's output maps `L₁` of continuous and discrete time and `L₂` (which must
/// commute with rotations about the spin axis). [`ControllerMaps::at`] assembles the
/// controllers' linear maps at any speed from them.
#[derive(Clone, Debug)]
pub(crate) struct ControllerMaps {
    /// Per damper: `(L₁ continuous, L₁ discrete before the hold compensation's turn, L₂)`.
    qp: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)>,
}

/// The attitude law's target map `τ = F x` about steady spin, carrier `c` of a plant of `nd`
/// coordinates: signed precession gain `kp_s = β k_p s`, restoring gain `kr`, rate gain `kd`
/// (see [`super::attitude`]).
pub(crate) fn attitude_target(c: usize, nd: usize, kp_s: f64, kr: f64, kd: f64) -> DMatrix<f64> {
    let mut f = DMatrix::zeros(3, 2 * nd);
    f[(0, 6 * c + 3)] = -kr;
    f[(0, 6 * c + 4)] = -kp_s;
    f[(0, nd + 6 * c + 3)] = -kd;
    f[(1, 6 * c + 3)] = kp_s;
    f[(1, 6 * c + 4)] = -kr;
    f[(1, nd + 6 * c + 4)] = -kd;
    f
}

impl ControllerMaps {
    /// The maps of `spec`, or why its loop cannot be linearized about steady spin.
    pub(crate) fn new(spec: &ControlSpec) -> Result<Self, ControlError> {
        if let Some(a) = &spec.attitude {
            if (a.direction - Vector3::z()).norm() > 1e-12 {
                return Err(ControlError::NotLinearizable(
                    "the attitude command must be the spin axis +Z of the reference state".into(),
                ));
            }
        }
        let mut qp = Vec::with_capacity(spec.dampers.len());
        for d in &spec.dampers {
            let (pts, _) = d.point_pairs();
            let off_axis = |p: &Vector3<f64>| p.x.abs() > 1e-12 || p.y.abs() > 1e-12;
            if pts.iter().any(|(p, q)| off_axis(p) || off_axis(q)) {
                return Err(ControlError::NotLinearizable(format!(
                    "damper `{}`: actuator points off the spin axis make the linearized loop \
                     time-periodic",
                    d.name
                )));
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
            let (l1d, l2d) = qp_maps(d, d.rho + d.sigma, d.sigma);
            for m in [&l1c, &l1d, &l2d] {
                check_axisym(&d.name, m, pts.len())?;
            }
            qp.push((l1c, l1d, l2d));
        }
        Ok(Self { qp })
    }

    /// The linear map of every controller of `spec` (the spec these maps were made of) about
    /// steady spin of `sys` at `omega` (rad/s), with `c_nr` of every damper multiplied by
    /// `c_scale`: attitude first, then the dampers in order.
    pub(crate) fn at(
        &self,
        sys: &System,
        spec: &ControlSpec,
        omega: f64,
        c_scale: f64,
    ) -> Vec<LinearController> {
        let nd = sys.n_dof();
        let mut out = Vec::with_capacity(1 + spec.dampers.len());
        if let Some(a) = &spec.attitude {
            let c = a.carrier.index();
            let s = if omega < 0.0 { -1.0 } else { 1.0 };
            let f = attitude_target(c, nd, a.precession_gain(omega) * s, a.kr_n_m, a.kd_n_m_s);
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
        for (di, (d, (l1c, l1d, l2d))) in spec.dampers.iter().zip(&self.qp).enumerate() {
            let (pts, _) = d.point_pairs();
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
            let l1_disc = if d.compensate_hold {
                // the target is turned by R3(Ω T (d + ½)) before the solve
                let turn = omega * (d.delay_samples as f64 + 0.5) / d.rate_hz;
                l1d * blockdiag_rot(np, turn)
            } else {
                l1d.clone()
            };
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
                l1_cont: l1c.clone(),
                l1_disc,
                l2_disc: l2d.clone(),
                s,
                bq,
                period_s: 1.0 / d.rate_hz,
                delay_samples: d.delay_samples,
                lag_alpha: d.lag_alpha(),
            });
        }
        out
    }
}

/// The linear maps of every controller of `spec` about steady spin at `omega` (rad/s), with
/// `c_nr` of every damper multiplied by `c_scale` (a [`ClosedLoop`](super::ClosedLoop) prepares
/// the speed-independent parts once and assembles these at each speed).
pub fn linear_controllers(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
) -> Result<Vec<LinearController>, ControlError> {
    Ok(ControllerMaps::new(spec)?.at(sys, spec, omega, c_scale))
}

/// The continuous-time closed-loop matrices (ideal controllers) at `omega`.
pub fn closed_loop_model(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
    c_scale: f64,
) -> Result<LinearModel, ControlError> {
    let mut lm = LinearModel::new(sys, omega)?;
    close_continuous(&mut lm, &linear_controllers(sys, spec, omega, c_scale)?);
    Ok(lm)
}

/// Closes the continuous loop of `ctrls` around `lm`: the feedback `Q = B_q L₁ F x` (ideal
/// controllers) enters as `C_cl = C − ∂Q/∂q̇`, `K_c,cl = K_c − ∂Q/∂q`.
pub(crate) fn close_continuous(lm: &mut LinearModel, ctrls: &[LinearController]) {
    let nd = lm.m.nrows();
    for c in ctrls {
        let k = &c.bq * &c.l1_cont * &c.f; // Q = k x
        lm.kc -= k.view((0, 0), (nd, nd));
        lm.c -= k.view((0, nd), (nd, nd));
    }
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

/// The sampled loop's plant prepared once for any speed: its state matrix's parts at unit
/// speed (`K`, `C` fixed, `G`, `K_c` proportional to the speed), and the controllers' maps.
///
/// The monodromy matrix is taken in the coordinates that diagonalize the quarter turn about
/// the spin axis where the loop commutes with it (an axisymmetric plant and actuator layout,
/// which the linearization requires, and isotropic supports): lateral pairs `(x, y)` of
/// displacements, velocities, forces and torques become one co-rotating complex coordinate
/// `(x − i y)/√2`, axial and torsional coordinates stay real. The loop's generator and resets
/// are then block diagonal, a complex block for the lateral motion (its conjugate holds the
/// other half of the eigenvalues) and a real one for the axial and torsional motion, each of
/// about half the order: one matrix exponential and one eigen-solve of each block replace
/// those of the whole augmented state. Where the blocks do not decouple (an anisotropic
/// support), the whole real monodromy is solved.
#[derive(Debug)]
pub(crate) struct SampledModel {
    maps: ControllerMaps,
    /// The axial blocks solved so far, with their eigenvalues: the axial and torsional motion
    /// of an axisymmetric loop does not depend on the speed, so a Campbell diagram or a design
    /// evaluation solves it once per delay and gain (reused only where the block is equal
    /// entry for entry).
    axial: AxialCache,
    /// `M⁻¹K`, `M⁻¹K_c`, `M⁻¹C`, `M⁻¹G` at +1 rad/s.
    minv_k: DMatrix<f64>,
    minv_kc: DMatrix<f64>,
    minv_c: DMatrix<f64>,
    minv_g: DMatrix<f64>,
    /// `M⁻¹` (diagonal).
    minv: DVector<f64>,
    /// Whether the loop commutes with the quarter turn about the spin axis at every speed and
    /// damper gain, so that its monodromy splits into the quarter-turn blocks.
    quarter_turn: bool,
    /// The exponentials of the blocks' generators solved so far, where a table is shared by
    /// loops that differ only where the generator does not see (the damper gains enter the
    /// resets only); `None`: each solved afresh (a loop on its own sees each generator once,
    /// one per speed).
    exponentials: Option<std::sync::Arc<Exponentials>>,
}

/// Matrix exponentials `exp(G T₀)` of the blocks of sampled loops, by the exact entries of
/// `G T₀`: the generator holds the plant at the speed and the held outputs, not the damper
/// gains, so the loops of a design's candidates at one control rate share every exponential.
#[derive(Debug, Default)]
pub(crate) struct Exponentials {
    real: ExpTable<f64>,
    complex: ExpTable<C64>,
}

/// Exponentials of one scalar type, by the bits of the exponent's entries.
type ExpTable<T> = std::sync::Mutex<std::collections::HashMap<Vec<u64>, faer::Mat<T>>>;

/// A scalar whose exponentials [`Exponentials`] keeps.
pub(crate) trait Recalled: ExpScalar {
    fn table(e: &Exponentials) -> &ExpTable<Self>;
    fn bits(self, out: &mut Vec<u64>);
}

impl Recalled for f64 {
    fn table(e: &Exponentials) -> &ExpTable<f64> {
        &e.real
    }
    fn bits(self, out: &mut Vec<u64>) {
        out.push(self.to_bits());
    }
}

impl Recalled for C64 {
    fn table(e: &Exponentials) -> &ExpTable<C64> {
        &e.complex
    }
    fn bits(self, out: &mut Vec<u64>) {
        out.extend([self.re.to_bits(), self.im.to_bits()]);
    }
}

impl Exponentials {
    /// `exp(x)`, recalled or solved (`None` for a non-finite `x`).
    fn exp<T: Recalled>(&self, x: &faer::Mat<T>) -> Option<faer::Mat<T>> {
        let mut key = Vec::with_capacity(2 * x.nrows() * x.ncols() + 1);
        key.push(x.nrows() as u64);
        for j in 0..x.ncols() {
            for i in 0..x.nrows() {
                x[(i, j)].bits(&mut key);
            }
        }
        let table = T::table(self);
        if let Some(e) = table.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return Some(e.clone());
        }
        let e = expm(x.as_ref())?;
        let mut t = table.lock().unwrap_or_else(|e| e.into_inner());
        if t.len() >= 20_000 {
            t.clear();
        }
        t.insert(key, e.clone());
        Some(e)
    }
}

/// Axial blocks and their monodromy's eigenvalues.
#[derive(Debug, Default)]
pub(crate) struct AxialCache(std::sync::Mutex<Vec<AxialEntry>>);

/// A solved axial block, its timing (base period's bits, hyperperiod, the controllers' sample
/// ticks) and eigenvalues.
type AxialEntry = (MonodromyBlock<f64>, (u64, u64, Vec<u64>), Vec<C64>);

impl AxialCache {
    /// The eigenvalues of the axial block `b` of `a`'s monodromy, solved or recalled.
    fn eigenvalues(&self, a: &Augmented, b: MonodromyBlock<f64>) -> Result<Vec<C64>, ControlError> {
        let timing = (a.t0.to_bits(), a.hyper, a.ticks.clone());
        {
            let cache = self.0.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, _, eig)) = cache.iter().find(|(m, t, _)| *t == timing && m.same(&b)) {
                return Ok(eig.clone());
            }
        }
        let eig = small_eigenvalues(&b.balanced_monodromy(a)?.0).ok_or_else(not_converged)?;
        let mut cache = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if cache.len() >= 16 {
            cache.remove(0);
        }
        cache.push((b, timing, eig.clone()));
        Ok(eig)
    }
}

fn not_converged() -> ControlError {
    ControlError::NotLinearizable("eigenvalues did not converge".into())
}

/// The quarter turn's coordinates of an augmented state: lateral pairs `(x, y)`, and axial
/// coordinates.
type QuarterTurn = (Vec<(usize, usize)>, Vec<usize>);

/// The loop's augmented state over one base period: generator, the resets of each
/// controller at its samples, and the index pairs of the quarter-turn coordinates.
pub(crate) struct Augmented {
    gen: DMatrix<f64>,
    resets: Vec<DMatrix<f64>>,
    ticks: Vec<u64>,
    hyper: u64,
    t0: f64,
    /// Lateral pairs `(x, y)` and axial coordinates, when every coordinate is one of them.
    split: Option<QuarterTurn>,
    /// Whether the loop is known to commute with the quarter turn ([`SampledModel`]).
    quarter_turn: bool,
    /// The rows each controller's reset rewrites (its held output and delay line).
    reset_rows: Vec<std::ops::Range<usize>>,
    /// The rows of each controller's held output `g_c` (the first of its reset rows).
    held_rows: Vec<std::ops::Range<usize>>,
    /// Where the exponentials of its blocks are recalled from, if anywhere.
    exponentials: Option<std::sync::Arc<Exponentials>>,
}

impl SampledModel {
    /// The sampled loop of `spec` around `sys`.
    pub(crate) fn new(sys: &System, spec: &ControlSpec) -> Result<Self, ControlError> {
        let maps = ControllerMaps::new(spec)?;
        let lm = LinearModel::new(sys, 1.0)?;
        let minv = lm.m.diagonal().map(|v| 1.0 / v);
        let scale = |a: &DMatrix<f64>| {
            let mut a = a.clone();
            for (i, mut r) in a.row_iter_mut().enumerate() {
                r *= minv[i];
            }
            a
        };
        let mut model = Self {
            maps,
            axial: AxialCache::default(),
            minv_k: scale(&lm.k),
            minv_kc: scale(&lm.kc),
            minv_c: scale(&lm.c),
            minv_g: scale(&lm.g),
            minv,
            quarter_turn: false,
            exponentials: None,
        };
        // The generator and the resets are affine in the speed on each piece where the
        // attitude law's gains are (each sense of the spin, and below and above the
        // precession gain's ramp) and in the damper gain, and the hold compensation's turn
        // commutes with every turn about the axis: commuting at two speeds of each piece and
        // two gains, they commute at all.
        let ramp = spec.attitude.as_ref().map_or(0.0, |a| a.blend_rad_s);
        let mut pieces = vec![(0.0, 1.0), (-1.0, -2.0)];
        if ramp > 0.0 {
            pieces = vec![(0.0, ramp), (ramp, 2.0 * ramp), (-0.5 * ramp, -ramp)];
            pieces.push((-ramp, -2.0 * ramp));
        }
        model.quarter_turn = !spec.controller_ids().is_empty()
            && pieces.iter().all(|&(w0, w1)| {
                [(w0, 1.0), (w1, 1.0), (w0, 0.5), (w1, 0.5)]
                    .iter()
                    .all(|&(w, k)| {
                        model
                            .augmented(sys, spec, w, k, &[])
                            .is_ok_and(|a| a.commutes())
                    })
            });
        Ok(model)
    }

    /// The controllers' maps.
    pub(crate) fn maps(&self) -> &ControllerMaps {
        &self.maps
    }

    /// The axial blocks solved so far.
    pub(crate) fn axial_cache(&self) -> &AxialCache {
        &self.axial
    }

    /// Recall the exponentials of the generators from (and add them to) `shared`, a table
    /// other loops use too.
    pub(crate) fn share_exponentials(&mut self, shared: std::sync::Arc<Exponentials>) {
        self.exponentials = Some(shared);
    }

    /// The loop's augmented state at `omega`, every damper's `c_nr` multiplied by `c_scale`,
    /// `extra_delay[c]` samples of delay added to controller `c`.
    pub(crate) fn augmented(
        &self,
        sys: &System,
        spec: &ControlSpec,
        omega: f64,
        c_scale: f64,
        extra_delay: &[usize],
    ) -> Result<Augmented, ControlError> {
        let nd = sys.n_dof();
        let nx = 2 * nd;
        let mut ctrls = self.maps.at(sys, spec, omega, c_scale);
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
        gen.view_mut((0, nd), (nd, nd)).fill_with_identity();
        for j in 0..nd {
            for i in 0..nd {
                gen[(nd + i, j)] = -(self.minv_k[(i, j)] + omega * self.minv_kc[(i, j)]);
                gen[(nd + i, nd + j)] = -(self.minv_c[(i, j)] + omega * self.minv_g[(i, j)]);
            }
        }
        for (c, &o) in ctrls.iter().zip(&off) {
            let no = c.f.nrows();
            for j in 0..no {
                for i in 0..nd {
                    gen[(nd + i, o + j)] = self.minv[i] * c.bq[(i, j)];
                }
            }
            for blk in 0..=c.delay_samples {
                gen.view_mut((o + blk * no, o + blk * no), (no, no))
                    .copy_from(&c.s);
            }
        }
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
        // the quarter-turn coordinates: (X, Y) and (φx, φy) of each body, of displacements and
        // velocities; (x, y) of each 3-vector of the controllers' outputs
        let split = (nd % 6 == 0 && ctrls.iter().all(|c| c.f.nrows() % 3 == 0)).then(|| {
            let (mut lat, mut ax) = (Vec::new(), Vec::new());
            for base in [0, nd] {
                for b in 0..nd / 6 {
                    let o = base + 6 * b;
                    lat.extend([(o, o + 1), (o + 3, o + 4)]);
                    ax.extend([o + 2, o + 5]);
                }
            }
            for o in (nx..n).step_by(3) {
                lat.push((o, o + 1));
                ax.push(o + 2);
            }
            (lat, ax)
        });
        Ok(Augmented {
            gen,
            resets,
            ticks,
            hyper,
            t0,
            split,
            quarter_turn: self.quarter_turn,
            exponentials: self.exponentials.clone(),
            reset_rows: ctrls
                .iter()
                .zip(&off)
                .map(|(c, &o)| o..o + c.f.nrows() * (1 + c.delay_samples))
                .collect(),
            held_rows: ctrls
                .iter()
                .zip(&off)
                .map(|(c, &o)| o..o + c.f.nrows())
                .collect(),
        })
    }
}

impl Augmented {
    /// The monodromy matrix of the sampled loop over its hyperperiod (the whole real augmented
    /// state), and the hyperperiod, s.
    pub(crate) fn monodromy(&self) -> Result<(DMatrix<f64>, f64), ControlError> {
        let a = self;
        let phi = a.whole().monodromy(a)?;
        Ok((
            DMatrix::from_fn(phi.nrows(), phi.ncols(), |i, j| phi[(i, j)]),
            a.hyper as f64 * a.t0,
        ))
    }

    /// Non-rigid eigenvalues of the sampled loop (sorted by decay rate, least stable first),
    /// axial blocks recalled from `cache` where they were solved before.
    pub(crate) fn modes(&self, cache: &AxialCache) -> Result<Vec<DiscreteMode>, ControlError> {
        let a = self;
        let th = a.hyper as f64 * a.t0;
        let eig = match a.blocks() {
            Some((lateral, axial)) => {
                let lat = small_eigenvalues(&lateral.balanced_monodromy(a)?.0)
                    .ok_or_else(not_converged)?;
                let ax = cache.eigenvalues(a, axial)?;
                let mut all = Vec::with_capacity(2 * lat.len() + ax.len());
                all.extend(lat.iter().copied());
                all.extend(lat.iter().map(|m| m.conj()));
                all.extend(ax);
                all
            }
            None => {
                small_eigenvalues(&a.whole().balanced_monodromy(a)?.0).ok_or_else(not_converged)?
            }
        };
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
}

/// The non-deadbeat eigenvalues of a monodromy matrix (`faer`'s Hessenberg reduction and
/// shifted QR). A column of exact zeros is a state the first sample's resets overwrite without
/// reading it (a held output that is computed afresh): `Φ` is then block triangular with a zero
/// diagonal block there, whose eigenvalues are exact zeros (deadbeat states, of no decay
/// rate). They are left out, and the eigen-solve takes the rest only.
fn small_eigenvalues<T>(m: &faer::Mat<T>) -> Option<Vec<C64>>
where
    T: ExpScalar + faer::traits::ComplexField<Real = f64>,
{
    let zero = T::from(0.0);
    let keep: Vec<usize> = (0..m.ncols())
        .filter(|&j| (0..m.nrows()).any(|i| m[(i, j)] != zero))
        .collect();
    if keep.len() == m.ncols() {
        return m.eigenvalues().ok();
    }
    let sub = faer::Mat::from_fn(keep.len(), keep.len(), |i, j| m[(keep[i], keep[j])]);
    sub.eigenvalues().ok()
}

/// Whether `m` commutes with the quarter turn of the pairs `lat` (fixing `ax`), to rounding.
fn commutes(m: &DMatrix<f64>, lat: &[(usize, usize)], ax: &[usize]) -> bool {
    let tol = 1e-12 * m.amax().max(1e-300);
    lat.iter().all(|&(a, b)| {
        lat.iter().all(|&(c, d)| {
            (m[(a, c)] - m[(b, d)]).abs() <= tol && (m[(a, d)] + m[(b, c)]).abs() <= tol
        }) && ax.iter().all(|&k| {
            m[(a, k)].abs() <= tol
                && m[(b, k)].abs() <= tol
                && m[(k, a)].abs() <= tol
                && m[(k, b)].abs() <= tol
        })
    })
}

/// The rows a controller's reset rewrites, and their new values in terms of the whole state.
#[derive(Debug)]
struct RowReset<T: ExpScalar> {
    rows: Vec<usize>,
    map: faer::Mat<T>,
}

/// One block of the monodromy (the whole state, or the lateral or the axial coordinates): its
/// generator and each controller's reset.
#[derive(Debug)]
pub(crate) struct MonodromyBlock<T: ExpScalar> {
    gen: faer::Mat<T>,
    resets: Vec<RowReset<T>>,
}

/// An entry function `(i, j) ↦ m_ij` of a matrix.
type Entries<'a, T> = Box<dyn Fn(usize, usize) -> T + 'a>;

impl<T: Recalled> MonodromyBlock<T> {
    /// The block of the generator `g(i, j)` and the resets `r[c](i, j)`, of order `n`, each
    /// reset rewriting the rows given with it (the identity elsewhere).
    fn new(
        n: usize,
        g: impl Fn(usize, usize) -> T,
        resets: Vec<(Vec<usize>, Entries<'_, T>)>,
    ) -> Self {
        let resets = resets
            .into_iter()
            .map(|(rows, r)| {
                let map = faer::Mat::from_fn(rows.len(), n, |k, j| r(rows[k], j));
                RowReset { rows, map }
            })
            .collect();
        Self {
            gen: faer::Mat::from_fn(n, n, g),
            resets,
        }
    }

    /// Whether `self` and `other` are the same block, entry for entry.
    fn same(&self, other: &Self) -> bool {
        let eq = |a: &faer::Mat<T>, b: &faer::Mat<T>| {
            a.nrows() == b.nrows()
                && a.ncols() == b.ncols()
                && (0..a.ncols()).all(|j| (0..a.nrows()).all(|i| a[(i, j)] == b[(i, j)]))
        };
        eq(&self.gen, &other.gen)
            && self.resets.len() == other.resets.len()
            && self
                .resets
                .iter()
                .zip(&other.resets)
                .all(|(x, y)| x.rows == y.rows && eq(&x.map, &y.map))
    }

    /// `Φ = Π (E R)` over the hyperperiod, the resets of the controllers due at each base
    /// period before its step, `E = exp(G T₀)`.
    fn monodromy(&self, a: &Augmented) -> Result<faer::Mat<T>, ControlError> {
        let (phi, d) = self.balanced_monodromy(a)?;
        Ok(faer::Mat::from_fn(phi.nrows(), phi.ncols(), |i, j| {
            T::from(d[i] / d[j]) * phi[(i, j)]
        }))
    }

    /// The monodromy in balanced coordinates, `D⁻¹ Φ D` (the same eigenvalues), and `D`: the
    /// generator is first balanced by powers of two (Parlett and Reinsch's iteration, as
    /// LAPACK's `gebal` without permutations), which equalizes the rows and columns of the
    /// stiffness and the velocity coordinates; its norm, and so the exponential's squarings,
    /// and the eigenvalues' rounding error shrink with it.
    fn balanced_monodromy(&self, a: &Augmented) -> Result<(faer::Mat<T>, Vec<f64>), ControlError> {
        let n = self.gen.nrows();
        let mut g = self.gen.clone();
        let mut d = vec![1.0f64; n];
        for _ in 0..32 {
            let mut converged = true;
            for i in 0..n {
                let c: f64 = (0..n).filter(|&j| j != i).map(|j| g[(j, i)].abs1()).sum();
                let r: f64 = (0..n).filter(|&j| j != i).map(|j| g[(i, j)].abs1()).sum();
                if c == 0.0 || r == 0.0 || !(c + r).is_finite() {
                    continue;
                }
                let (mut cs, mut rs, mut f) = (c, r, 1.0f64);
                while cs < 0.5 * rs {
                    cs *= 2.0;
                    rs *= 0.5;
                    f *= 2.0;
                }
                while cs >= 2.0 * rs {
                    cs *= 0.5;
                    rs *= 2.0;
                    f *= 0.5;
                }
                if cs + rs < 0.95 * (c + r) {
                    converged = false;
                    d[i] *= f;
                    for j in 0..n {
                        g[(j, i)] *= T::from(f);
                        g[(i, j)] *= T::from(1.0 / f);
                    }
                }
            }
            if converged {
                break;
            }
        }
        let t0 = T::from(a.t0);
        let scaled = faer::Mat::from_fn(n, n, |i, j| t0 * g[(i, j)]);
        let e = match &a.exponentials {
            Some(table) => table.exp(&scaled),
            None => expm(scaled.as_ref()),
        }
        .ok_or_else(|| {
            ControlError::NotLinearizable(
                "the sampled loop's generator has a non-finite entry".into(),
            )
        })?;
        let resets: Vec<(&[usize], faer::Mat<T>)> = self
            .resets
            .iter()
            .map(|r| {
                let m = faer::Mat::from_fn(r.rows.len(), n, |k, j| {
                    T::from(d[j] / d[r.rows[k]]) * r.map[(k, j)]
                });
                (&r.rows[..], m)
            })
            .collect();
        let one = T::from(1.0);
        let mut phi = faer::Mat::<T>::identity(n, n);
        let mut next = faer::Mat::<T>::zeros(n, n);
        let mut rows_new = faer::Mat::<T>::zeros(n, n);
        for j in 0..a.hyper {
            for (ci, &nt) in a.ticks.iter().enumerate() {
                if j % nt == 0 {
                    let (rows, map) = &resets[ci];
                    let mut new = rows_new.as_mut().subrows_mut(0, rows.len());
                    matmul(
                        &mut new,
                        Accum::Replace,
                        map.as_ref(),
                        phi.as_ref(),
                        one,
                        Par::Seq,
                    );
                    for (k, &row) in rows.iter().enumerate() {
                        for c in 0..n {
                            phi[(row, c)] = new[(k, c)];
                        }
                    }
                }
            }
            matmul(
                next.as_mut(),
                Accum::Replace,
                e.as_ref(),
                phi.as_ref(),
                one,
                Par::Seq,
            );
            std::mem::swap(&mut phi, &mut next);
        }
        Ok((phi, d))
    }
}

impl Augmented {
    /// Whether the generator and the resets commute with the quarter turn, to rounding.
    fn commutes(&self) -> bool {
        self.split.as_ref().is_some_and(|(lat, ax)| {
            std::iter::once(&self.gen)
                .chain(&self.resets)
                .all(|m| commutes(m, lat, ax))
        })
    }

    /// The whole real augmented state as one block.
    fn whole(&self) -> MonodromyBlock<f64> {
        let n = self.gen.nrows();
        MonodromyBlock::new(
            n,
            |i, j| self.gen[(i, j)],
            self.resets
                .iter()
                .zip(&self.reset_rows)
                .map(|(r, rows)| {
                    (
                        rows.clone().collect(),
                        Box::new(move |i, j| r[(i, j)]) as Entries<'_, f64>,
                    )
                })
                .collect(),
        )
    }

    /// The lateral block in the co-rotating coordinates `(e_x − i e_y)/√2` (complex) and the
    /// axial block (real) of the generator and the resets, where they commute with the quarter
    /// turn.
    fn blocks(&self) -> Option<(MonodromyBlock<C64>, MonodromyBlock<f64>)> {
        if !self.quarter_turn {
            return None;
        }
        let (lat, ax) = self.split.as_ref()?;
        let lateral = move |m: &DMatrix<f64>, p: usize, q: usize| {
            let ((a, b), (c, d)) = (lat[p], lat[q]);
            C64::new(m[(a, c)] + m[(b, d)], m[(b, c)] - m[(a, d)]) * 0.5
        };
        Some((
            MonodromyBlock::new(
                lat.len(),
                |p, q| lateral(&self.gen, p, q),
                self.resets
                    .iter()
                    .zip(&self.reset_rows)
                    .map(|(r, rows)| {
                        (
                            (0..lat.len())
                                .filter(|&p| rows.contains(&lat[p].0))
                                .collect(),
                            Box::new(move |p, q| lateral(r, p, q)) as Entries<'_, C64>,
                        )
                    })
                    .collect(),
            ),
            MonodromyBlock::new(
                ax.len(),
                |i, j| self.gen[(ax[i], ax[j])],
                self.resets
                    .iter()
                    .zip(&self.reset_rows)
                    .map(|(r, rows)| {
                        (
                            (0..ax.len()).filter(|&i| rows.contains(&ax[i])).collect(),
                            Box::new(move |i: usize, j: usize| r[(ax[i], ax[j])])
                                as Entries<'_, f64>,
                        )
                    })
                    .collect(),
            ),
        ))
    }
}

/// A sampled loop whose controllers all sample at one rate, over one sample period `T`, for
/// its transfer functions (`super::sensitivity`): the augmented state just before a sample
/// `ζ⁻`, the propagator `E = exp(G T)` of the generator, the resets of every controller in one
/// matrix `R` (they rewrite disjoint rows and read only the plant and their own rows, so their
/// order does not matter), and the rows of each controller's held output. The loop is
/// `ζ⁻_{k+1} = E R ζ⁻_k`.
pub(crate) struct OneRate {
    /// Sample period `T`, s.
    pub(crate) period_s: f64,
    /// `E = exp(G T)`.
    pub(crate) propagator: DMatrix<f64>,
    /// All the resets of a sample, `R`.
    pub(crate) reset: DMatrix<f64>,
    /// Per controller (in the order of [`ControllerMaps::at`]), the rows of its held output.
    pub(crate) held_rows: Vec<std::ops::Range<usize>>,
}

impl Augmented {
    /// The loop over one sample period where every controller samples at the base rate
    /// (`None` where the rates differ: the loop is then periodic over the hyperperiod only).
    pub(crate) fn one_rate(&self) -> Result<Option<OneRate>, ControlError> {
        if self.ticks.iter().any(|&t| t != 1) {
            return Ok(None);
        }
        let n = self.gen.nrows();
        let scaled = faer::Mat::from_fn(n, n, |i, j| self.gen[(i, j)] * self.t0);
        let e = match &self.exponentials {
            Some(table) => table.exp(&scaled),
            None => expm(scaled.as_ref()),
        }
        .ok_or_else(|| {
            ControlError::NotLinearizable(
                "the sampled loop's generator has a non-finite entry".into(),
            )
        })?;
        let mut reset = DMatrix::identity(n, n);
        for (r, rows) in self.resets.iter().zip(&self.reset_rows) {
            for i in rows.clone() {
                reset.row_mut(i).copy_from(&r.row(i));
            }
        }
        Ok(Some(OneRate {
            period_s: self.t0,
            propagator: DMatrix::from_fn(n, n, |i, j| e[(i, j)]),
            reset,
            held_rows: self.held_rows.clone(),
        }))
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
    SampledModel::new(sys, spec)?
        .augmented(sys, spec, omega, c_scale, extra_delay)?
        .monodromy()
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
    SampledModel::new(sys, spec)?
        .augmented(sys, spec, omega, c_scale, extra_delay)?
        .modes(&AxialCache::default())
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
            // an attitude bias reads as a tilt of −b_att
            let tilt = b.attitude_rad - ez * b.attitude_rad.z;
            let tau = -ez.cross(&b.attitude_rad) * (a.precession_gain(omega) * s) + tilt * a.kr_n_m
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
