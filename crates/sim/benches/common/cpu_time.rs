//! Process CPU time and hypervisor steal, shared by the physics bench and the `rollout_scaling` example.

/// CPU seconds used by this process so far (utime + stime from /proc/self/stat, 100 Hz ticks;
/// time the hypervisor steals is in neither).
pub fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let t = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

/// Whole-machine CPU ticks from /proc/stat: (stolen by the hypervisor, all states together).
/// The difference of two readings gives the share of the vCPUs' time that was stolen.
pub fn steal_ticks() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let line = s.lines().find(|l| l.starts_with("cpu ")).unwrap_or("");
    let v: Vec<u64> = line.split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect();
    // user nice system idle iowait irq softirq steal [guest guest_nice, already in user/nice]
    (v.get(7).copied().unwrap_or(0), v.iter().take(8).sum())
}

/// Share of the machine's CPU time stolen by the hypervisor since the reading `s0`.
pub fn stolen_since(s0: (u64, u64)) -> f64 {
    let s1 = steal_ticks();
    (s1.0 - s0.0) as f64 / ((s1.1 - s0.1) as f64).max(1.0)
}
