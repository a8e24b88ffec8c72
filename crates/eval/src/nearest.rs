//! Exact nearest-neighbour search in 3-D: a balanced k-d tree with bounding-box pruning.
//!
//! Written here instead of using `kiddo` (5.3.3, `ImmutableKdTree`), which on depth-map clouds
//! took ~50 µs per query for points a few metres off the other surface (1.05 s for 20k such
//! queries against 394k points): far too slow for the 1 s budget of one SYNS image. This tree
//! splits at the median of the widest axis (so exact duplicates, common on rendered planes, are
//! harmless), keeps each node's box and visits the nearer child first, pruning any box farther
//! than the best distance so far. Results are exact: the minimum over all points.

/// Points per leaf.
const LEAF_SIZE: usize = 12;

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Leaf: `start..end` in `points`; inner: children at `left`, `left + 1`... see `build`.
    start: u32,
    end: u32,
    /// Index of the left child (right = `left + 1`); 0 for a leaf.
    left: u32,
}

/// A static k-d tree over 3-D points.
#[derive(Debug, Clone)]
pub struct KdTree3 {
    points: Vec<[f64; 3]>,
    nodes: Vec<Node>,
}

fn bounds(pts: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

impl KdTree3 {
    /// Builds the tree (the points are copied and reordered internally).
    pub fn new(points: &[[f64; 3]]) -> Self {
        let mut tree = KdTree3 {
            points: points.to_vec(),
            nodes: Vec::with_capacity(2 * points.len() / LEAF_SIZE + 2),
        };
        let (lo, hi) = bounds(&tree.points);
        tree.nodes.push(Node {
            lo,
            hi,
            start: 0,
            end: points.len() as u32,
            left: 0,
        });
        // Iterative build: split every node that holds more than LEAF_SIZE points.
        let mut i = 0;
        while i < tree.nodes.len() {
            let n = tree.nodes[i];
            let (s, e) = (n.start as usize, n.end as usize);
            if e - s > LEAF_SIZE {
                let axis = (0..3)
                    .max_by(|&a, &b| (n.hi[a] - n.lo[a]).total_cmp(&(n.hi[b] - n.lo[b])))
                    .unwrap_or(0);
                let mid = s + (e - s) / 2;
                tree.points[s..e]
                    .select_nth_unstable_by(mid - s, |p, q| p[axis].total_cmp(&q[axis]));
                let (llo, lhi) = bounds(&tree.points[s..mid]);
                let (rlo, rhi) = bounds(&tree.points[mid..e]);
                let left = tree.nodes.len() as u32;
                tree.nodes.push(Node {
                    lo: llo,
                    hi: lhi,
                    start: s as u32,
                    end: mid as u32,
                    left: 0,
                });
                tree.nodes.push(Node {
                    lo: rlo,
                    hi: rhi,
                    start: mid as u32,
                    end: e as u32,
                    left: 0,
                });
                tree.nodes[i].left = left;
            }
            i += 1;
        }
        tree
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    #[inline]
    fn box_dist2(n: &Node, q: &[f64; 3]) -> f64 {
        let mut d = 0.0;
        for ((&qc, &lo), &hi) in q.iter().zip(&n.lo).zip(&n.hi) {
            let v = if qc < lo {
                lo - qc
            } else if qc > hi {
                qc - hi
            } else {
                0.0
            };
            d += v * v;
        }
        d
    }

    /// Squared distance from `q` to its nearest point (`+inf` for an empty tree). `bound2`, an
    /// upper bound of the answer known beforehand (e.g. the distance to any one point), only
    /// speeds the search up; pass `f64::INFINITY` if there is none.
    pub fn nearest_dist2(&self, q: &[f64; 3], bound2: f64) -> f64 {
        if self.points.is_empty() {
            return f64::INFINITY;
        }
        let mut best = bound2;
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        stack.push((0, Self::box_dist2(&self.nodes[0], q)));
        while let Some((i, d2)) = stack.pop() {
            if d2 > best {
                continue;
            }
            let n = &self.nodes[i as usize];
            if n.left == 0 {
                for p in &self.points[n.start as usize..n.end as usize] {
                    let (a, b, c) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                    let d = a * a + b * b + c * c;
                    if d < best {
                        best = d;
                    }
                }
                continue;
            }
            let (l, r) = (n.left, n.left + 1);
            let dl = Self::box_dist2(&self.nodes[l as usize], q);
            let dr = Self::box_dist2(&self.nodes[r as usize], q);
            // Push the farther child first so the nearer one is searched first.
            if dl <= dr {
                stack.push((r, dr));
                stack.push((l, dl));
            } else {
                stack.push((l, dl));
                stack.push((r, dr));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_brute_force_with_duplicates() {
        let mut st = 99u64;
        let mut rnd = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 40) as f64 / (1u64 << 24) as f64
        };
        // A plane with exact duplicates on two axes plus scattered points.
        let mut pts: Vec<[f64; 3]> = (0..2000)
            .map(|i| [(i % 50) as f64 * 0.1, 2.0, (i / 50) as f64 * 0.1])
            .collect();
        pts.extend((0..500).map(|_| [rnd() * 5.0, rnd() * 4.0, rnd() * 4.0]));
        let tree = KdTree3::new(&pts);
        for _ in 0..300 {
            let q = [rnd() * 6.0 - 0.5, rnd() * 5.0 - 0.5, rnd() * 5.0 - 0.5];
            let brute = pts
                .iter()
                .map(|p| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(tree.nearest_dist2(&q, f64::INFINITY), brute);
        }
    }
}
