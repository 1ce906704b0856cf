//! The numerics layer: time integration (one allocation-free DOP853 with dense output, used by
//! the open-loop runs through [`integrate`] and by the closed loop's hold segments) and linear
//! algebra (eigenvalues, band LU, the Krylov–Schur eigensolver for a few eigenvalues of a large
//! operator), and the budgets that refuse runaway work before it starts.

pub mod arnoldi;
pub mod budget;
pub mod chain;
pub(crate) mod dop853;
pub mod integrate;
pub mod linalg;
pub mod stats;

/// `f` of each item, in order, on up to `threads` threads (each a contiguous run of the items).
pub(crate) fn par_map<T: Sync, R: Send>(
    threads: usize,
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return items.iter().map(f).collect();
    }
    let per = items.len().div_ceil(threads);
    let f = &f;
    std::thread::scope(|s| {
        let mut runs: Vec<_> = items
            .chunks(per)
            .skip(1)
            .map(|run| s.spawn(move || run.iter().map(f).collect::<Vec<R>>()))
            .collect();
        let mut out: Vec<R> = items[..per].iter().map(f).collect();
        for run in runs.drain(..) {
            out.extend(run.join().expect("a worker panicked"));
        }
        out
    })
}
