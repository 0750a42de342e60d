//! The process's CPU time, for the sweep's second time column.
//!
//! Wall time is what a user waits, and the bars are set in it; but on a
//! shared machine it also counts the time other processes hold the cores
//! (one busy process beside a two-thread render of the box: wall 3.6 →
//! 5.3–5.6 s, CPU 7.1 s either way; BENCHMARKS.md §23). The CPU seconds a
//! render takes measure its work alone, so a sampler's equal-time ratio
//! in CPU seconds does not move with the machine's load. They do not see
//! cores left idle (a phase's last tiles), which wall time does.

/// User and system seconds this process has run, all threads; None where
/// the platform has no `getrusage`.
pub fn process_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut usage = std::mem::MaybeUninit::<libc::rusage>::uninit();
        // SAFETY: getrusage writes the whole struct when it returns 0
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) } != 0 {
            return None;
        }
        // SAFETY: initialised by the successful call above
        let u = unsafe { usage.assume_init() };
        let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Some(seconds(u.ru_utime) + seconds(u.ru_stime))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spinning on this thread makes the clock advance, whatever else the
    /// machine runs (the spin is bounded by wall time, not by its count),
    /// and it never runs backwards.
    #[test]
    fn cpu_time_grows_with_work() {
        let Some(before) = process_cpu_seconds() else { return };
        let start = std::time::Instant::now();
        let mut x = 0u64;
        let mut now = before;
        while now - before < 0.05 && start.elapsed().as_secs() < 20 {
            for _ in 0..100_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            let t = process_cpu_seconds().unwrap();
            assert!(t >= now, "the clock ran backwards: {now} → {t}");
            now = t;
        }
        assert!(now - before >= 0.05, "{} s of CPU in 20 s of spinning", now - before);
    }
}
