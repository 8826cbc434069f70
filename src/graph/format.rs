//! A versioned, compact, deterministic byte format for built graphs: an
//! 8-byte magic, a little-endian format version, then the graph in postcard
//! (varints, fields in declaration order, no maps, so equal graphs give
//! equal bytes). Loading checks the structure, so a damaged or hostile file
//! is an error, never a panic downstream.
//!
//! Version 2 follows the body with the build's settings that change what
//! the graph is ([`Settings`]: whether its clips came with their mirrors);
//! version 3 with its endurance too. Each graph is written in the oldest
//! version that holds it: one whose settings are the defaults is still
//! version 1, byte for byte as before mirrors, and a mirrored graph that
//! does not tire is version 2 as before endurance, so their digests, and
//! the key of every map of them, stay what they were.

use super::endurance::Endurance;
use super::model::MotionGraph;
use crate::digest::Digest;

const MAGIC: &[u8; 8] = b"MCGRAPH\0";

/// The newest version this build writes and reads (it reads 1 and 2 too).
pub const FORMAT_VERSION: u32 = 3;

/// The version whose settings are only [`Settings::mirror`].
const MIRROR_VERSION: u32 = 2;

/// The version of a graph with default [`Settings`], and of every graph
/// before them.
const PLAIN_VERSION: u32 = 1;

/// What versions 2 and 3 add after the graph: the build settings that a
/// graph's own fields do not show. Version 2 stops after `mirror`.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct Settings {
    mirror: bool,
    endurance: Option<Endurance>,
}

/// Why bytes are not a graph.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FormatError {
    #[error("not a motioncost graph (bad magic)")]
    BadMagic,
    #[error("graph format version {0} is not supported (this build reads 1 to {FORMAT_VERSION})")]
    Version(u32),
    #[error("corrupt graph: {0}")]
    Corrupt(String),
}

/// Serializes a graph.
#[must_use]
pub fn to_bytes(graph: &MotionGraph) -> Vec<u8> {
    let settings = Settings { mirror: graph.mirror, endurance: graph.endurance };
    let version = match settings {
        Settings { mirror: false, endurance: None } => PLAIN_VERSION,
        Settings { endurance: None, .. } => MIRROR_VERSION,
        Settings { endurance: Some(_), .. } => FORMAT_VERSION,
    };
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&version.to_le_bytes());
    // Serializing plain structs of numbers, strings and vecs cannot fail.
    out.extend(postcard::to_allocvec(graph).unwrap_or_default());
    match version {
        PLAIN_VERSION => {}
        MIRROR_VERSION => out.extend(postcard::to_allocvec(&graph.mirror).unwrap_or_default()),
        _ => out.extend(postcard::to_allocvec(&settings).unwrap_or_default()),
    }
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
    let corrupt = |e: postcard::Error| FormatError::Corrupt(e.to_string());
    let graph = match version {
        PLAIN_VERSION => postcard::from_bytes::<MotionGraph>(body).map_err(corrupt)?,
        MIRROR_VERSION | FORMAT_VERSION => {
            let (mut graph, rest) =
                postcard::take_from_bytes::<MotionGraph>(body).map_err(corrupt)?;
            let (settings, rest) = if version == MIRROR_VERSION {
                let (mirror, rest) = postcard::take_from_bytes::<bool>(rest).map_err(corrupt)?;
                (Settings { mirror, endurance: None }, rest)
            } else {
                postcard::take_from_bytes::<Settings>(rest).map_err(corrupt)?
            };
            if !rest.is_empty() {
                return Err(FormatError::Corrupt(format!("{} bytes after the graph", rest.len())));
            }
            if let Some(Err(bad)) = settings.endurance.as_ref().map(Endurance::validate) {
                return Err(FormatError::Corrupt(bad.to_string()));
            }
            graph.mirror = settings.mirror;
            graph.endurance = settings.endurance;
            graph
        }
        _ => return Err(FormatError::Version(version)),
    };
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

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(mirror: bool) -> MotionGraph {
        MotionGraph {
            class: "c".into(),
            fps: 30.0,
            window: 10,
            behaviors: vec!["walk".into()],
            clips: Vec::new(),
            nodes: Vec::new(),
            edges: Vec::new(),
            mirror,
            endurance: None,
        }
    }

    #[test]
    fn a_graph_without_mirrors_keeps_version_1() {
        let bytes = to_bytes(&graph(false));
        assert_eq!(bytes[8..12], 1u32.to_le_bytes());
        let mut before = MAGIC.to_vec();
        before.extend_from_slice(&1u32.to_le_bytes());
        before.extend(postcard::to_allocvec(&graph(false)).unwrap());
        assert_eq!(bytes, before, "the bytes graphs had before mirrors");
        assert!(!from_bytes(&bytes).unwrap().mirror);
    }

    #[test]
    fn mirror_travels_in_version_2() {
        let bytes = to_bytes(&graph(true));
        assert_eq!(bytes[8..12], 2u32.to_le_bytes());
        assert_eq!(from_bytes(&bytes).unwrap(), graph(true));
        assert_ne!(graph(true).digest(), graph(false).digest());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(from_bytes(&longer), Err(FormatError::Corrupt(_))));
        assert!(matches!(from_bytes(&bytes[..bytes.len() - 1]), Err(FormatError::Corrupt(_))));
    }

    #[test]
    fn endurance_travels_in_version_3_and_leaves_version_2_as_it_was() {
        let mirrored = to_bytes(&graph(true));
        let mut before = MAGIC.to_vec();
        before.extend_from_slice(&2u32.to_le_bytes());
        before.extend(postcard::to_allocvec(&graph(true)).unwrap());
        before.push(1);
        assert_eq!(mirrored, before, "the bytes mirrored graphs had before endurance");
        for mirror in [false, true] {
            let tiring = MotionGraph { endurance: Some(Endurance::SOLDIER), ..graph(mirror) };
            let bytes = to_bytes(&tiring);
            assert_eq!(bytes[8..12], 3u32.to_le_bytes());
            assert_eq!(from_bytes(&bytes).unwrap(), tiring);
            assert_ne!(tiring.digest(), graph(mirror).digest());
        }
        let bad = Endurance { reserve_m: -1.0, ..Endurance::SOLDIER };
        let bytes = to_bytes(&MotionGraph { endurance: Some(bad), ..graph(false) });
        let e = from_bytes(&bytes).unwrap_err();
        assert!(e.to_string().contains("endurance.reserve_m"), "{e}");
    }
}
