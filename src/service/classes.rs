//! Agent classes into graphs: a class's clips read back from the store
//! and parsed, its graph built, and each variant's graph derived from it.

use prost::Message;

use super::describe;
use super::error::{ServiceError, ServiceResult};
use super::pb;
use super::upload::{self, Parsed};
use crate::control::Control;
use crate::digest::Digest;
use crate::graph::build::{BuildParams, build, prepare};
use crate::graph::distance::Threshold;
use crate::graph::edit::{Edit, derive};
use crate::graph::{MotionGraph, format};
use crate::mocap::{Clip, Limits};
use crate::store::{ClassRecord, EditRecord, GraphRecord, Store, ThresholdSetting};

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
    pub report: pb::BuildReport,
    /// The class's own graph first, then each variant's.
    pub graphs: Vec<LoadedGraph>,
}

impl BuiltClass {
    pub fn graph(&self, variant: &str) -> ServiceResult<&LoadedGraph> {
        self.graphs.iter().find(|g| g.variant == variant).ok_or_else(|| ServiceError::NotFound {
            what: "variant",
            name: format!("{}/{variant}", self.name),
        })
    }

    /// The GetGraph answer, given the class's current version.
    pub fn describe(&self, class_version: u64) -> pb::Graph {
        pb::Graph {
            class_name: self.name.clone(),
            version: self.version,
            class_version,
            report: Some(self.report.clone()),
            graphs: self
                .graphs
                .iter()
                .map(|g| {
                    let coverage: &[_] =
                        if g.variant.is_empty() { &self.report.behaviors } else { &[] };
                    describe::graph_summary(&g.variant, &g.graph, g.digest, coverage)
                })
                .collect(),
        }
    }
}

/// The build parameters of a class definition.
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
        ..BuildParams::default()
    }
}

/// Builds a class version from its stored clips.
pub fn build_class(
    store: &dyn Store,
    record: &ClassRecord,
    limits: &Limits,
    control: &Control,
) -> ServiceResult<(BuiltClass, GraphRecord)> {
    let params = params(record);
    params.validate().map_err(crate::Error::from)?;
    let mut clips: Vec<(Clip, Vec<String>)> = Vec::with_capacity(record.definition.clips.len());
    for class_clip in &record.definition.clips {
        control.check().map_err(crate::Error::from)?;
        clips.push((read_clip(store, &class_clip.clip_id, limits)?, class_clip.labels.clone()));
    }
    let (prepared, behaviors) = prepare(&clips, &params).map_err(crate::Error::from)?;
    drop(clips);
    let (graph, report) =
        build(&prepared, behaviors, &params, control).map_err(crate::Error::from)?;
    let report = describe::report(&report);
    let stored = GraphRecord {
        class: record.definition.name.clone(),
        version: record.version,
        graph: format::to_bytes(&graph),
        report: report.encode_to_vec(),
        reader_version: crate::mocap::READER_VERSION,
    };
    Ok((with_variants(record, graph, report)?, stored))
}

/// A built class read back from its stored graph.
pub fn load_class(record: &ClassRecord, stored: &GraphRecord) -> ServiceResult<BuiltClass> {
    let graph = format::from_bytes(&stored.graph).map_err(crate::Error::from)?;
    let report = pb::BuildReport::decode(stored.report.as_slice()).map_err(|e| {
        ServiceError::from(crate::store::StoreError::Corrupt {
            table: "graphs",
            key: format!("{} v{}", stored.class, stored.version),
            reason: format!("build report: {e}"),
        })
    })?;
    with_variants(record, graph, report)
}

fn with_variants(
    record: &ClassRecord,
    graph: MotionGraph,
    report: pb::BuildReport,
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
    Ok(BuiltClass { name, version: record.version, report, graphs })
}

pub fn edit(e: &EditRecord) -> Edit {
    match e {
        EditRecord::DisableBehavior(b) => Edit::DisableBehavior(b.clone()),
        EditRecord::MaxSpeed(v) => Edit::MaxSpeed(*v),
        EditRecord::MaxTurnRate(v) => Edit::MaxTurnRate(*v),
        EditRecord::DisableEdges(ids) => Edit::DisableEdges(ids.clone()),
    }
}

/// A stored clip parsed again (with its skeleton, for AMC).
pub fn read_clip(store: &dyn Store, id: &str, limits: &Limits) -> ServiceResult<Clip> {
    let missing = || ServiceError::NotFound { what: "clip", name: id.to_string() };
    let record = store.clip(id)?.ok_or_else(missing)?;
    let bytes = store.clip_bytes(id)?.ok_or_else(missing)?;
    let skeleton =
        match &record.skeleton {
            Some(sid) => Some(store.clip_bytes(sid)?.ok_or_else(|| ServiceError::NotFound {
                what: "skeleton clip",
                name: sid.clone(),
            })?),
            None => None,
        };
    match upload::parse(&upload::header_of(&record), &bytes, skeleton.as_deref(), limits)? {
        Parsed::Clip(clip) => Ok(*clip),
        Parsed::Skeleton(_) => Err(ServiceError::invalid(
            "class.clips",
            format!("clip {id} is a skeleton (ASF), not motion"),
        )),
    }
}
