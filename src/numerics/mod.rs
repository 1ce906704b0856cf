//! The numerics layer: time integration (one allocation-free DOP853 with dense output, used by
//! the open-loop runs through [`integrate`] and by the closed loop's hold segments) and linear
//! algebra (eigenvalues, band LU, the Krylov–Schur eigensolver for a few eigenvalues of a large
//! operator), and the budgets that refuse runaway work before it starts.

pub mod arnoldi;
pub mod budget;
pub mod chain;
pub(crate) mod dop853;
pub(crate) mod expm;
pub mod integrate;
pub mod linalg;
pub mod stats;

/// `f` of each item, in order, on up to `threads` threads (each a contiguous run of the items).
pub(crate) fn par_map<T: Sync, R: Send>(
    threads: usize,
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    par_map_with(threads, items, || (), |_, x| f(x))
}

/// As [`par_map`], each thread with its own state from `init`, handed to `f` with each item.
pub(crate) fn par_map_with<T: Sync, S, R: Send>(
    threads: usize,
    items: &[T],
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, &T) -> R + Sync,
) -> Vec<R> {
    let threads = threads.clamp(1, items.len().max(1));
    let run = |run: &[T]| {
        let mut state = init();
        run.iter().map(|x| f(&mut state, x)).collect::<Vec<R>>()
    };
    if threads == 1 {
        return run(items);
    }
    let per = items.len().div_ceil(threads);
    let run = &run;
    std::thread::scope(|s| {
        let others: Vec<_> = items
            .chunks(per)
            .skip(1)
            .map(|part| s.spawn(move || run(part)))
            .collect();
        let mut out = run(&items[..per]);
        for part in others {
            out.extend(part.join().expect("a worker panicked"));
        }
        out
    })
}
