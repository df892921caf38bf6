//! An ordered, bounded parallel map: items are computed on a rayon pool, at most `window`
//! of them exist at once (claimed but not yet consumed), and they are consumed on the
//! calling thread strictly in index order, so the output does not depend on the thread
//! count or on timing. A worker that may not claim (the window is full) runs other jobs of
//! the pool meanwhile (the items' own parallel parts), so no core idles while the oldest
//! item is still being computed.

use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex, MutexGuard};

/// How long a worker with nothing to claim sleeps before looking for pool work again.
const IDLE_POLL: std::time::Duration = std::time::Duration::from_millis(2);

struct Gate {
    claimed: usize,
    consumed: usize,
    stop: bool,
}

fn lock(m: &Mutex<Gate>) -> MutexGuard<'_, Gate> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Compute `work(i)` for `i in 0..n` on `pool` and hand the results to `consume` in index
/// order. `consume` returns `Ok(false)` to stop early; its error stops the run and is
/// returned. Workers stop claiming new items as soon as the run stops.
pub(crate) fn ordered_parallel<R, E>(
    pool: &rayon::ThreadPool,
    n: usize,
    window: usize,
    work: &(dyn Fn(usize) -> R + Sync),
    consume: &mut dyn FnMut(usize, R) -> Result<bool, E>,
) -> Result<(), E>
where
    R: Send,
{
    let window = window.max(1);
    let threads = pool.current_num_threads().max(1);
    let gate = Mutex::new(Gate { claimed: 0, consumed: 0, stop: false });
    let cv = Condvar::new();
    let (tx, rx) = std::sync::mpsc::channel::<(usize, R)>();
    pool.in_place_scope(|s| {
        for _ in 0..threads.min(n) {
            let tx = tx.clone();
            let (gate, cv) = (&gate, &cv);
            s.spawn(move |_| loop {
                let i = {
                    let mut g = lock(gate);
                    loop {
                        if g.stop || g.claimed >= n {
                            return;
                        }
                        if g.claimed < g.consumed + window {
                            break;
                        }
                        // The window is full: help with the pool's other work (the frames
                        // of the scenes in flight) before sleeping until an item is consumed.
                        drop(g);
                        if rayon::yield_now() != Some(rayon::Yield::Executed) {
                            let g2 = lock(gate);
                            if !g2.stop && g2.claimed < n && g2.claimed >= g2.consumed + window {
                                let _ = cv.wait_timeout(g2, IDLE_POLL);
                            }
                        }
                        g = lock(gate);
                    }
                    g.claimed += 1;
                    g.claimed - 1
                };
                let r = work(i);
                if tx.send((i, r)).is_err() {
                    return;
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, R> = BTreeMap::new();
        let mut next = 0usize;
        let mut result = Ok(());
        while next < n {
            if let Some(r) = pending.remove(&next) {
                let go = consume(next, r);
                next += 1;
                lock(&gate).consumed = next;
                cv.notify_all();
                match go {
                    Ok(true) => continue,
                    Ok(false) => break,
                    Err(e) => {
                        result = Err(e);
                        break;
                    }
                }
            }
            match rx.recv() {
                Ok((i, r)) => {
                    pending.insert(i, r);
                }
                // Every worker is gone (only possible if one panicked; the scope re-raises).
                Err(_) => break,
            }
        }
        lock(&gate).stop = true;
        cv.notify_all();
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn pool(n: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()
    }

    #[test]
    fn consumes_in_order_with_bounded_window() {
        for threads in [1, 2, 4] {
            let live = AtomicUsize::new(0);
            let peak = AtomicUsize::new(0);
            let work = |i: usize| {
                let l = live.fetch_add(1, Ordering::SeqCst) + 1;
                peak.fetch_max(l, Ordering::SeqCst);
                // Later items finish first, to exercise reordering.
                std::thread::sleep(std::time::Duration::from_millis((20 - i % 20) as u64 / 4));
                i * 10
            };
            let mut got = Vec::new();
            let mut consume = |i: usize, r: usize| -> Result<bool, ()> {
                live.fetch_sub(1, Ordering::SeqCst);
                got.push((i, r));
                Ok(true)
            };
            ordered_parallel(&pool(threads), 40, 3, &work, &mut consume).unwrap();
            let want: Vec<_> = (0..40).map(|i| (i, i * 10)).collect();
            assert_eq!(got, want);
            assert!(peak.load(Ordering::SeqCst) <= 3, "window exceeded with {threads} threads");
        }
    }

    #[test]
    fn stops_early_and_propagates_errors() {
        let claimed = AtomicUsize::new(0);
        let work = |i: usize| {
            claimed.fetch_add(1, Ordering::SeqCst);
            i
        };
        let mut seen = Vec::new();
        let mut consume = |i: usize, _r: usize| -> Result<bool, String> {
            seen.push(i);
            if i == 5 {
                Err("boom".into())
            } else {
                Ok(true)
            }
        };
        let e = ordered_parallel(&pool(2), 1000, 2, &work, &mut consume).unwrap_err();
        assert_eq!(e, "boom");
        assert_eq!(seen, vec![0, 1, 2, 3, 4, 5]);
        assert!(claimed.load(Ordering::SeqCst) <= 8, "workers kept claiming after the stop");
        let mut stop_at_2 = |i: usize, _r: usize| -> Result<bool, String> { Ok(i < 2) };
        ordered_parallel(&pool(2), 10, 2, &work, &mut stop_at_2).unwrap();
    }
}
