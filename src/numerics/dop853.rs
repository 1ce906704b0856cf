//! DOP853 for the hold segments of the closed loop: Hairer's Dormand–Prince 8(5,3) pair
//! (the coefficients and step-size control of `ode_solvers::Dop853`, which
//! [`crate::numerics::integrate`] uses), written for many short integrations in a row.
//!
//! What differs from calling `ode_solvers::Dop853` once per segment:
//!
//! * no allocation per stage (the stages live in one buffer of `12 n` numbers);
//! * a tolerance per component: the local error of component `i` is measured against
//!   `atol_i + rtol · max(|y_i|, |y_new,i|)`;
//! * the step size proposed by the controller at the end of a segment is returned for the next
//!   one (the first step of a segment need not be the last full step of the previous one);
//! * the segment's last step skips the FSAL evaluation at its end (the held commands change
//!   there, so the next segment evaluates the right-hand side afresh anyway);
//! * stage 12 is evaluated at `t + h` (Hairer's `c₁₂ = 1`; the right-hand sides of the plant do
//!   not depend on `t`, so this changes nothing for them).
//!
//! Step control as in Hairer's code with `β = 0`: `err = ‖e‖` (the 5th- and 3rd-order estimates
//! blended as in DOP853), `h_new = h / clamp(err^{1/8} / 0.9, 1/6, 1/0.333)`, step accepted
//! when `err ≤ 1`, never larger than the segment.

use crate::numerics::integrate::IntegrateError;

#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const A: [[f64; 11]; 11] = [
    [5.26001519587677318785587544488E-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.97250569845378994544595329183E-2, 5.91751709536136983633785987549E-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.95875854768068491816892993775E-2, 0.0, 8.87627564304205475450678981324E-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.41365134159266685502369798665E-1, 0.0, -8.84549479328286085344864962717E-1, 9.24834003261792003115737966543E-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7037037037037037037037037037E-2, 0.0, 0.0, 1.70828608729473871279604482173E-1, 1.25467687566822425016691814123E-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7109375E-2, 0.0, 0.0, 1.70252211019544039314978060272E-1, 6.02165389804559606850219397283E-2, -1.7578125E-2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.70920001185047927108779319836E-2, 0.0, 0.0, 1.70383925712239993810214054705E-1, 1.07262030446373284651809199168E-1, -1.53194377486244017527936158236E-2, 8.27378916381402288758473766002E-3, 0.0, 0.0, 0.0, 0.0],
    [6.24110958716075717114429577812E-1, 0.0, 0.0, -3.36089262944694129406857109825E0, -8.68219346841726006818189891453E-1, 2.75920996994467083049415600797E1, 2.01540675504778934086186788979E1, -4.34898841810699588477366255144E1, 0.0, 0.0, 0.0],
    [4.77662536438264365890433908527E-1, 0.0, 0.0, -2.48811461997166764192642586468E0, -5.90290826836842996371446475743E-1, 2.12300514481811942347288949897E1, 1.52792336328824235832596922938E1, -3.32882109689848629194453265587E1, -2.03312017085086261358222928593E-2, 0.0, 0.0],
    [-9.3714243008598732571704021658E-1, 0.0, 0.0, 5.18637242884406370830023853209E0, 1.09143734899672957818500254654E0, -8.14978701074692612513997267357E0, -1.85200656599969598641566180701E1, 2.27394870993505042818970056734E1, 2.49360555267965238987089396762E0, -3.0467644718982195003823669022E0, 0.0],
    [2.27331014751653820792359768449E0, 0.0, 0.0, -1.05344954667372501984066689879E1, -2.00087205822486249909675718444E0, -1.79589318631187989172765950534E1, 2.79488845294199600508499808837E1, -2.85899827713502369474065508674E0, -8.87285693353062954433549289258E0, 1.23605671757943030647266201528E1, 6.43392746015763530355970484046E-1],
];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const B: [f64; 12] = [5.42937341165687622380535766363E-2, 0.0, 0.0, 0.0, 0.0, 4.45031289275240888144113950566E0, 1.89151789931450038304281599044E0, -5.8012039600105847814672114227E0, 3.1116436695781989440891606237E-1, -1.52160949662516078556178806805E-1, 2.01365400804030348374776537501E-1, 4.47106157277725905176885569043E-2];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const BHH: [f64; 3] = [0.244094488188976377952755905512E+00, 0.733846688281611857341361741547E+00, 0.220588235294117647058823529412E-01];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const C: [f64; 12] = [0.0, 0.526001519587677318785587544488E-01, 0.789002279381515978178381316732E-01, 0.118350341907227396726757197510E+00, 0.281649658092772603273242802490E+00, 0.333333333333333333333333333333E+00, 0.25E+00, 0.307692307692307692307692307692E+00, 0.651282051282051282051282051282E+00, 0.6E+00, 0.857142857142857142857142857142E+00, 1.0];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const E: [f64; 12] = [0.1312004499419488073250102996E-01, 0.0, 0.0, 0.0, 0.0, -0.1225156446376204440720569753E+01, -0.4957589496572501915214079952E+00, 0.1664377182454986536961530415E+01, -0.3503288487499736816886487290E+00, 0.3341791187130174790297318841E+00, 0.8192320648511571246570742613E-01, -0.2235530786388629525884427845E-01];

const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.333;
const FAC_MAX: f64 = 6.0;

/// Outcome of one segment.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Outcome {
    /// Time reached (the segment end unless stopped).
    pub t_s: f64,
    /// Right-hand-side evaluations.
    pub n_eval: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Step size for the next segment.
    pub h_next: f64,
    /// Why the segment stopped early, if it did.
    pub stopped: Option<(f64, String)>,
}

/// Scratch space of the stepper for states of length `n`.
#[derive(Clone, Debug)]
pub(crate) struct Workspace {
    k: Vec<f64>,
    ys: Vec<f64>,
    y1: Vec<f64>,
}

impl Workspace {
    /// Scratch space for states of length `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: vec![0.0; 12 * n],
            ys: vec![0.0; n],
            y1: vec![0.0; n],
        }
    }
}

/// Hairer's initial step (`hinit` of DOP853), from `f0 = f(t0, y)`; one evaluation.
#[allow(clippy::too_many_arguments)]
fn initial_step<F: FnMut(f64, &[f64], &mut [f64])>(
    rhs: &mut F,
    t0: f64,
    y: &[f64],
    f0: &[f64],
    (rtol, atol): (f64, &[f64]),
    h_max: f64,
    ws_y1: &mut [f64],
    f1: &mut [f64],
) -> f64 {
    let (mut dny, mut dnf) = (0.0, 0.0);
    for i in 0..y.len() {
        let sk = atol[i] + rtol * y[i].abs();
        dny += (y[i] / sk).powi(2);
        dnf += (f0[i] / sk).powi(2);
    }
    let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
        1e-6
    } else {
        0.01 * (dny / dnf).sqrt()
    };
    h = h.min(h_max);
    for i in 0..y.len() {
        ws_y1[i] = y[i] + h * f0[i];
    }
    rhs(t0 + h, ws_y1, f1);
    let mut der2 = 0.0;
    for i in 0..y.len() {
        let sk = atol[i] + rtol * y[i].abs();
        der2 += ((f1[i] - f0[i]) / sk).powi(2);
    }
    let der2 = der2.sqrt() / h;
    let der12 = der2.abs().max(dnf.sqrt());
    let h1 = if der12 <= 1e-15 {
        1e-6f64.max(h * 1e-3)
    } else {
        (0.01 / der12).powf(1.0 / 8.0)
    };
    (100.0 * h).min(h1).min(h_max)
}

/// Integrates `y' = rhs(t, y)` over `[t0, t1]` (`t1 > t0`), overwriting `y` with the state at
/// the end. `h0` is the first step (0: Hairer's estimate); `check` is called after every
/// accepted step and stops the segment when it returns a reason.
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate_segment<F, G>(
    mut rhs: F,
    mut check: G,
    (t0, t1): (f64, f64),
    y: &mut [f64],
    (rtol, atol): (f64, &[f64]),
    h0: f64,
    max_steps: u64,
    ws: &mut Workspace,
) -> Result<Outcome, IntegrateError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    G: FnMut(f64, &[f64]) -> Option<String>,
{
    let n = y.len();
    assert!(
        atol.len() == n && ws.ys.len() == n,
        "DOP853 workspace of the wrong size"
    );
    let h_max = t1 - t0;
    let mut out = Outcome {
        t_s: t0,
        n_eval: 0,
        accepted: 0,
        rejected: 0,
        h_next: 0.0,
        stopped: None,
    };
    let Workspace { k, ys, y1 } = ws;
    rhs(t0, y, &mut k[..n]);
    out.n_eval += 1;
    let mut h = if h0 > 0.0 {
        h0.min(h_max)
    } else {
        let (k0, rest) = k.split_at_mut(n);
        out.n_eval += 1;
        initial_step(&mut rhs, t0, y, k0, (rtol, atol), h_max, y1, &mut rest[..n])
    };
    let mut t = t0;
    let mut reject = false;
    let mut steps = 0u64;
    loop {
        if steps >= max_steps {
            return Err(IntegrateError::Solver(format!(
                "DOP853: {max_steps} steps reached at t = {t} s"
            )));
        }
        if 0.1 * h.abs() <= f64::EPSILON * t.abs() {
            return Err(IntegrateError::Solver(format!(
                "DOP853: step size underflow at t = {t} s"
            )));
        }
        let mut last = false;
        let h_wanted = h;
        if t + 1.01 * h >= t1 {
            h = t1 - t;
            last = true;
        }
        steps += 1;
        for s in 1..12 {
            let (done, rest) = k.split_at_mut(s * n);
            ys.copy_from_slice(y);
            for (j, a) in A[s - 1].iter().enumerate().take(s) {
                if *a != 0.0 {
                    let ha = h * a;
                    let kj = &done[j * n..(j + 1) * n];
                    for i in 0..n {
                        ys[i] += ha * kj[i];
                    }
                }
            }
            rhs(t + C[s] * h, ys, &mut rest[..n]);
        }
        out.n_eval += 11;
        // the 8th-order solution and the two error estimates
        let (mut err, mut err2) = (0.0, 0.0);
        for i in 0..n {
            let kk = |s: usize| k[s * n + i];
            let mut inc = 0.0;
            let mut e5 = 0.0;
            for s in [0, 5, 6, 7, 8, 9, 10, 11] {
                inc += B[s] * kk(s);
                e5 += E[s] * kk(s);
            }
            y1[i] = y[i] + h * inc;
            let e3 = inc - BHH[0] * kk(0) - BHH[1] * kk(8) - BHH[2] * kk(11);
            let sk = atol[i] + rtol * y[i].abs().max(y1[i].abs());
            err += (e5 / sk).powi(2);
            err2 += (e3 / sk).powi(2);
        }
        let mut deno = err + 0.01 * err2;
        if deno <= 0.0 {
            deno = 1.0;
        }
        let err = h.abs() * err * (1.0 / (deno * n as f64)).sqrt();
        let fac11 = err.powf(0.125);
        if err <= 1.0 {
            let fac = (fac11 / SAFETY).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
            let mut h_new = (h / fac).min(h_max);
            if reject {
                h_new = h_new.min(h);
            }
            reject = false;
            out.accepted += 1;
            y.copy_from_slice(y1);
            t = if last { t1 } else { t + h };
            out.t_s = t;
            if y.iter().any(|v| !v.is_finite()) {
                return Err(IntegrateError::NonFinite { t_s: t });
            }
            if let Some(msg) = check(t, y) {
                out.stopped = Some((t, msg));
                out.h_next = h_new;
                return Ok(out);
            }
            if last {
                // the truncated last step says little about the step the dynamics allow:
                // carry the larger of its proposal and the step wanted before truncation
                out.h_next = h_new.max(h_wanted.min(h_max));
                return Ok(out);
            }
            // first-same-as-last: the next step's first stage
            let (k0, _) = k.split_at_mut(n);
            rhs(t, y, k0);
            out.n_eval += 1;
            h = h_new;
        } else {
            h /= (fac11 / SAFETY).min(1.0 / FAC_MIN);
            reject = true;
            if out.accepted >= 1 {
                out.rejected += 1;
            }
        }
    }
}
