//! Pruning dead ends: keeping the largest strongly connected component
//! of the whole graph and of each behavior's subgraph, so that a character
//! can keep moving from anywhere it can be. Each is `O(V + E)`, so pruning
//! is `O(B · (V + E))` for `B` behaviors, the components found in
//! parallel.
//!
//! Components come from petgraph's Kosaraju, not its Tarjan: that one
//! recurses once per node along a path, and a long capture is a chain of
//! hundreds of thousands of nodes, which overflows a thread's stack.

use petgraph::algo::kosaraju_scc;
use petgraph::graph::DiGraph;
use rayon::prelude::*;

use super::model::{Edge, MotionGraph};

/// Nodes of the largest strongly connected component of the subgraph made of
/// the edges `keep` selects: the one whose edges hold the most frames, then
/// the one with the most nodes, then the one with the lowest node index. A
/// lone node is a component only with a self-loop (else there is nothing
/// to play).
///
/// Why frames and not nodes: node counts depend on where clips are cut,
/// and other behaviors' transitions cut a behavior's clips too; frames of
/// motion do not, so a behavior's choice is the one it would make alone.
///
/// # Complexity
/// `O(V + E)`: `keep` runs once per edge.
#[must_use]
pub fn largest_scc(graph: &MotionGraph, keep: impl Fn(&Edge) -> bool) -> Vec<bool> {
    let kept: Vec<bool> = graph.edges.iter().map(&keep).collect();
    let mut g = DiGraph::<(), ()>::with_capacity(graph.nodes.len(), graph.edges.len());
    for _ in &graph.nodes {
        g.add_node(());
    }
    for (e, _) in graph.edges.iter().zip(&kept).filter(|(_, k)| **k) {
        g.add_edge(e.from.into(), e.to.into(), ());
    }
    let components = kosaraju_scc(&g);
    let mut component_of = vec![usize::MAX; graph.nodes.len()];
    for (c, nodes) in components.iter().enumerate() {
        for n in nodes {
            component_of[n.index()] = c;
        }
    }
    // Frames inside each component, and which have a self-loop.
    let mut frames = vec![0u64; components.len()];
    let mut looped = vec![false; components.len()];
    for (e, _) in graph.edges.iter().zip(&kept).filter(|(_, k)| **k) {
        let c = component_of[e.from as usize];
        if c == component_of[e.to as usize] {
            frames[c] += u64::from(e.frames);
            looped[c] |= e.from == e.to;
        }
    }
    let best = components
        .iter()
        .enumerate()
        .filter(|(c, nodes)| nodes.len() > 1 || looped[*c])
        .max_by_key(|(c, nodes)| {
            (frames[*c], nodes.len(), std::cmp::Reverse(nodes.iter().min().map(|n| n.index())))
        });
    let mut inside = vec![false; graph.nodes.len()];
    for n in best.into_iter().flat_map(|(_, nodes)| nodes) {
        inside[n.index()] = true;
    }
    inside
}

/// The graph cut down to the edges that lie in its largest strongly
/// connected component or in the largest one of some behavior's subgraph
/// (a behavior whose clips never connect to the rest keeps its own cycle).
/// Edge ids are kept; nodes are renumbered.
#[must_use]
pub fn keep_connected(graph: MotionGraph) -> MotionGraph {
    // The components are independent of each other: find them in parallel.
    let (overall, per_behavior) = rayon::join(
        || largest_scc(&graph, |_| true),
        || {
            (0..graph.behaviors.len())
                .into_par_iter()
                .map(|b| largest_scc(&graph, |e| e.has_label(b)))
                .collect::<Vec<Vec<bool>>>()
        },
    );
    let keep: Vec<bool> = graph
        .edges
        .iter()
        .map(|e| {
            let (f, t) = (e.from as usize, e.to as usize);
            (overall[f] && overall[t])
                || per_behavior
                    .iter()
                    .enumerate()
                    .any(|(b, inside)| e.has_label(b) && inside[f] && inside[t])
        })
        .collect();
    retain_edges(graph, &keep)
}

/// A behavior's own graph: only edges labelled with it, pruned to their
/// largest strongly connected component. This is what cost maps unroll.
#[must_use]
pub fn restrict_to_behavior(graph: &MotionGraph, behavior: usize) -> MotionGraph {
    let inside = largest_scc(graph, |e| e.has_label(behavior));
    let keep: Vec<bool> = graph
        .edges
        .iter()
        .map(|e| e.has_label(behavior) && inside[e.from as usize] && inside[e.to as usize])
        .collect();
    retain_edges(graph.clone(), &keep)
}

/// Keeps the edges flagged in `keep` and the nodes they touch.
#[must_use]
pub fn retain_edges(mut graph: MotionGraph, keep: &[bool]) -> MotionGraph {
    let mut used = vec![false; graph.nodes.len()];
    for (e, _) in graph.edges.iter().zip(keep).filter(|(_, k)| **k) {
        used[e.from as usize] = true;
        used[e.to as usize] = true;
    }
    let mut renumber = vec![u32::MAX; graph.nodes.len()];
    let mut nodes = Vec::new();
    for (i, node) in graph.nodes.iter().enumerate() {
        if used[i] {
            renumber[i] = nodes.len() as u32;
            nodes.push(*node);
        }
    }
    let mut flags = keep.iter();
    graph.edges.retain(|_| *flags.next().unwrap_or(&false));
    for e in &mut graph.edges {
        e.from = renumber[e.from as usize];
        e.to = renumber[e.to as usize];
    }
    graph.nodes = nodes;
    graph
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{ClipInfo, EdgeKind, GroundPose, Node};

    fn edge(from: u32, to: u32, frames: u32) -> Edge {
        let path = vec![GroundPose::default(); frames as usize + 1];
        Edge {
            id: 0,
            from,
            to,
            kind: EdgeKind::Clip,
            frames,
            delta: GroundPose::default(),
            path,
            max_speed: 0.0,
            turn_rate: 0.0,
            labels: 1,
        }
    }

    fn graph(nodes: usize, edges: Vec<Edge>) -> MotionGraph {
        let mut edges = edges;
        for (i, e) in edges.iter_mut().enumerate() {
            e.id = i as u32;
        }
        MotionGraph {
            mirror: false,
            endurance: None,
            class: "t".into(),
            fps: 30.0,
            window: 2,
            behaviors: vec!["walk".into()],
            clips: vec![ClipInfo { name: "c".into(), frames: nodes }],
            nodes: (0..nodes as u32).map(|frame| Node { clip: 0, frame }).collect(),
            edges,
        }
    }

    /// A chain of 100k nodes is 100k single-node components; only the
    /// two-node cycle at its end survives. Quadratic pruning would not
    /// finish this in any reasonable time (#issue: O(V·E) self-loop scan).
    #[test]
    fn a_hundred_thousand_lone_nodes_prune_in_linear_time() {
        let n = 100_000u32;
        let mut edges: Vec<Edge> = (0..n - 1).map(|k| edge(k, k + 1, 1)).collect();
        edges.push(edge(n - 1, n - 2, 1));
        let g = graph(n as usize, edges);
        let inside = largest_scc(&g, |_| true);
        let kept: Vec<usize> = (0..n as usize).filter(|&k| inside[k]).collect();
        assert_eq!(kept, vec![n as usize - 2, n as usize - 1]);
        let pruned = keep_connected(g);
        assert_eq!(pruned.nodes.len(), 2);
        assert_eq!(pruned.edges.len(), 2);
    }

    #[test]
    fn the_component_with_most_frames_wins_and_lone_nodes_need_a_self_loop() {
        // 0 → 1 → 2 → 0 holds 3 frames in 3 nodes; 3 ⇄ 4 holds 20 in 2;
        // 5 has a self-loop of 1 frame, 6 none.
        let edges = vec![
            edge(0, 1, 1),
            edge(1, 2, 1),
            edge(2, 0, 1),
            edge(3, 4, 10),
            edge(4, 3, 10),
            edge(5, 5, 1),
            edge(6, 0, 50),
        ];
        let g = graph(7, edges);
        let inside = largest_scc(&g, |_| true);
        assert_eq!(inside, vec![false, false, false, true, true, false, false]);
        // Without the long cycle, the 3-frame cycle beats the self-loop.
        let inside = largest_scc(&g, |e| e.frames < 10);
        assert_eq!(inside, vec![true, true, true, false, false, false, false]);
        // Only the self-loop: a lone node with a cycle of its own.
        let inside = largest_scc(&g, |e| e.from == 5);
        assert_eq!(inside, vec![false, false, false, false, false, true, false]);
        assert!(largest_scc(&g, |e| e.from == 6).iter().all(|k| !k));
    }
}
