//! Shortest paths on the graph (Dijkstra; the graph is sparse and small enough that A*'s
//! heuristic, which needs poses in one frame, is not worth it across runs).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::Graph;

#[derive(PartialEq)]
struct Item(f64, u32);

impl Eq for Item {}

impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Item {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Nodes from `start` to `goal` inclusive, or `None` when the goal cannot be reached.
pub fn shortest_path(g: &Graph, start: usize, goal: usize) -> Option<Vec<u32>> {
    let n = g.len();
    if start >= n || goal >= n {
        return None;
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    dist[start] = 0.0;
    heap.push(Item(0.0, start as u32));
    while let Some(Item(d, u)) = heap.pop() {
        let u = u as usize;
        if u == goal {
            break;
        }
        if d > dist[u] {
            continue;
        }
        for &(v, w) in g.neighbours(u) {
            let nd = d + w as f64;
            if nd < dist[v as usize] {
                dist[v as usize] = nd;
                prev[v as usize] = u as u32;
                heap.push(Item(nd, v));
            }
        }
    }
    if dist[goal].is_infinite() {
        return None;
    }
    let mut path = vec![goal as u32];
    while *path.last().expect("non-empty") as usize != start {
        path.push(prev[*path.last().expect("non-empty") as usize]);
    }
    path.reverse();
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BuildParams, file::RunInput};

    #[test]
    fn path_along_a_route_with_a_shortcut() {
        // A U-turn route: the two legs are close but head opposite ways, so the angular
        // criterion keeps them apart and the path follows the route.
        let mut poses = Vec::new();
        for i in 0..10 {
            poses.push([i as f64, 0.0]);
        }
        for i in (0..10).rev() {
            poses.push([i as f64, 1.5]);
        }
        let n = poses.len();
        let run = RunInput {
            name: "u".into(),
            frames: (0..n as u32).collect(),
            images: vec![String::new(); n],
            poses,
            ..RunInput::default()
        };
        let g = Graph::build(vec![run], BuildParams::default(), None, "").unwrap();
        let p = shortest_path(&g, 0, 19).unwrap();
        assert_eq!(p.first(), Some(&0));
        assert_eq!(p.last(), Some(&19));
        // It must go round the turn: through node 9 or 10.
        assert!(p.contains(&9) || p.contains(&10), "{p:?}");
        assert!(shortest_path(&g, 0, 99).is_none());
    }
}
