//! CPU time of threads, for timings that mean something on a shared machine: the wall clock of a render counts
//! the time its threads waited for a core that another process had; CPU time counts only the time they ran.
//!
//! Read from Linux's `/proc/thread-self/schedstat` (nanoseconds on a CPU, the scheduler's own account), so no
//! `unsafe` and no extra dependency; elsewhere every reading is `None` and callers fall back to the wall clock.

use std::time::Duration;

/// CPU time of the calling thread so far; `None` where the system does not tell.
///
/// The yield first: Linux brings a running thread's account up to date only at a scheduler event, so without one
/// the file moves in whole scheduler ticks (4 ms here), which is the length of a timed chunk of rays. A yield is
/// such an event (and costs a microsecond or so); after it the reading is exact to the nanosecond.
pub fn thread() -> Option<Duration> {
    std::thread::yield_now();
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// CPU time so far of every thread of `pool`, summed (read on each thread, by a broadcast).
pub fn pool_threads(pool: &rayon::ThreadPool) -> Option<Duration> {
    pool.broadcast(|_| thread()).into_iter().sum()
}

/// `end - start`, when both were read (saturating at zero).
pub fn since(start: Option<Duration>, end: Option<Duration>) -> Option<Duration> {
    Some(end?.saturating_sub(start?))
}
