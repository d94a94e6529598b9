//! Wall-clock timing for the `bench` commands (never for tests).
use std::time::Instant;

/// The median of `v` (the upper one of an even count); NaN for an empty list.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Runs `f` once to warm up, then `reps` times; the median milliseconds and the last output.
pub fn time_ms<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = vec![];
    let mut out = f();
    for _ in 0..reps {
        let s = Instant::now();
        out = f();
        times.push(s.elapsed().as_secs_f64() * 1e3);
    }
    (median(times), out)
}
