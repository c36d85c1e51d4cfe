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
    let mut n_comp = 0u32;
    for root in 0..n {
        if comp[root] != u32::MAX {
            continue;
        }
        comp[root] = n_comp;
        // (weight bits, Reverse(node), parent): weights are in [0, 1] so bit order = value order.
        let mut heap: BinaryHeap<(u64, Reverse<u32>, u32)> = BinaryHeap::new();
        let push = |heap: &mut BinaryHeap<_>, from: usize, comp: &Vec<u32>| {
            for &j in adjacency[from].as_ref() {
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
            let d = dot(&axes[parent as usize], &axes[j]);
            flip[j] = flip[parent as usize] ^ (d < 0.0);
            push(&mut heap, j, &comp);
        }
        n_comp += 1;
    }
    (flip, comp)
}

#[cfg(test)]
mod tests {
    use super::*;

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
