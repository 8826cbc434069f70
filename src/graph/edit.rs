//! Editing is the modelling tool: a variant such as `soldier/wounded` is a
//! graph derived from a base by disabling what that character cannot do.
//! Every edit removes edges and re-prunes, so a derived graph only ever
//! loses what was disabled (and what that cut off).

use super::model::{Edge, MotionGraph};
use super::prune::{keep_connected, retain_edges};

/// One way of disabling edges.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// Edges showing this behavior.
    DisableBehavior(String),
    /// Edges whose root moves faster than this, m/s.
    MaxSpeed(f64),
    /// Edges turning faster than this, rad/s.
    MaxTurnRate(f64),
    /// Edges by id.
    DisableEdges(Vec<u32>),
}

/// Why an edit cannot apply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EditError {
    #[error("unknown behavior {name:?}; the graph has {available:?}")]
    UnknownBehavior { name: String, available: Vec<String> },
    #[error("invalid limit {field}: {value} (must be finite and positive)")]
    InvalidLimit { field: &'static str, value: f64 },
    #[error("no edge with id {0}")]
    UnknownEdge(u32),
    /// The edits disabled everything: a graph with no edges can do
    /// nothing, so no map or query could use it.
    #[error("{class} has no edges left after its edits ({edits}): loosen or drop them")]
    Emptied { class: String, edits: String },
}

impl std::fmt::Display for Edit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Edit::DisableBehavior(b) => write!(f, "disable behavior {b:?}"),
            Edit::MaxSpeed(v) => write!(f, "max speed {v} m/s"),
            Edit::MaxTurnRate(v) => write!(f, "max turn rate {v} rad/s"),
            Edit::DisableEdges(ids) => write!(f, "disable {} edges by id", ids.len()),
        }
    }
}

impl Edit {
    /// Whether this edit disables `edge`.
    fn disables(&self, edge: &Edge, behavior: Option<usize>) -> bool {
        match self {
            Edit::DisableBehavior(_) => behavior.is_some_and(|b| edge.has_label(b)),
            Edit::MaxSpeed(limit) => edge.max_speed > *limit,
            Edit::MaxTurnRate(limit) => edge.turn_rate > *limit,
            Edit::DisableEdges(ids) => ids.contains(&edge.id),
        }
    }

    fn check(&self, graph: &MotionGraph) -> Result<Option<usize>, EditError> {
        match self {
            Edit::DisableBehavior(name) => {
                graph.behavior_index(name).map(Some).ok_or_else(|| EditError::UnknownBehavior {
                    name: name.clone(),
                    available: graph.behaviors.clone(),
                })
            }
            Edit::MaxSpeed(v) | Edit::MaxTurnRate(v) if !(v.is_finite() && *v > 0.0) => {
                let field =
                    if matches!(self, Edit::MaxSpeed(_)) { "max_speed" } else { "max_turn_rate" };
                Err(EditError::InvalidLimit { field, value: *v })
            }
            Edit::DisableEdges(ids) => {
                match ids.iter().find(|id| !graph.edges.iter().any(|e| e.id == **id)) {
                    Some(id) => Err(EditError::UnknownEdge(*id)),
                    None => Ok(None),
                }
            }
            _ => Ok(None),
        }
    }
}

/// A graph derived from `base` by `edits`, named `class`.
///
/// # Errors
/// An edit that names what `base` lacks or a limit that is no number
/// above zero; [`EditError::Emptied`] when nothing is left.
pub fn derive(base: &MotionGraph, class: &str, edits: &[Edit]) -> Result<MotionGraph, EditError> {
    let mut keep = vec![true; base.edges.len()];
    for edit in edits {
        let behavior = edit.check(base)?;
        for (flag, edge) in keep.iter_mut().zip(&base.edges) {
            if edit.disables(edge, behavior) {
                *flag = false;
            }
        }
    }
    let mut graph = keep_connected(retain_edges(base.clone(), &keep));
    if graph.edges.is_empty() {
        let edits: Vec<String> = edits.iter().map(ToString::to_string).collect();
        return Err(EditError::Emptied { class: class.to_string(), edits: edits.join(", ") });
    }
    graph.class = class.to_string();
    Ok(graph)
}
