//! How far the observation travels: the fewest edges from the afferent neurons to each efferent
//! one. A FlyGM control step injects the observation into the afferent neurons, then runs K
//! rounds of `M = W H`, so an efferent neuron `h` hops away sees the current observation when
//! `h <= K`, an older one through the carried state when `h > K`, and none of it when no path
//! leads there (its state, and its part of the decoder's input, then depend on the parameters
//! alone). Recorded in every graph's `stats.json` and in each `il` instance's `il.json`.

use crate::csr::Csr;
use crate::tables::Flow;
use serde_json::{Map, Value};
use std::collections::{BTreeMap, VecDeque};

/// For each efferent neuron, in index order, the fewest edges from any afferent neuron to it
/// along `w` (row = target, column = source, as `M = W H` reads it), by breadth-first search;
/// `None` where no path exists.
pub fn efferent_hops(w: &Csr, flow: &[Flow]) -> Vec<Option<u32>> {
    let n = w.nrows;
    let t = w.transpose(); // row j: the targets of source j
    let mut dist = vec![u32::MAX; n];
    let mut queue = VecDeque::new();
    for j in (0..n).filter(|&j| flow[j] == Flow::Afferent) {
        dist[j] = 0;
        queue.push_back(j);
    }
    while let Some(j) = queue.pop_front() {
        for &i in &t.indices[t.indptr[j] as usize..t.indptr[j + 1] as usize] {
            let i = i as usize;
            if dist[i] == u32::MAX {
                dist[i] = dist[j] + 1;
                queue.push_back(i);
            }
        }
    }
    (0..n).filter(|&i| flow[i] == Flow::Efferent).map(|i| Some(dist[i]).filter(|&d| d != u32::MAX)).collect()
}

/// [`efferent_hops`] as counts by hop, in hop order, then `unreachable`:
/// `{"1": 13, "2": 3, "unreachable": 5}`.
pub fn hop_counts(hops: &[Option<u32>]) -> Map<String, Value> {
    let mut by: BTreeMap<u32, usize> = BTreeMap::new();
    for h in hops.iter().flatten() {
        *by.entry(*h).or_default() += 1;
    }
    let mut m: Map<String, Value> = by.into_iter().map(|(h, c)| (h.to_string(), c.into())).collect();
    m.insert("unreachable".into(), hops.iter().filter(|h| h.is_none()).count().into());
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_from_the_afferent_set_by_hand() {
        // Edges (source -> target): 0 -> 1, 1 -> 2, 4 -> 2, 2 -> 3, 3 -> 0, 5 -> 4: nothing
        // reaches 4 from 0. As (row = target, col = source), sorted.
        let mut e = vec![(1u32, 0u32), (2, 1), (2, 4), (3, 2), (0, 3), (4, 5)];
        e.sort();
        let rows: Vec<u32> = e.iter().map(|x| x.0).collect();
        let cols: Vec<u32> = e.iter().map(|x| x.1).collect();
        let w = Csr::from_sorted(6, 6, &rows, &cols, &vec![1.0; e.len()]);
        use Flow::*;
        let flow = [Afferent, Efferent, Intrinsic, Efferent, Efferent, Intrinsic];
        let hops = efferent_hops(&w, &flow);
        assert_eq!(hops, [Some(1), Some(3), None], "efferent 1, 3, 4");
        assert_eq!(Value::Object(hop_counts(&hops)), serde_json::json!({"1": 1, "3": 1, "unreachable": 1}));
        // A second afferent neuron shortens the paths it starts.
        let flow2 = [Afferent, Efferent, Afferent, Efferent, Efferent, Intrinsic];
        assert_eq!(efferent_hops(&w, &flow2), [Some(1), Some(1), None]);
    }
}
