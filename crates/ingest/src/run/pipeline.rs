//! An ordered, bounded parallel map: items are computed on a rayon pool, at most `window`
//! of them exist at once (claimed but not yet consumed), and they are consumed on the
//! calling thread strictly in index order, so the output does not depend on the thread
//! count or on timing ([`ordered_parallel`]); [`ordered_streaming`] also hands the oldest
//! item's parts to the calling thread while that item is still being computed. Workers never
//! wait for the window: a worker returns when it may not claim, and the calling thread
//! spawns workers again as items are consumed, so meanwhile the pool's threads run the
//! items' own parallel parts (and no blocked job can sit on top of the oldest item's join).

use std::collections::BTreeMap;
use std::sync::{Mutex, MutexGuard};

/// How often the consuming thread, waiting for the head item, checks that a worker is
/// still alive (a worker only dies by panicking; then the scope re-raises the panic).
const LIVENESS_POLL: std::time::Duration = std::time::Duration::from_millis(200);

struct Gate {
    claimed: usize,
    consumed: usize,
    stop: bool,
    /// Worker jobs spawned and not yet returned.
    active: usize,
}

/// Counts a worker job as active until it returns or unwinds.
struct Active<'a>(&'a Mutex<Gate>);

impl Drop for Active<'_> {
    fn drop(&mut self) {
        let mut g = lock(self.0);
        g.active = g.active.saturating_sub(1);
    }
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
    let work = |i: usize, _: &mut dyn FnMut(())| work(i);
    ordered_streaming(pool, n, window, &work, &mut |i, e| match e {
        Event::Part(()) => Ok(true),
        Event::End(r) => consume(i, r),
    })
}

/// The work of [`ordered_streaming`]: item `i`'s result, its parts handed to the emitter.
pub(crate) type StreamingWork<'a, P, R> = dyn Fn(usize, &mut dyn FnMut(P)) -> R + Sync + 'a;

/// What the consuming thread of [`ordered_streaming`] receives about an item.
pub(crate) enum Event<P, R> {
    /// A part, in emission order.
    Part(P),
    /// The result (after every part).
    End(R),
}

/// [`ordered_parallel`] whose items also stream parts: `work(i, emit)` may call `emit` with
/// parts of item `i` before returning its result. The calling thread hands the parts of the
/// oldest unfinished item (the head) to `consume` as they arrive ([`Event::Part`]), then its
/// result ([`Event::End`]; `Ok(false)` stops the run); the parts and the result of a later
/// item wait until it becomes the head. So `consume` sees item `i`'s parts in emission
/// order, after every event of each earlier item, and never waits for item `i` to finish.
/// An error of `consume` stops the run and is returned.
pub(crate) fn ordered_streaming<P, R, E>(
    pool: &rayon::ThreadPool,
    n: usize,
    window: usize,
    work: &StreamingWork<'_, P, R>,
    consume: &mut dyn FnMut(usize, Event<P, R>) -> Result<bool, E>,
) -> Result<(), E>
where
    P: Send,
    R: Send,
{
    let window = window.max(1);
    let threads = pool.current_num_threads().max(1);
    let gate = Mutex::new(Gate { claimed: 0, consumed: 0, stop: false, active: 0 });
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Event<P, R>)>();
    // A worker claims items while the window allows and then returns; it never waits. (A
    // rayon job that waited could be running on top of the head item's own join, on the
    // same thread, and wait for it forever.) The consuming thread spawns workers again as
    // items are consumed, so while the window is full the pool's threads only run the
    // items' own parallel parts.
    let worker = |tx: std::sync::mpsc::Sender<(usize, Event<P, R>)>| {
        let _active = Active(&gate);
        loop {
            let i = {
                let mut g = lock(&gate);
                if g.stop || g.claimed >= n || g.claimed >= g.consumed + window {
                    return;
                }
                g.claimed += 1;
                g.claimed - 1
            };
            // (A send fails only once the consumer has stopped; the parts are dropped.)
            let mut emit = |p: P| {
                let _ = tx.send((i, Event::Part(p)));
            };
            let r = work(i, &mut emit);
            if tx.send((i, Event::End(r))).is_err() {
                return;
            }
        }
    };
    pool.in_place_scope(|s| {
        let spawn_workers = || {
            let mut g = lock(&gate);
            let claimable = (g.consumed + window).min(n).saturating_sub(g.claimed);
            let want = threads.min(claimable).saturating_sub(g.active);
            for _ in 0..if g.stop { 0 } else { want } {
                g.active += 1;
                let tx = tx.clone();
                let worker = &worker;
                s.spawn(move |_| worker(tx));
            }
        };
        spawn_workers();
        // Parts and results of items after the head, in arrival (= emission) order.
        let mut pending: BTreeMap<usize, Vec<Event<P, R>>> = BTreeMap::new();
        let mut next = 0usize;
        let mut result = Ok(());
        // Handles one message of the head; `Ok(true)` when the head is done and the run goes on.
        let mut handle = |next: usize, m: Event<P, R>| -> Result<Option<bool>, E> {
            let end = matches!(m, Event::End(_));
            consume(next, m).map(|go| end.then_some(go))
        };
        'run: while next < n {
            // The head's messages that arrived while it was not the head, then the channel.
            let mut buffered = pending.remove(&next).unwrap_or_default().into_iter();
            let go = loop {
                let m = match buffered.next() {
                    Some(m) => m,
                    None => match rx.recv_timeout(LIVENESS_POLL) {
                        Ok((i, m)) if i == next => m,
                        Ok((i, m)) => {
                            pending.entry(i).or_default().push(m);
                            continue;
                        }
                        Err(_) => {
                            // No worker left and nothing sent: the head's worker died
                            // (a panic, which the scope re-raises). (A worker sends before
                            // it stops counting as active, hence the second look.)
                            if lock(&gate).active > 0 {
                                continue;
                            }
                            match rx.try_recv() {
                                Ok((i, m)) if i == next => m,
                                Ok((i, m)) => {
                                    pending.entry(i).or_default().push(m);
                                    continue;
                                }
                                Err(_) => break 'run,
                            }
                        }
                    },
                };
                match handle(next, m) {
                    Ok(None) => {}
                    Ok(Some(go)) => break go,
                    Err(e) => {
                        result = Err(e);
                        break 'run;
                    }
                }
            };
            next += 1;
            lock(&gate).consumed = next;
            if !go {
                break;
            }
            spawn_workers();
        }
        lock(&gate).stop = true;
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

    #[test]
    fn streams_the_heads_parts_before_it_ends() {
        use std::sync::atomic::AtomicBool;
        for threads in [1, 2, 3] {
            let seen = AtomicBool::new(false);
            let early = AtomicBool::new(false);
            let work = |i: usize, emit: &mut dyn FnMut(usize)| {
                for k in 0..3 {
                    emit(i * 10 + k);
                }
                if i == 0 {
                    // The consumer gets item 0's parts while item 0 is still running.
                    let t = std::time::Instant::now();
                    while !seen.load(Ordering::SeqCst) && t.elapsed().as_secs() < 10 {
                        std::thread::sleep(std::time::Duration::from_millis(1));
                    }
                    early.store(seen.load(Ordering::SeqCst), Ordering::SeqCst);
                } else {
                    // Later items finish first, to exercise the buffering of non-head items.
                    std::thread::sleep(std::time::Duration::from_millis(6 - i as u64));
                }
                i
            };
            let mut events = Vec::new();
            let mut consume = |i: usize, e: Event<usize, usize>| -> Result<bool, ()> {
                match e {
                    Event::Part(p) => {
                        seen.store(true, Ordering::SeqCst);
                        events.push((i, Some(p)));
                    }
                    Event::End(r) => {
                        assert_eq!(r, i);
                        events.push((i, None));
                    }
                }
                Ok(true)
            };
            ordered_streaming(&pool(threads), 6, 3, &work, &mut consume).unwrap();
            let want: Vec<(usize, Option<usize>)> = (0..6)
                .flat_map(|i| (0..3).map(move |k| (i, Some(i * 10 + k))).chain([(i, None)]))
                .collect();
            assert_eq!(events, want, "{threads} threads");
            assert!(early.load(Ordering::SeqCst), "{threads} threads: parts waited for the end");
        }
    }

    #[test]
    fn a_part_error_stops_the_stream() {
        let work = |i: usize, emit: &mut dyn FnMut(usize)| {
            emit(i);
            i
        };
        let mut ends = 0;
        let mut consume = |_: usize, e: Event<usize, usize>| -> Result<bool, String> {
            match e {
                Event::Part(3) => Err("bad part".into()),
                Event::Part(_) => Ok(true),
                Event::End(_) => {
                    ends += 1;
                    Ok(true)
                }
            }
        };
        let e = ordered_streaming(&pool(2), 100, 2, &work, &mut consume).unwrap_err();
        assert_eq!(e, "bad part");
        assert_eq!(ends, 3, "items 0-2 ended, nothing after the error");
    }

    #[test]
    fn items_with_their_own_parallel_parts_never_deadlock() {
        use rayon::prelude::*;
        // Items that join on the pool, a window smaller than the items: worker jobs get
        // run inside an item's join on the same thread. A worker that waited for the window
        // there would wait for the item beneath it forever (seen with 2 threads).
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for threads in [2, 3] {
                for window in [1, 2, 4] {
                    let work = |i: usize, emit: &mut dyn FnMut(usize)| {
                        let parts: Vec<usize> = (0..6)
                            .into_par_iter()
                            .with_max_len(1)
                            .map(|k| {
                                std::thread::sleep(std::time::Duration::from_micros(300));
                                i * 10 + k
                            })
                            .collect();
                        parts.into_iter().for_each(&mut *emit);
                        i
                    };
                    let mut got = Vec::new();
                    let mut consume = |i: usize, e: Event<usize, usize>| -> Result<bool, ()> {
                        if let Event::Part(p) = e {
                            got.push(p);
                        } else {
                            got.push(1_000_000 + i);
                        }
                        Ok(true)
                    };
                    ordered_streaming(&pool(threads), 24, window, &work, &mut consume).unwrap();
                    let want: Vec<usize> = (0..24)
                        .flat_map(|i| (0..6).map(move |k| i * 10 + k).chain([1_000_000 + i]))
                        .collect();
                    assert_eq!(got, want, "{threads} threads, window {window}");
                }
            }
            let _ = done_tx.send(());
        });
        let finished = done_rx.recv_timeout(std::time::Duration::from_secs(120));
        assert!(finished.is_ok(), "ordered_streaming deadlocked");
    }
}
