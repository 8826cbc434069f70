//! Pruning dead ends: keeping the largest strongly connected component
//! (Tarjan, via petgraph), of the whole graph and of each behavior's
//! subgraph, so that a character can keep moving from anywhere it can be.

use petgraph::algo::tarjan_scc;
use petgraph::graph::DiGraph;

use super::model::{Edge, MotionGraph};

/// Nodes of the largest strongly connected component of the subgraph made of
/// the edges `keep` selects (by node count; ties by lowest node index).
#[must_use]
pub fn largest_scc(graph: &MotionGraph, keep: impl Fn(&Edge) -> bool) -> Vec<bool> {
    let mut g = DiGraph::<(), ()>::with_capacity(graph.nodes.len(), graph.edges.len());
    for _ in &graph.nodes {
        g.add_node(());
    }
    for e in graph.edges.iter().filter(|e| keep(e)) {
        g.add_edge(e.from.into(), e.to.into(), ());
    }
    let mut best: Option<Vec<petgraph::graph::NodeIndex>> = None;
    for component in tarjan_scc(&g) {
        // A lone node without a self-loop is not a cycle: nothing to play.
        let cyclic = component.len() > 1
            || graph
                .edges
                .iter()
                .any(|e| keep(e) && e.from == e.to && e.from as usize == component[0].index());
        if !cyclic {
            continue;
        }
        let better = match &best {
            None => true,
            Some(b) => {
                component.len() > b.len()
                    || (component.len() == b.len() && component.iter().min() < b.iter().min())
            }
        };
        if better {
            best = Some(component);
        }
    }
    let mut inside = vec![false; graph.nodes.len()];
    for n in best.into_iter().flatten() {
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
    let overall = largest_scc(&graph, |_| true);
    let per_behavior: Vec<Vec<bool>> =
        (0..graph.behaviors.len()).map(|b| largest_scc(&graph, |e| e.has_label(b))).collect();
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
