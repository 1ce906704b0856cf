use freerotor::fixed_rotor::*;
use freerotor::integrate::*;
use freerotor::system::*;
fn main() {
    let r = FixedRotor::paper(1e-6);
    println!("standstill {:?}", r.standstill_frequencies());
    println!("crit {:?}", r.critical_speeds());
    println!("whirl0 {:?}", r.whirl_speeds(0.0));
    for (eps, rpm) in [(1e-6, 9000.0), (1e-6, 9200.0), (100e-6, 9000.0), (100e-6,9200.0), (1e-3, 9000.0), (1e-3, 9200.0)] {
        let w0: f64 = rpm * std::f64::consts::PI / 30.0;
        let r = FixedRotor::paper(eps);
        let (z0, p0) = r.steady_response(w0);
        let c = z0 - eps;
        println!("eps {eps} rpm {rpm}: |Z0| = {:.4e} |Zc| = {:.4e} drag {:.4e}", z0.norm(), c.norm(), r.drag_torque(w0));
        let sys = r.system();
        let y0 = r.steady_state(w0, 0.0);
        let opts = SimOptions { duration_s: 1.0, sample_dt_s: 1e-4, rtol: 1e-10, atol: 1e-13, ..Default::default() };
        let t0 = std::time::Instant::now();
        let nl = integrate(&Model::new(&sys, Formulation::Nonlinear), 0.0, &y0, &opts).unwrap();
        let el = t0.elapsed();
        let lin = integrate(&LinearFixedRotor::new(r.clone(), true), 0.0, &y0, &opts).unwrap();
        for (name, tr) in [("nl", &nl), ("lin", &lin)] {
            let n = tr.t.len();
            let period = 2.0 * std::f64::consts::PI / w0;
            let k = (period / 1e-4).round() as usize;
            let yl = &tr.y[n - 1]; let yk = &tr.y[n - 1 - k];
            let wmean = (yl[5] - yk[5]) / (tr.t[n-1] - tr.t[n-1-k]);
            let rmax = tr.y.iter().map(|y| (y[0]*y[0]+y[1]*y[1]).sqrt()).fold(0.0, f64::max);
            let zmax = tr.y.iter().map(|y| y[2].abs()).fold(0.0, f64::max);
            let (ke, u) = if name == "nl" { sys.energies(Formulation::Nonlinear, yl) } else {(0.0,0.0)};
            let (ke0, u0) = sys.energies(Formulation::Nonlinear, &tr.y[0]);
            println!("  {name}: dw/w = {:.4e} (end {:.4e}) rmax = {:.4e} zmax = {:.4e} evals {} energy+W drift {:.3e} t={:?}", (w0 - wmean)/w0, (w0 - yl[11])/w0, rmax, zmax, tr.n_eval, (ke+u+yl[12] - ke0-u0)/(ke0+u0), el);
        }
    }
}
