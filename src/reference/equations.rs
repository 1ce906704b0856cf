//! Equations transcribed from the paper, for tests: eq. (1) and the Lagrange equations (A10).
//!
//! These are independent of the Newton–Euler evaluation in [`crate::model::body`] and are used only to
//! check it.

/// Eq. (1): accelerations of an axisymmetric body (`Jx = Jy = jt`, `Jz = jp`) under generalized
/// forces `qf = [Qx, Qy, Qz, Qφx, Qφy, Qθ]`.
pub fn eq1_accelerations(m: f64, jt: f64, jp: f64, q: &[f64], qd: &[f64], qf: &[f64]) -> [f64; 6] {
    let (phy, dphx, dphy, dth) = (q[4], qd[3], qd[4], qd[5]);
    let (s, c, t) = (phy.sin(), phy.cos(), phy.tan());
    let ddphx = -(jp / jt - 2.0) * t * dphy * dphx - jp / (jt * c) * dth * dphy
        + (qf[3] - s * qf[5]) / (jt * c * c);
    let ddphy = (jp / jt - 1.0) * s * c * dphx * dphx + jp / jt * c * dth * dphx + qf[4] / jt;
    let ddth = -s * ddphx - c * dphy * dphx + qf[5] / jp;
    [qf[0] / m, qf[1] / m, qf[2] / m, ddphx, ddphy, ddth]
}

/// Left-hand sides of the three rotational equations (A10) for `J = (jx, jy, jz)` at the given
/// state and accelerations `qdd` (the paper writes `J_p` for `Jz`). Returns
/// `[LHS_φx, LHS_φy, LHS_θ]`, which must equal `[Qφx, Qφy, Qθ]`.
pub fn a10_lhs(j: [f64; 3], q: &[f64], qd: &[f64], qdd: &[f64]) -> [f64; 3] {
    let [jx, jy, jz] = j;
    let jp = jz;
    let (phy, th) = (q[4], q[5]);
    let (dphx, dphy, dth) = (qd[3], qd[4], qd[5]);
    let (ddphx, ddphy, ddth) = (qdd[3], qdd[4], qdd[5]);
    let (st, ct) = (th.sin(), th.cos());
    let (sy, cy) = (phy.sin(), phy.cos());
    let d = jx - jy;
    let l1 = ((jx * ct * ct + jy * st * st) * cy * cy + jz * sy * sy) * ddphx
        + d * st * ct * cy * ddphy
        + jp * sy * ddth
        - 2.0 * d * st * ct * cy * cy * dth * dphx
        + (d * (ct * ct - st * st) + jz) * cy * dth * dphy
        - 2.0 * ((jx * ct * ct + jy * st * st) - jz) * cy * sy * dphx * dphy
        - d * st * ct * sy * dphy * dphy;
    let l2 = (jx * st * st + jy * ct * ct) * ddphy
        + d * st * ct * cy * ddphx
        + 2.0 * d * st * ct * dth * dphy
        + (d * (ct * ct - st * st) - jz) * cy * dth * dphx
        + (jx * ct * ct + jy * st * st - jz) * cy * sy * dphx * dphx;
    let l3 = jp * ddth + jp * sy * ddphx - (d * (ct * ct - st * st) - jz) * cy * dphy * dphx
        + d * st * ct * cy * cy * dphx * dphx
        - d * st * ct * dphy * dphy;
    [l1, l2, l3]
}
