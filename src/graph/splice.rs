//! Splicing out pass-through nodes: a node with one way in and one way out
//! is no choice at all, so the edges through it can be played as one.
//! Unrolling then has fewer places to merge arrivals (the exact search's
//! states scale with nodes) and the same walks: at such a node a random
//! walk had exactly one edge to take.

use super::model::{Edge, EdgeKind, MotionGraph};
use super::prune::retain_edges;

/// `graph` with every node that has exactly one in-edge and one out-edge
/// (neither a self-loop, both with the same labels) spliced out: the two
/// edges become one, path and frames concatenated. A cycle of such nodes
/// keeps one node, with a self-loop. The first edge's id is kept.
///
/// # Complexity
/// O(nodes + edges + frames of spliced paths).
#[must_use]
pub fn splice_pass_through(mut graph: MotionGraph) -> MotionGraph {
    let n = graph.nodes.len();
    let mut alive = vec![true; graph.edges.len()];
    let (mut ins, mut outs) = (vec![Vec::new(); n], vec![Vec::new(); n]);
    for (i, e) in graph.edges.iter().enumerate() {
        outs[e.from as usize].push(i);
        ins[e.to as usize].push(i);
    }
    for v in 0..n {
        let (&[a], &[b]) = (ins[v].as_slice(), outs[v].as_slice()) else { continue };
        let (first, second) = (&graph.edges[a], &graph.edges[b]);
        if a == b || first.labels != second.labels {
            continue;
        }
        let joined = join(first, second);
        let (from, to) = (joined.from as usize, joined.to as usize);
        graph.edges[a] = joined;
        alive[b] = false;
        // `a` now ends where `b` did: move it into `b`'s place at `to`.
        outs[v].clear();
        ins[v].clear();
        for slot in ins[to].iter_mut().filter(|s| **s == b) {
            *slot = a;
        }
        debug_assert!(outs[from].contains(&a));
    }
    retain_edges(graph, &alive)
}

/// `first` then `second`, as one edge.
fn join(first: &Edge, second: &Edge) -> Edge {
    let start = first.delta;
    let mut path = first.path.clone();
    path.extend(second.path[1..].iter().map(|p| start.compose(*p)));
    let kind = match (first.kind, second.kind) {
        (EdgeKind::Clip, EdgeKind::Clip) => EdgeKind::Clip,
        (EdgeKind::Transition { distance: a }, EdgeKind::Transition { distance: b }) => {
            EdgeKind::Transition { distance: a.max(b) }
        }
        (EdgeKind::Transition { distance }, _) | (_, EdgeKind::Transition { distance }) => {
            EdgeKind::Transition { distance }
        }
    };
    Edge {
        id: first.id,
        from: first.from,
        to: second.to,
        kind,
        frames: first.frames + second.frames,
        delta: start.compose(second.delta),
        path,
        max_speed: first.max_speed.max(second.max_speed),
        turn_rate: first.turn_rate.max(second.turn_rate),
        labels: first.labels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{ClipInfo, GroundPose, Node};

    fn edge(id: u32, from: u32, to: u32, step: f64, turn: f64) -> Edge {
        let path: Vec<GroundPose> =
            (0..=3).map(|k| GroundPose::new(step * k as f64, 0.0, turn * k as f64)).collect();
        Edge {
            id,
            from,
            to,
            kind: EdgeKind::Clip,
            frames: 3,
            delta: path[3],
            path,
            max_speed: step * 30.0,
            turn_rate: turn * 30.0,
            labels: 1,
        }
    }

    fn graph(edges: Vec<Edge>, nodes: usize) -> MotionGraph {
        MotionGraph {
            mirror: false,
            endurance: None,
            class: "t".into(),
            fps: 30.0,
            window: 2,
            behaviors: vec!["walk".into()],
            clips: vec![ClipInfo { name: "c".into(), frames: 100 }],
            nodes: (0..nodes as u32).map(|frame| Node { clip: 0, frame }).collect(),
            edges,
        }
    }

    #[test]
    fn chains_become_one_edge_and_branches_stay() {
        // 0 → 1 → 2 → 0 and 0 → 0: node 0 branches, 1 and 2 pass through.
        let g = graph(
            vec![
                edge(0, 0, 1, 0.1, 0.0),
                edge(1, 1, 2, 0.1, 0.1),
                edge(2, 2, 0, 0.2, 0.0),
                edge(3, 0, 0, 0.1, 0.0),
            ],
            3,
        );
        let s = splice_pass_through(g.clone());
        assert_eq!(s.nodes.len(), 1);
        assert_eq!(s.edges.len(), 2);
        let long = s.edges.iter().find(|e| e.id == 0).unwrap();
        assert_eq!(long.frames, 9);
        assert_eq!(long.path.len(), 10);
        // The spliced path is the chain's: compose the three deltas.
        let expected = g.edges[0].delta.compose(g.edges[1].delta).compose(g.edges[2].delta);
        let end = long.path[9];
        assert!((end.x - expected.x).abs() < 1e-12 && (end.y - expected.y).abs() < 1e-12);
        assert_eq!(long.delta, end);
        assert!((long.max_speed - 6.0).abs() < 1e-12);
    }

    #[test]
    fn a_pure_cycle_keeps_one_node_with_a_self_loop() {
        let g = graph(
            vec![edge(0, 0, 1, 0.1, 0.0), edge(1, 1, 2, 0.1, 0.0), edge(2, 2, 0, 0.1, 0.0)],
            3,
        );
        let s = splice_pass_through(g);
        assert_eq!(s.nodes.len(), 1);
        assert_eq!(s.edges.len(), 1);
        assert_eq!((s.edges[0].from, s.edges[0].to, s.edges[0].frames), (0, 0, 9));
    }

    #[test]
    fn different_labels_are_not_spliced() {
        let mut second = edge(1, 1, 0, 0.1, 0.0);
        second.labels = 3;
        let g = graph(vec![edge(0, 0, 1, 0.1, 0.0), second], 2);
        assert_eq!(splice_pass_through(g).edges.len(), 2);
    }
}
