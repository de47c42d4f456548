//! The Barnes-Hut quadtree: built sequentially from the positions, then read by every node's
//! force computation in parallel.
//!
//! Cells are stored in depth-first pre-order, each with the index of the cell after its subtree
//! (`next`), so a query walks the array without a stack: into a cell (`c + 1`) or past it
//! (`next`). A leaf is a cell whose subtree is itself (`next == c + 1`). Points are permuted into
//! tree order, so every cell covers one contiguous range of them, and a leaf's points are in
//! ascending input index. All sums run in this fixed order: the tree and every query result are
//! pure functions of the positions and masses, whatever order the points were sorted from.

use rayon::prelude::*;

/// Most points a leaf holds before it is split.
const LEAF_CAPACITY: usize = 8;

/// Deepest split. Splitting halves a cell, so 64 levels reach the spacing of adjacent `f64`
/// values; the cap ends the recursion where two distinct points are that close.
const MAX_DEPTH: u32 = 64;

#[derive(Debug, Clone, PartialEq)]
struct Cell {
    /// Centre of mass.
    com: [f64; 2],
    /// Total mass.
    mass: f64,
    /// Square of the cell's size: twice the largest distance from the centre of mass to one of
    /// its points (Gephi's region size), so every point of the cell lies within size / 2 of it.
    size2: f64,
    /// Index of the first cell after this one's subtree.
    next: u32,
    /// This cell's first point in tree order. Its points end where the next cell in pre-order
    /// starts (or at the last point).
    start: u32,
}

/// A quadtree over weighted points, for Barnes-Hut sums of `mass / distance` forces.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadTree {
    cells: Vec<Cell>,
    /// Point coordinates in tree order.
    points: Vec<[f64; 2]>,
    /// Point masses in tree order.
    masses: Vec<f64>,
    /// Original index of each point in tree order.
    order: Vec<u32>,
}

impl QuadTree {
    /// Builds the tree over `points` with masses `masses` (same length).
    ///
    /// # Panics
    /// If the lengths differ or there are more than `u32::MAX` points.
    pub fn build(points: &[[f64; 2]], masses: &[f64]) -> QuadTree {
        QuadTree::build_from(points, masses, 0..points.len() as u32)
    }

    /// Builds the tree over new positions of the same points, sorting them from this tree's
    /// order. The result equals [`QuadTree::build`]'s bit for bit; it comes faster when the
    /// points moved little, as between two layout iterations (the partitions then find their
    /// input nearly sorted).
    ///
    /// # Panics
    /// If the lengths differ from each other or from this tree's.
    pub fn rebuild(&self, points: &[[f64; 2]], masses: &[f64]) -> QuadTree {
        assert_eq!(points.len(), self.order.len(), "the same points as the previous tree");
        QuadTree::build_from(points, masses, self.order.iter().copied())
    }

    /// Builds the tree, sorting the points from the order `order` (a permutation of the
    /// indices).
    fn build_from(points: &[[f64; 2]], masses: &[f64], order: impl Iterator<Item = u32>) -> QuadTree {
        assert_eq!(points.len(), masses.len(), "one mass per point");
        assert!(points.len() <= u32::MAX as usize, "at most u32::MAX points");
        let mut items: Vec<Item> =
            order.map(|i| Item { p: points[i as usize], m: masses[i as usize], index: i }).collect();
        let mut tree = QuadTree { cells: Vec::new(), points: Vec::new(), masses: Vec::new(), order: Vec::new() };
        if !items.is_empty() {
            tree.split(&mut items, 0, 0);
        }
        tree.points = items.iter().map(|it| it.p).collect();
        tree.masses = items.iter().map(|it| it.m).collect();
        tree.order = items.iter().map(|it| it.index).collect();
        tree
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// Builds the subtree over `items` (points `offset..offset + items.len()` in tree order) and
    /// returns its cell's index.
    fn split(&mut self, items: &mut [Item], offset: usize, depth: u32) -> usize {
        let me = self.cells.len();
        self.cells.push(Cell { com: [0.0; 2], mass: 0.0, size2: 0.0, next: 0, start: offset as u32 });
        let (lo, hi) = bounding_box(items);
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let (mass, moment) = if items.len() <= LEAF_CAPACITY || extent == 0.0 || depth == MAX_DEPTH {
            // The canonical order: the sums below do not depend on the order sorted from.
            items.sort_unstable_by_key(|it| it.index);
            items.iter().fold((0.0, [0.0; 2]), |(m, s), it| (m + it.m, [s[0] + it.m * it.p[0], s[1] + it.m * it.p[1]]))
        } else {
            // Quadrants of the square of side `extent` at the bounding box's lower corner.
            let mid = [lo[0] + 0.5 * extent, lo[1] + 0.5 * extent];
            let below = partition(items, |it| it.p[1] < mid[1]);
            let (south, north) = items.split_at_mut(below);
            let sw = partition(south, |it| it.p[0] < mid[0]);
            let nw = partition(north, |it| it.p[0] < mid[0]);
            let (south_west, south_east) = south.split_at_mut(sw);
            let (north_west, north_east) = north.split_at_mut(nw);
            let mut mass = 0.0;
            let mut moment = [0.0; 2];
            let mut child_offset = offset;
            for quadrant in [south_west, south_east, north_west, north_east] {
                if quadrant.is_empty() {
                    continue;
                }
                let len = quadrant.len();
                let c = self.split(quadrant, child_offset, depth + 1);
                let cell = &self.cells[c];
                mass += cell.mass;
                moment[0] += cell.mass * cell.com[0];
                moment[1] += cell.mass * cell.com[1];
                child_offset += len;
            }
            (mass, moment)
        };
        let com = if mass > 0.0 {
            [moment[0] / mass, moment[1] / mass]
        } else {
            [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])]
        };
        let reach2 = items.iter().map(|it| (it.p[0] - com[0]).powi(2) + (it.p[1] - com[1]).powi(2)).fold(0.0, f64::max);
        let next = self.cells.len() as u32;
        let cell = &mut self.cells[me];
        cell.com = com;
        cell.mass = mass;
        cell.size2 = 4.0 * reach2;
        cell.next = next;
        me
    }

    /// The Barnes-Hut repulsion on a point at `p` with mass `mass`:
    /// `k_r * mass * sum_j mass_j * (p - p_j) / |p - p_j|^2`, i.e. a force of magnitude
    /// `k_r * mass * mass_j / d` away from every other point. A cell whose size is below
    /// `theta` times its centre of mass's distance counts as one point there (Gephi's
    /// criterion `d * theta > size`); `theta = 0` gives the exact sum. Points at `p` itself
    /// (the point's own entry, coincident points) exert no force.
    pub fn repulsion(&self, p: [f64; 2], mass: f64, k_r: f64, theta: f64) -> [f64; 2] {
        let theta2 = theta * theta;
        let mut f = [0.0f64; 2];
        let mut c = 0usize;
        while c < self.cells.len() {
            let cell = &self.cells[c];
            let dx = p[0] - cell.com[0];
            let dy = p[1] - cell.com[1];
            let d2 = dx * dx + dy * dy;
            let leaf = cell.next as usize == c + 1;
            if cell.size2 < theta2 * d2 {
                let s = cell.mass / d2;
                f[0] += dx * s;
                f[1] += dy * s;
                c = cell.next as usize;
            } else if leaf {
                // A leaf of coincident points at `p` contributes nothing: skip its loop.
                if cell.size2 > 0.0 || d2 > 0.0 {
                    let end = self.cells.get(c + 1).map_or(self.points.len(), |next| next.start as usize);
                    let start = cell.start as usize;
                    for (q, &m) in self.points[start..end].iter().zip(&self.masses[start..end]) {
                        let (ex, ey) = (p[0] - q[0], p[1] - q[1]);
                        let e2 = ex * ex + ey * ey;
                        if e2 > 0.0 {
                            let s = m / e2;
                            f[0] += ex * s;
                            f[1] += ey * s;
                        }
                    }
                }
                c += 1;
            } else {
                c += 1;
            }
        }
        let scale = k_r * mass;
        [scale * f[0], scale * f[1]]
    }

    /// [`QuadTree::repulsion`] on every point with its own mass, indexed as the input points.
    /// Computed in parallel in tree order (neighbouring queries walk the same cells), each
    /// point's sum independent of the others.
    pub fn repulsion_all(&self, k_r: f64, theta: f64) -> Vec<[f64; 2]> {
        let in_tree_order: Vec<[f64; 2]> =
            self.points.par_iter().zip(&self.masses).map(|(&p, &m)| self.repulsion(p, m, k_r, theta)).collect();
        let mut out = vec![[0.0; 2]; in_tree_order.len()];
        for (&i, f) in self.order.iter().zip(in_tree_order) {
            out[i as usize] = f;
        }
        out
    }
}

/// A point being sorted into the tree, carried with its mass and input index (so partitions
/// move contiguous memory, not indices into it).
#[derive(Debug, Clone, Copy)]
struct Item {
    p: [f64; 2],
    m: f64,
    index: u32,
}

/// The smallest box holding the items' points (lower and upper corners).
fn bounding_box(items: &[Item]) -> ([f64; 2], [f64; 2]) {
    items.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), it| {
        ([lo[0].min(it.p[0]), lo[1].min(it.p[1])], [hi[0].max(it.p[0]), hi[1].max(it.p[1])])
    })
}

/// Moves the items satisfying `pred` to the front (in a fixed, input-determined order) and
/// returns how many there are.
fn partition(v: &mut [Item], pred: impl Fn(&Item) -> bool) -> usize {
    // Branch-free Lomuto: `v[..k]` satisfy `pred`, `v[k..i]` do not; every step swaps and
    // advances `k` by the predicate (its outcome is unpredictable in a fresh tree).
    let mut k = 0;
    for i in 0..v.len() {
        let keep = pred(&v[i]);
        v.swap(i, k);
        k += usize::from(keep);
    }
    k
}
