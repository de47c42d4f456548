//! Deterministic parallel map over worker threads: results are in input order and each item's
//! result depends only on the item (never on the thread count or scheduling).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `f(i)` for i in 0..n on `threads` threads; results in index order.
pub fn par_map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(i);
                out.lock().unwrap()[i] = Some(r);
            });
        }
    });
    out.into_inner().unwrap().into_iter().map(|x| x.expect("worker result")).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn order_and_thread_independence() {
        let a = super::par_map(50, 1, |i| i * i);
        let b = super::par_map(50, 3, |i| i * i);
        assert_eq!(a, b);
        assert_eq!(a[7], 49);
        assert!(super::par_map(0, 2, |i| i).is_empty());
    }
}
