//! The calling thread's CPU time, next to wall-clock time: on a shared machine a step that is
//! preempted shows the wait in its wall-clock time but not in its CPU time, so the CPU time is
//! what the step's own work costs, and its tail is the algorithm's tail.

/// CPU time consumed by the calling thread (us), `CLOCK_THREAD_CPUTIME_ID`; NaN where the clock
/// is not available.
pub fn thread_cpu_us() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `clock_gettime` writes one `timespec` through the valid pointer it is given and
    // reads nothing else.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc == 0 { t.tv_sec as f64 * 1e6 + t.tv_nsec as f64 * 1e-3 } else { f64::NAN }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_cpu_time_advances_with_work_and_not_with_sleep() {
        let t0 = thread_cpu_us();
        let mut x = 0.0f64;
        for i in 0..2_000_000 {
            x += (i as f64).sqrt();
        }
        std::hint::black_box(x);
        let t1 = thread_cpu_us();
        std::thread::sleep(std::time::Duration::from_millis(50));
        let t2 = thread_cpu_us();
        assert!(t1 > t0, "work: {t0} -> {t1}");
        assert!(t2 - t1 < 20_000.0, "a 50 ms sleep used {} us of CPU", t2 - t1);
    }
}
