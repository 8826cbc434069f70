//! A versioned, compact, deterministic byte format for built graphs: an
//! 8-byte magic, a little-endian format version, then the graph in postcard
//! (varints, fields in declaration order, no maps, so equal graphs give
//! equal bytes). Loading checks the structure, so a damaged or hostile file
//! is an error, never a panic downstream.

use super::model::MotionGraph;
use crate::digest::Digest;

const MAGIC: &[u8; 8] = b"MCGRAPH\0";

/// The version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Why bytes are not a graph.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FormatError {
    #[error("not a motioncost graph (bad magic)")]
    BadMagic,
    #[error("graph format version {0} is not supported (this build reads {FORMAT_VERSION})")]
    Version(u32),
    #[error("corrupt graph: {0}")]
    Corrupt(String),
}

/// Serializes a graph.
#[must_use]
pub fn to_bytes(graph: &MotionGraph) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    // Serializing plain structs of numbers, strings and vecs cannot fail.
    out.extend(postcard::to_allocvec(graph).unwrap_or_default());
    out
}

impl MotionGraph {
    /// The digest of the graph's bytes: equal graphs, equal digests.
    #[must_use]
    pub fn digest(&self) -> Digest {
        Digest::of(&to_bytes(self))
    }
}

/// Reads a graph and checks it is well formed.
pub fn from_bytes(bytes: &[u8]) -> Result<MotionGraph, FormatError> {
    let rest = bytes.strip_prefix(MAGIC.as_slice()).ok_or(FormatError::BadMagic)?;
    let (version, body) = rest.split_at_checked(4).ok_or(FormatError::BadMagic)?;
    let version = u32::from_le_bytes(version.try_into().map_err(|_| FormatError::BadMagic)?);
    if version != FORMAT_VERSION {
        return Err(FormatError::Version(version));
    }
    let graph: MotionGraph =
        postcard::from_bytes(body).map_err(|e| FormatError::Corrupt(e.to_string()))?;
    check(&graph).map_err(FormatError::Corrupt)?;
    Ok(graph)
}

fn check(graph: &MotionGraph) -> Result<(), String> {
    if !(graph.fps.is_finite() && graph.fps > 0.0) {
        return Err(format!("fps {} is not positive", graph.fps));
    }
    if graph.behaviors.len() > 64 {
        return Err("more than 64 behaviors".into());
    }
    for (i, node) in graph.nodes.iter().enumerate() {
        let Some(clip) = graph.clips.get(node.clip as usize) else {
            return Err(format!("node {i} names clip {} of {}", node.clip, graph.clips.len()));
        };
        if node.frame as usize >= clip.frames {
            return Err(format!("node {i} frame {} is past clip {:?}", node.frame, clip.name));
        }
    }
    let n = graph.nodes.len() as u32;
    for e in &graph.edges {
        if e.from >= n || e.to >= n {
            return Err(format!("edge {} joins missing nodes", e.id));
        }
        if e.path.len() != e.frames as usize + 1 || e.frames == 0 {
            return Err(format!(
                "edge {} has {} path poses for {} frames",
                e.id,
                e.path.len(),
                e.frames
            ));
        }
        let finite =
            |p: &super::GroundPose| p.x.is_finite() && p.y.is_finite() && p.heading.is_finite();
        if !e.path.iter().all(finite)
            || !finite(&e.delta)
            || !e.max_speed.is_finite()
            || !e.turn_rate.is_finite()
        {
            return Err(format!("edge {} has non-finite motion", e.id));
        }
    }
    Ok(())
}
