//! Consistent orientation across patches. Within a patch every normal has a positive component
//! along the frame's `e3`, so orienting means one sign per patch. Signs are propagated along a
//! maximum spanning tree of the patch graph weighted by `|e3_i . e3_j|` (Hoppe et al. 1992):
//! the most reliable (nearly parallel) neighbours are visited first. Patches are adjacent when one's
//! overlap holds core points of the other.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::geometry::{dot, Vec3};

/// For every patch: whether to flip it, and the index of its connected component.
pub fn propagate<A: AsRef<[u32]>>(axes: &[Vec3], adjacency: &[A]) -> (Vec<bool>, Vec<u32>) {
    let n = axes.len();
    let mut flip = vec![false; n];
    let mut comp = vec![u32::MAX; n];
    // Best pending (weight, parent) per node: an entry that does not beat it could only pop after
    // the node was reached, so it is not pushed (the same tree as pushing every edge).
    let mut pending: Vec<Option<(u64, u32)>> = vec![None; n];
    let mut n_comp = 0u32;
    for root in 0..n {
        if comp[root] != u32::MAX {
            continue;
        }
        comp[root] = n_comp;
        // (weight bits, Reverse(node), parent): weights are in [0, 1] so bit order = value order.
        let mut heap: BinaryHeap<(u64, Reverse<u32>, u32)> = BinaryHeap::new();
        let push = |heap: &mut BinaryHeap<_>,
                    from: usize,
                    comp: &Vec<u32>,
                    pending: &mut Vec<Option<(u64, u32)>>| {
            for &j in adjacency[from].as_ref() {
                if comp[j as usize] == u32::MAX {
                    let w = dot(&axes[from], &axes[j as usize]).abs().min(1.0);
                    let key = (w.to_bits(), from as u32);
                    if pending[j as usize].is_none_or(|b| key > b) {
                        pending[j as usize] = Some(key);
                        heap.push((key.0, Reverse(j), key.1));
                    }
                }
            }
        };
        push(&mut heap, root, &comp, &mut pending);
        while let Some((_, Reverse(j), parent)) = heap.pop() {
            let j = j as usize;
            if comp[j] != u32::MAX {
                continue;
            }
            comp[j] = n_comp;
            let d = dot(&axes[parent as usize], &axes[j]);
            flip[j] = flip[parent as usize] ^ (d < 0.0);
            push(&mut heap, j, &comp, &mut pending);
        }
        n_comp += 1;
    }
    (flip, comp)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lazy Prim traversal that pushes every edge (the previous implementation).
    fn propagate_every_edge(axes: &[Vec3], adjacency: &[Vec<u32>]) -> (Vec<bool>, Vec<u32>) {
        let n = axes.len();
        let (mut flip, mut comp) = (vec![false; n], vec![u32::MAX; n]);
        let mut n_comp = 0u32;
        for root in 0..n {
            if comp[root] != u32::MAX {
                continue;
            }
            comp[root] = n_comp;
            let mut heap: BinaryHeap<(u64, Reverse<u32>, u32)> = BinaryHeap::new();
            let push = |heap: &mut BinaryHeap<_>, from: usize, comp: &Vec<u32>| {
                for &j in &adjacency[from] {
                    if comp[j as usize] == u32::MAX {
                        let w = dot(&axes[from], &axes[j as usize]).abs().min(1.0);
                        heap.push((w.to_bits(), Reverse(j), from as u32));
                    }
                }
            };
            push(&mut heap, root, &comp);
            while let Some((_, Reverse(j), parent)) = heap.pop() {
                let j = j as usize;
                if comp[j] != u32::MAX {
                    continue;
                }
                comp[j] = n_comp;
                flip[j] = flip[parent as usize] ^ (dot(&axes[parent as usize], &axes[j]) < 0.0);
                push(&mut heap, j, &comp);
            }
            n_comp += 1;
        }
        (flip, comp)
    }

    #[test]
    fn skipping_dominated_edges_gives_the_same_tree() {
        let n = 400;
        let mut rnd = crate::geometry::uniform_stream(12345);
        // Quantised axes: many equal weights, so the tie-breaking is exercised too.
        let axes: Vec<Vec3> = (0..n)
            .map(|_| {
                let v = [
                    (rnd() * 4.0).round() - 2.0,
                    (rnd() * 4.0).round() - 2.0,
                    1.0,
                ];
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let sgn = if rnd() < 0.5 { -1.0 } else { 1.0 };
                [sgn * v[0] / l, sgn * v[1] / l, sgn * v[2] / l]
            })
            .collect();
        let mut adj = vec![Vec::new(); n];
        for i in 0..n {
            for _ in 0..3 {
                let j = ((rnd() * 0.2 + i as f64 / n as f64) * n as f64) as usize % n;
                if j != i && i.max(j) < n - 20 {
                    adj[i].push(j as u32);
                    adj[j].push(i as u32);
                }
            }
        }
        for a in adj.iter_mut() {
            a.sort_unstable();
            a.dedup();
        }
        let want = propagate_every_edge(&axes, &adj);
        assert!(want.1.iter().max().unwrap() > &1); // several components
        assert_eq!(propagate(&axes, &adj), want);
    }

    #[test]
    fn chain_gets_consistent_signs() {
        let axes = [
            [0.0, 0.0, 1.0],
            [0.1, 0.0, -1.0],
            [0.2, 0.0, 1.0],
            [1.0, 0.0, 0.0],
        ];
        let adj = vec![vec![1], vec![0, 2], vec![1], vec![]];
        let (flip, comp) = propagate(&axes, &adj);
        assert_eq!(flip, vec![false, true, false, false]);
        assert_eq!(comp, vec![0, 0, 0, 1]);
    }
}
