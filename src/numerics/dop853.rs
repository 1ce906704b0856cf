//! DOP853, allocation-free: Hairer's Dormand–Prince 8(5,3) pair with its step-size control,
//! stop conditions and 7th-order dense output (Hairer's `contd8`), for
//! [`crate::numerics::integrate::integrate`] and for the hold segments of the closed loop.
//!
//! One stepper serves both:
//!
//! * no allocation per step (the stages live in one buffer of `12 n` numbers, the dense output
//!   in one of `8 n`);
//! * a tolerance per component: the local error of component `i` is measured against
//!   `atol_i + rtol · max(|y_i|, |y_new,i|)`;
//! * the step size proposed by the controller at the end of a run is returned, so that a
//!   following segment can start from it;
//! * an [`Observer`] sees every accepted step; when it asks for the dense output of a step, the
//!   three extra stages of Hairer's continuous extension are evaluated (`c = 0.1, 0.2, 7/9`) and
//!   [`Dense::eval`] gives the 7th-order interpolant anywhere in the step. The closed loop's
//!   segments use no observer and skip that work;
//! * without an observer, the last step skips the first-same-as-last evaluation at its end (the
//!   held commands of the closed loop change there, so the next segment evaluates the
//!   right-hand side afresh anyway);
//! * stage 12 is evaluated at `t + h` (Hairer's `c₁₂ = 1`).
//!
//! Step control as in Hairer's code with `β = 0` (no PI term): `err = ‖e‖` (the 5th- and
//! 3rd-order estimates blended as in DOP853), `h_new = h / clamp(err^{1/8} / 0.9, 1/6, 1/0.333)`,
//! step accepted when `err ≤ 1`, after a rejection no larger than the rejected step, never
//! larger than the span; the first step is Hairer's estimate (`hinit`) unless one is given.
//! A run stops with [`IntegrateError::StepBudget`] when the step budget (accepted and rejected
//! steps) runs out, [`IntegrateError::StepSizeUnderflow`] when `0.1 |h| ≤ ε |t|`,
//! [`IntegrateError::NonFinite`] when an accepted state is not finite, and early (not an error)
//! when the caller's check returns a reason after an accepted step.

use thiserror::Error;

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

// Hairer's continuous extension of order 7 (`contd8`): the three extra stages 14–16 and the
// coefficients `d` of the interpolant, indexed by stage 1..=16 (stage 13 is `f(t + h, y_new)`).
const C_DENSE: [f64; 3] = [0.1, 0.2, 7.0 / 9.0];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const A_DENSE: [[f64; 16]; 3] = [
    [5.61675022830479523392909219681E-2, 0.0, 0.0, 0.0, 0.0, 0.0, 2.53500210216624811088794765333E-1, -2.46239037470802489917441475441E-1, -1.24191423263816360469010140626E-1, 1.5329179827876569731206322685E-1, 8.20105229563468988491666602057E-3, 7.56789766054569976138603589584E-3, -8.298E-3, 0.0, 0.0, 0.0],
    [3.18346481635021405060768473261E-2, 0.0, 0.0, 0.0, 0.0, 2.83009096723667755288322961402E-2, 5.35419883074385676223797384372E-2, -5.49237485713909884646569340306E-2, 0.0, 0.0, -1.08347328697249322858509316994E-4, 3.82571090835658412954920192323E-4, -3.40465008687404560802977114492E-4, 1.41312443674632500278074618366E-1, 0.0, 0.0],
    [-4.28896301583791923408573538692E-1, 0.0, 0.0, 0.0, 0.0, -4.69762141536116384314449447206E0, 7.68342119606259904184240953878E0, 4.06898981839711007970213554331E0, 3.56727187455281109270669543021E-1, 0.0, 0.0, 0.0, -1.39902416515901462129418009734E-3, 2.9475147891527723389556272149E0, -9.15095847217987001081870187138E0, 0.0],
];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const D_DENSE: [[f64; 16]; 4] = [
    [-0.84289382761090128651353491142E+01, 0.0, 0.0, 0.0, 0.0, 0.56671495351937776962531783590E+00, -0.30689499459498916912797304727E+01, 0.23846676565120698287728149680E+01, 0.21170345824450282767155149946E+01, -0.87139158377797299206789907490E+00, 0.22404374302607882758541771650E+01, 0.63157877876946881815570249290E+00, -0.88990336451333310820698117400E-01, 0.18148505520854727256656404962E+02, -0.91946323924783554000451984436E+01, -0.44360363875948939664310572000E+01],
    [0.10427508642579134603413151009E+02, 0.0, 0.0, 0.0, 0.0, 0.24228349177525818288430175319E+03, 0.16520045171727028198505394887E+03, -0.37454675472269020279518312152E+03, -0.22113666853125306036270938578E+02, 0.77334326684722638389603898808E+01, -0.30674084731089398182061213626E+02, -0.93321305264302278729567221706E+01, 0.15697238121770843886131091075E+02, -0.31139403219565177677282850411E+02, -0.93529243588444783865713862664E+01, 0.35816841486394083752465898540E+02],
    [0.19985053242002433820987653617E+02, 0.0, 0.0, 0.0, 0.0, -0.38703730874935176555105901742E+03, -0.18917813819516756882830838328E+03, 0.52780815920542364900561016686E+03, -0.11573902539959630126141871134E+02, 0.68812326946963000169666922661E+01, -0.10006050966910838403183860980E+01, 0.77771377980534432092869265740E+00, -0.27782057523535084065932004339E+01, -0.60196695231264120758267380846E+02, 0.84320405506677161018159903784E+02, 0.11992291136182789328035130030E+02],
    [-0.25693933462703749003312586129E+02, 0.0, 0.0, 0.0, 0.0, -0.15418974869023643374053993627E+03, -0.23152937917604549567536039109E+03, 0.35763911791061412378285349910E+03, 0.93405324183624310003907691704E+02, -0.37458323136451633156875139351E+02, 0.10409964950896230045147246184E+03, 0.29840293426660503123344363579E+02, -0.43533456590011143754432175058E+02, 0.96324553959188282948394950600E+02, -0.39177261675615439165231486172E+02, -0.14972683625798562581422125276E+03],
];

/// Where stage `j` (0-based, `0..16`) lives in the stage buffer once a step is accepted: stages
/// 1 and 6–12 where the step left them, stage 13 (`f` at the new point) and the extra stages
/// 14–16 in the slots of stages 2–5, which neither the interpolant nor the extra stages use.
const fn dense_slot(j: usize) -> usize {
    if j < 12 {
        j
    } else {
        j - 11
    }
}

const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.333;
const FAC_MAX: f64 = 6.0;

/// Integration failures.
#[derive(Debug, Error)]
pub enum IntegrateError {
    /// The integrator could not continue.
    #[error("integration failed: {0}")]
    Solver(String),
    /// Non-finite value in the state after an accepted step.
    #[error("the state became non-finite at t = {t_s} s")]
    NonFinite {
        /// Time, s.
        t_s: f64,
    },
    /// The step budget (accepted and rejected steps) ran out.
    #[error(
        "the step budget of {max_steps} steps ran out at t = {t_s} s (the motion became faster \
         than its start promised)"
    )]
    StepBudget {
        /// The budget.
        max_steps: u64,
        /// Time reached, s.
        t_s: f64,
    },
    /// The step size became negligible against the time (`0.1 |h| ≤ ε |t|`).
    #[error("the step size fell to {h_s} s at t = {t_s} s (step-size underflow)")]
    StepSizeUnderflow {
        /// Time reached, s.
        t_s: f64,
        /// The step size, s.
        h_s: f64,
    },
}

/// Outcome of one run.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Outcome {
    /// Time reached (the end unless stopped).
    pub t_s: f64,
    /// Right-hand-side evaluations.
    pub n_eval: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps (after the first accepted one, as Hairer counts them).
    pub rejected: u64,
    /// Step size for a following run.
    pub h_next: f64,
    /// Why the run stopped early, if it did (time, reason).
    pub stopped: Option<(f64, String)>,
}

/// Scratch space of the stepper for states of length `n`.
#[derive(Clone, Debug)]
pub(crate) struct Workspace {
    k: Vec<f64>,
    ys: Vec<f64>,
    y1: Vec<f64>,
    /// The 8 coefficient vectors of the dense output (empty until an observer needs them).
    r: Vec<f64>,
}

impl Workspace {
    /// Scratch space for states of length `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: vec![0.0; 12 * n],
            ys: vec![0.0; n],
            y1: vec![0.0; n],
            r: Vec::new(),
        }
    }
}

/// The dense output of one accepted step `[t_old, t_old + h]`.
pub(crate) struct Dense<'a> {
    t_old: f64,
    h: f64,
    r: &'a [f64],
}

impl Dense<'_> {
    /// Writes the interpolated state at `t` (inside the step) into `out`.
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let n = out.len();
        let s = (t - self.t_old) / self.h;
        let s1 = 1.0 - s;
        let r = |j: usize, i: usize| self.r[j * n + i];
        for (i, o) in out.iter_mut().enumerate() {
            *o = r(0, i)
                + s * (r(1, i)
                    + s1 * (r(2, i)
                        + s * (r(3, i)
                            + s1 * (r(4, i) + s * (r(5, i) + s1 * (r(6, i) + s * r(7, i)))))));
        }
    }
}

/// Sees every accepted step of [`solve`].
pub(crate) trait Observer {
    /// Whether the observer is there at all (`false`: the segment path of the closed loop,
    /// which computes no dense output and skips the last FSAL evaluation).
    const ACTIVE: bool;
    /// Whether the accepted step `(t_old, t_new]` needs its dense output.
    fn wants_dense(&self, t_old: f64, t_new: f64) -> bool;
    /// An accepted step ending at `t_new` with state `y_new`; `dense` is there when
    /// [`Observer::wants_dense`] asked for it.
    fn accepted(&mut self, t_new: f64, y_new: &[f64], dense: Option<&Dense<'_>>);
}

/// No observer: the hold segments of the closed loop.
pub(crate) struct NoObserver;

impl Observer for NoObserver {
    const ACTIVE: bool = false;
    fn wants_dense(&self, _t_old: f64, _t_new: f64) -> bool {
        false
    }
    fn accepted(&mut self, _t_new: f64, _y_new: &[f64], _dense: Option<&Dense<'_>>) {}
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

/// Integrates `y' = rhs(t, y)` over `[t0, t1]` (`t1 > t0`) without an observer, overwriting
/// `y` with the state at the end: one hold segment of the closed loop. See [`solve`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate_segment<F, G>(
    rhs: F,
    check: G,
    span: (f64, f64),
    y: &mut [f64],
    tol: (f64, &[f64]),
    h0: f64,
    max_steps: u64,
    ws: &mut Workspace,
) -> Result<Outcome, IntegrateError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    G: FnMut(f64, &[f64]) -> Option<String>,
{
    solve(rhs, check, &mut NoObserver, span, y, tol, h0, max_steps, ws)
}

/// Computes the dense output of the step just accepted, `[t, t + h]` from `y` to `y1`, into
/// `ws.r`: evaluates `f(t + h, y1)` into the slot of stage 2 and the extra stages 14–16 (four
/// evaluations).
fn build_dense<F: FnMut(f64, &[f64], &mut [f64])>(
    rhs: &mut F,
    t: f64,
    h: f64,
    y: &[f64],
    ws: &mut Workspace,
) {
    let n = y.len();
    let Workspace { k, ys, y1, r } = ws;
    rhs(t + h, y1, &mut k[n..2 * n]);
    for (e, (a_row, c)) in A_DENSE.iter().zip(C_DENSE).enumerate() {
        let stage = 13 + e;
        ys.copy_from_slice(y);
        for (j, a) in a_row.iter().enumerate().take(stage) {
            if *a != 0.0 {
                let ha = h * a;
                let kj = &k[dense_slot(j) * n..(dense_slot(j) + 1) * n];
                for i in 0..n {
                    ys[i] += ha * kj[i];
                }
            }
        }
        let slot = dense_slot(stage);
        rhs(t + c * h, ys, &mut k[slot * n..(slot + 1) * n]);
    }
    for i in 0..n {
        let f_old = k[i];
        let f_new = k[n + i];
        let ydiff = y1[i] - y[i];
        let bspl = h * f_old - ydiff;
        r[i] = y[i];
        r[n + i] = ydiff;
        r[2 * n + i] = bspl;
        r[3 * n + i] = ydiff - h * f_new - bspl;
        for (row, d_row) in D_DENSE.iter().enumerate() {
            let mut acc = 0.0;
            for (j, d) in d_row.iter().enumerate() {
                if *d != 0.0 {
                    acc += d * k[dense_slot(j) * n + i];
                }
            }
            r[(4 + row) * n + i] = h * acc;
        }
    }
}

/// Integrates `y' = rhs(t, y)` over `[t0, t1]` (`t1 > t0`), overwriting `y` with the state at
/// the end (or where the run stopped). `h0` is the first step (0: Hairer's estimate);
/// `max_steps` bounds the steps tried (accepted and rejected); `check` is called after every
/// accepted step (after `observer`) and stops the run when it returns a reason.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve<F, G, O>(
    mut rhs: F,
    mut check: G,
    observer: &mut O,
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
    O: Observer,
{
    let n = y.len();
    assert!(
        atol.len() == n && ws.ys.len() == n,
        "DOP853 workspace of the wrong size"
    );
    if O::ACTIVE && ws.r.len() != 8 * n {
        ws.r = vec![0.0; 8 * n];
    }
    let h_max = t1 - t0;
    let mut out = Outcome {
        t_s: t0,
        n_eval: 0,
        accepted: 0,
        rejected: 0,
        h_next: 0.0,
        stopped: None,
    };
    rhs(t0, y, &mut ws.k[..n]);
    out.n_eval += 1;
    let mut h = if h0 > 0.0 {
        h0.min(h_max)
    } else {
        let Workspace { k, y1, .. } = &mut *ws;
        let (k0, rest) = k.split_at_mut(n);
        out.n_eval += 1;
        initial_step(&mut rhs, t0, y, k0, (rtol, atol), h_max, y1, &mut rest[..n])
    };
    let mut t = t0;
    let mut reject = false;
    let mut steps = 0u64;
    loop {
        if steps >= max_steps {
            return Err(IntegrateError::StepBudget { max_steps, t_s: t });
        }
        if 0.1 * h.abs() <= f64::EPSILON * t.abs() {
            return Err(IntegrateError::StepSizeUnderflow { t_s: t, h_s: h });
        }
        let mut last = false;
        let h_wanted = h;
        if t + 1.01 * h >= t1 {
            h = t1 - t;
            last = true;
        }
        steps += 1;
        let Workspace { k, ys, y1, .. } = &mut *ws;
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
            let t_old = t;
            t = if last { t1 } else { t + h };
            out.t_s = t;
            // with an observer, f at the new point lands in the slot of stage 2
            let mut fsal_done = false;
            if O::ACTIVE {
                if ws.y1.iter().any(|v| !v.is_finite()) {
                    return Err(IntegrateError::NonFinite { t_s: t });
                }
                let dense = if observer.wants_dense(t_old, t) {
                    build_dense(&mut rhs, t_old, h, y, ws);
                    out.n_eval += 4;
                    fsal_done = true;
                    Some(Dense { t_old, h, r: &ws.r })
                } else {
                    None
                };
                observer.accepted(t, &ws.y1, dense.as_ref());
                y.copy_from_slice(&ws.y1);
            } else {
                y.copy_from_slice(&ws.y1);
                if y.iter().any(|v| !v.is_finite()) {
                    return Err(IntegrateError::NonFinite { t_s: t });
                }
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
            let (k0, rest) = ws.k.split_at_mut(n);
            if fsal_done {
                k0.copy_from_slice(&rest[..n]);
            } else {
                rhs(t, y, k0);
                out.n_eval += 1;
            }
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
