//! Agent classes into graphs: a class's clips, read back from the store,
//! parsed again; its graph built; and each variant's graph derived from
//! it. All of it is CPU work on the library's types: the engine fetches
//! the inputs from the store first and runs this on the pool.

use super::error::{ServiceError, ServiceResult};
use super::upload::{self, Parsed, Upload};
use crate::control::Control;
use crate::digest::Digest;
use crate::graph::build::{BuildParams, BuildReport, prepare};
use crate::graph::distance::Threshold;
use crate::graph::edit::{Edit, derive};
use crate::graph::incremental::{BuildCache, Increment, build_cached};
use crate::graph::{MotionGraph, format};
use crate::mocap::{Clip, Limits};
use crate::store::{
    ClassRecord, ClipRecord, EditRecord, GraphCacheRecord, GraphRecord, StoreError,
    ThresholdSetting,
};

/// One graph of a class: its own (variant `""`) or a variant's.
pub struct LoadedGraph {
    pub variant: String,
    pub graph: MotionGraph,
    pub digest: Digest,
}

/// A built class version: its graphs and the build's report.
pub struct BuiltClass {
    pub name: String,
    pub version: u64,
    pub report: BuildReport,
    /// The class's own graph first, then each variant's.
    pub graphs: Vec<LoadedGraph>,
    /// How its build went about it, when this server ran the build.
    pub increment: Option<Increment>,
}

impl BuiltClass {
    /// The graph of `variant` (`""` for the class's own).
    ///
    /// # Errors
    /// NOT_FOUND naming `class/variant`.
    pub fn graph(&self, variant: &str) -> ServiceResult<usize> {
        self.graphs.iter().position(|g| g.variant == variant).ok_or_else(|| {
            ServiceError::NotFound { what: "variant", name: format!("{}/{variant}", self.name) }
        })
    }
}

/// A stored clip as the store gave it back: its record, its bytes and,
/// for an AMC, its skeleton's bytes.
pub struct StoredClip {
    pub record: ClipRecord,
    pub bytes: Vec<u8>,
    pub skeleton: Option<Vec<u8>>,
    /// The labels the class gives it.
    pub labels: Vec<String>,
}

impl StoredClip {
    /// The clip parsed again, under the rules of this reader.
    ///
    /// # Errors
    /// The parser's error, or INVALID_ARGUMENT for a skeleton.
    pub fn parse(&self, limits: &Limits) -> ServiceResult<Clip> {
        let upload = Upload::of_record(&self.record);
        match upload::parse(&upload, &self.bytes, self.skeleton.as_deref(), limits)? {
            Parsed::Clip(clip) => Ok(*clip),
            Parsed::Skeleton(_) => Err(ServiceError::invalid(
                "class.clips",
                format!("clip {} is a skeleton (ASF), not motion", self.record.id),
            )),
        }
    }
}

/// The build parameters of a class definition.
#[must_use]
pub fn params(record: &ClassRecord) -> BuildParams {
    let d = &record.definition;
    BuildParams {
        class: d.name.clone(),
        fps: d.build.fps,
        window: d.build.window as usize,
        threshold: match d.build.threshold {
            ThresholdSetting::Percentile(p) => Threshold::Percentile(p),
            ThresholdSetting::Absolute(m2) => Threshold::Absolute(m2),
        },
        mirror: d.build.mirror,
        endurance: d.build.endurance,
        ..BuildParams::default()
    }
}

/// Builds a class version from its parsed clips (with the labels the class
/// gives each), starting from `cache` (the class's last build's) when it
/// fits: see [`crate::graph::incremental`]. Returns the graph to store and
/// the cache for the next build.
///
/// # Errors
/// The build's error, or a variant its edits leave empty.
pub fn build_class(
    record: &ClassRecord,
    clips: &[(Clip, Vec<String>)],
    cache: Option<&BuildCache>,
    control: &Control,
) -> ServiceResult<(BuiltClass, GraphRecord, GraphCacheRecord)> {
    let params = params(record).validate().map_err(crate::Error::from)?;
    let (prepared, behaviors) = prepare(clips, &params).map_err(crate::Error::from)?;
    let built =
        build_cached(&prepared, behaviors, &params, cache, control).map_err(crate::Error::from)?;
    let (class, version) = (record.definition.name.clone(), record.version);
    let reader_version = crate::mocap::READER_VERSION;
    let stored = GraphRecord {
        class: class.clone(),
        version,
        graph: format::to_bytes(&built.graph),
        report: built.report.clone(),
        reader_version,
    };
    let cache = GraphCacheRecord { class, version, reader_version, cache: built.cache.to_bytes() };
    let mut class = with_variants(record, built.graph, built.report)?;
    class.increment = Some(built.increment);
    Ok((class, stored, cache))
}

/// A built class read back from its stored graph.
///
/// # Errors
/// INTERNAL naming the table and key when the graph no longer reads (data
/// loss, not a bad request), or a variant its edits leave empty.
pub fn load_class(record: &ClassRecord, stored: GraphRecord) -> ServiceResult<BuiltClass> {
    let graph = format::from_bytes(&stored.graph).map_err(|e| {
        ServiceError::from(StoreError::Corrupt {
            table: "graphs",
            key: format!("{} v{}", stored.class, stored.version),
            reason: format!("graph: {e}"),
        })
    })?;
    with_variants(record, graph, stored.report)
}

fn with_variants(
    record: &ClassRecord,
    graph: MotionGraph,
    report: BuildReport,
) -> ServiceResult<BuiltClass> {
    let name = record.definition.name.clone();
    let mut graphs = Vec::with_capacity(1 + record.definition.variants.len());
    for variant in &record.definition.variants {
        let edits: Vec<Edit> = variant.edits.iter().map(edit).collect();
        let derived = derive(&graph, &format!("{name}/{}", variant.name), &edits)
            .map_err(crate::Error::from)?;
        graphs.push(LoadedGraph {
            variant: variant.name.clone(),
            digest: derived.digest(),
            graph: derived,
        });
    }
    graphs.insert(0, LoadedGraph { variant: String::new(), digest: graph.digest(), graph });
    Ok(BuiltClass { name, version: record.version, report, graphs, increment: None })
}

/// A stored edit as the library's.
#[must_use]
pub fn edit(e: &EditRecord) -> Edit {
    match e {
        EditRecord::DisableBehavior(b) => Edit::DisableBehavior(b.clone()),
        EditRecord::MaxSpeed(v) => Edit::MaxSpeed(*v),
        EditRecord::MaxTurnRate(v) => Edit::MaxTurnRate(*v),
        EditRecord::DisableEdges(ids) => Edit::DisableEdges(ids.clone()),
    }
}
