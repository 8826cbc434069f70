//! The records a store keeps, as plain data, and their byte encoding.
//!
//! Records are independent of the engine, so every [`Store`](super::Store)
//! implementation shares them and their encoding: postcard behind a
//! one-byte format version, so that a later layout can be told from this
//! one and migrated rather than misread. Version 2 added a class's arrival
//! spread; version 3 a clip's figures and warnings, a graph's reader
//! version, and made every field the library's own type (a clip's format,
//! a graph's build report) rather than a string or protobuf bytes, so that
//! a change of the wire format is never a migration. Records of versions 1
//! and 2 still read (see [`Record`]). World records came later, in version
//! 3's encoding, and have no older layout. Version 4 added a class's
//! `mirror` build setting, version 5 its `endurance`; a class of an older
//! version reads without them.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::StoreError;
use crate::graph::Endurance;
use crate::graph::build::BuildReport;
use crate::mocap::ClipFormat;
use crate::world::World;

/// An uploaded clip: what was asked for, and what parsing it found.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClipRecord {
    pub id: String,
    pub name: String,
    pub format: ClipFormat,
    /// The unit as requested, e.g. `auto`.
    pub unit: String,
    pub meters_per_unit: f64,
    pub unit_inferred: bool,
    /// For an AMC, the clip id of the ASF it uses.
    pub skeleton: Option<String>,
    pub labels: Vec<String>,
    /// Label ranges in the sidecar format; may be empty.
    pub label_ranges: String,
    pub frames: u64,
    pub fps: f64,
    pub duration_s: f64,
    pub joints: u32,
    pub height_m: f64,
    pub size_bytes: u64,
    /// Whether the upload accepted an implausible figure; a build reads
    /// the clip again under the same decision.
    pub accept_implausible: bool,
    pub mean_speed_mps: f64,
    pub top_speed_mps: f64,
    /// `feet`, `knees` or `convention`; empty for a skeleton, or a clip
    /// stored before facings were reported.
    pub facing_source: String,
    pub facing_confidence: f64,
    /// The clip's warnings, for people.
    pub warnings: Vec<String>,
}

/// One clip of a class, with the labels it contributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassClip {
    pub clip_id: String,
    pub labels: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ThresholdSetting {
    Percentile(f64),
    Absolute(f64),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildSettings {
    pub fps: f64,
    pub window: u32,
    pub threshold: ThresholdSetting,
    /// Each clip also enters the graph reflected left ↔ right.
    pub mirror: bool,
    /// How the class tires; `None` never tires.
    pub endurance: Option<Endurance>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EditRecord {
    DisableBehavior(String),
    MaxSpeed(f64),
    MaxTurnRate(f64),
    DisableEdges(Vec<u32>),
}

/// A named set of edits applied to a class's graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantRecord {
    pub name: String,
    pub edits: Vec<EditRecord>,
}

/// An agent class as the user defines it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassDefinition {
    pub name: String,
    pub clips: Vec<ClassClip>,
    pub build: BuildSettings,
    pub variants: Vec<VariantRecord>,
    /// σ of the class's arrival times, seconds, for probabilistic reach
    /// first. Kept resolved (never "default"), so that a definition sent
    /// without it equals one sent with the default and keeps its version.
    pub arrival_spread_s: f64,
}

/// A stored class: its definition and the version that names its graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassRecord {
    pub definition: ClassDefinition,
    pub version: u64,
}

/// A built graph of one class version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphRecord {
    pub class: String,
    pub version: u64,
    /// `graph::format` bytes.
    pub graph: Vec<u8>,
    /// What the build did, in the library's own terms.
    pub report: BuildReport,
    /// The [`READER_VERSION`](crate::mocap::READER_VERSION) that read the
    /// clips the graph was built from: a graph of an older reader is stale.
    pub reader_version: u32,
}

/// What a class's last build kept for the next one to start from
/// (`graph::incremental`): one per class, replaced by every build, so that
/// it is bounded by one build's candidates, never by the class's history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphCacheRecord {
    pub class: String,
    /// The class version whose build made it.
    pub version: u64,
    /// The reader of the clips it was built from: a cache of an older one
    /// is not used (its poses may differ).
    pub reader_version: u32,
    /// `graph::incremental::BuildCache` bytes, versioned themselves.
    pub cache: Vec<u8>,
}

/// One version of a named world: its content and the content's id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldRecord {
    pub name: String,
    /// 1 for the first, one more for each change.
    pub version: u64,
    /// [`World::id`], hex.
    pub id: String,
    pub world: World,
}

/// The first byte of every encoded record.
const FORMAT_VERSION: u8 = 5;

/// A stored record type and how it reads the bodies of older format
/// versions. Records that did not change since read them as they read the
/// current one.
pub(crate) trait Record: Serialize + DeserializeOwned {
    fn take_old(_version: u8, body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        postcard::take_from_bytes(body)
    }
}

impl Record for ClipRecord {
    /// Clips before version 3 had no figures: they read as unmeasured
    /// (zero speeds, no facing, no warnings), which the next build of a
    /// class that uses them measures again.
    fn take_old(version: u8, body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        if version >= 3 {
            return postcard::take_from_bytes(body);
        }
        let (old, rest) = postcard::take_from_bytes::<v2::ClipRecord>(body)?;
        let format = match old.format.as_str() {
            "bvh" => ClipFormat::Bvh,
            "asf" => ClipFormat::Asf,
            "amc" => ClipFormat::Amc,
            _ => return Err(postcard::Error::DeserializeBadEnum),
        };
        let v2::ClipRecord {
            id,
            name,
            format: _,
            unit,
            meters_per_unit,
            unit_inferred,
            skeleton,
            labels,
            label_ranges,
            frames,
            fps,
            duration_s,
            joints,
            height_m,
            size_bytes,
        } = old;
        let clip = ClipRecord {
            id,
            name,
            format,
            unit,
            meters_per_unit,
            unit_inferred,
            skeleton,
            labels,
            label_ranges,
            frames,
            fps,
            duration_s,
            joints,
            height_m,
            size_bytes,
            accept_implausible: false,
            mean_speed_mps: 0.0,
            top_speed_mps: 0.0,
            facing_source: String::new(),
            facing_confidence: 0.0,
            warnings: Vec::new(),
        };
        Ok((clip, rest))
    }
}

impl Record for GraphRecord {
    /// Graphs before version 3 were built by the first reader, so they are
    /// rebuilt before use: their report (the service's protobuf then) is
    /// not read, and reads as empty.
    fn take_old(version: u8, body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        if version >= 3 {
            return postcard::take_from_bytes(body);
        }
        let (old, rest) = postcard::take_from_bytes::<v2::GraphRecord>(body)?;
        let v2::GraphRecord { class, version, graph, report: _ } = old;
        let report = BuildReport::default();
        Ok((GraphRecord { class, version, graph, report, reader_version: 1 }, rest))
    }
}

/// New in format version 5: no older layout.
impl Record for GraphCacheRecord {}

impl Record for ClassRecord {
    /// A version-1 class had no arrival spread: it gets the default. No
    /// class before version 4 mirrored its clips, and none before version
    /// 5 tired.
    fn take_old(version: u8, body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        let (old, rest) = match version {
            1 => {
                let (old, rest) = postcard::take_from_bytes::<v1::ClassRecord>(body)?;
                let v1::ClassDefinition { name, clips, build, variants } = old.definition;
                let arrival_spread_s = crate::costmap::reach::DEFAULT_SPREAD_S;
                let definition =
                    v3::ClassDefinition { name, clips, build, variants, arrival_spread_s };
                (v3::ClassRecord { definition, version: old.version }.unmirrored(), rest)
            }
            2 | 3 => {
                let (old, rest) = postcard::take_from_bytes::<v3::ClassRecord>(body)?;
                (old.unmirrored(), rest)
            }
            _ => postcard::take_from_bytes::<v4::ClassRecord>(body)?,
        };
        let v4::ClassDefinition { name, clips, build, variants, arrival_spread_s } = old.definition;
        let v4::BuildSettings { fps, window, threshold, mirror } = build;
        let build = BuildSettings { fps, window, threshold, mirror, endurance: None };
        let definition = ClassDefinition { name, clips, build, variants, arrival_spread_s };
        Ok((ClassRecord { definition, version: old.version }, rest))
    }
}

impl Record for WorldRecord {}

/// Format versions 1 and 2's layouts of the clip and graph records, which
/// version 3 changed: a clip's format became an enum and it gained its
/// figures; a graph's report became the library's and it gained its
/// reader version.
mod v2 {
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize)]
    pub struct ClipRecord {
        pub id: String,
        pub name: String,
        pub format: String,
        pub unit: String,
        pub meters_per_unit: f64,
        pub unit_inferred: bool,
        pub skeleton: Option<String>,
        pub labels: Vec<String>,
        pub label_ranges: String,
        pub frames: u64,
        pub fps: f64,
        pub duration_s: f64,
        pub joints: u32,
        pub height_m: f64,
        pub size_bytes: u64,
    }

    #[derive(Serialize, Deserialize)]
    pub struct GraphRecord {
        pub class: String,
        pub version: u64,
        pub graph: Vec<u8>,
        pub report: Vec<u8>,
    }
}

/// Format version 4's layout of a class, which version 5 changed: its
/// build settings gained `endurance`.
mod v4 {
    use serde::{Deserialize, Serialize};

    use super::{ClassClip, ThresholdSetting, VariantRecord};

    #[derive(Serialize, Deserialize)]
    pub struct BuildSettings {
        pub fps: f64,
        pub window: u32,
        pub threshold: ThresholdSetting,
        pub mirror: bool,
    }

    #[derive(Serialize, Deserialize)]
    pub struct ClassDefinition {
        pub name: String,
        pub clips: Vec<ClassClip>,
        pub build: BuildSettings,
        pub variants: Vec<VariantRecord>,
        pub arrival_spread_s: f64,
    }

    #[derive(Serialize, Deserialize)]
    pub struct ClassRecord {
        pub definition: ClassDefinition,
        pub version: u64,
    }
}

/// Format versions 2 and 3's layout of a class, which version 4 changed:
/// its build settings gained `mirror`.
mod v3 {
    use serde::{Deserialize, Serialize};

    use super::{ClassClip, ThresholdSetting, VariantRecord, v4};

    #[derive(Serialize, Deserialize)]
    pub struct BuildSettings {
        pub fps: f64,
        pub window: u32,
        pub threshold: ThresholdSetting,
    }

    #[derive(Serialize, Deserialize)]
    pub struct ClassDefinition {
        pub name: String,
        pub clips: Vec<ClassClip>,
        pub build: BuildSettings,
        pub variants: Vec<VariantRecord>,
        pub arrival_spread_s: f64,
    }

    #[derive(Serialize, Deserialize)]
    pub struct ClassRecord {
        pub definition: ClassDefinition,
        pub version: u64,
    }

    impl ClassRecord {
        /// This class in version 4's layout: not mirrored.
        pub fn unmirrored(self) -> v4::ClassRecord {
            let ClassDefinition { name, clips, build, variants, arrival_spread_s } =
                self.definition;
            let BuildSettings { fps, window, threshold } = build;
            let build = v4::BuildSettings { fps, window, threshold, mirror: false };
            let definition = v4::ClassDefinition { name, clips, build, variants, arrival_spread_s };
            v4::ClassRecord { definition, version: self.version }
        }
    }
}

/// Format version 1's layouts of the records that changed since.
mod v1 {
    use serde::{Deserialize, Serialize};

    use super::v3::BuildSettings;
    use super::{ClassClip, VariantRecord};

    #[derive(Serialize, Deserialize)]
    pub struct ClassDefinition {
        pub name: String,
        pub clips: Vec<ClassClip>,
        pub build: BuildSettings,
        pub variants: Vec<VariantRecord>,
    }

    #[derive(Serialize, Deserialize)]
    pub struct ClassRecord {
        pub definition: ClassDefinition,
        pub version: u64,
    }

    /// `record` as format version 1 wrote it (its spread, mirror and
    /// endurance dropped).
    #[cfg(test)]
    pub fn encode(record: &super::ClassRecord) -> Vec<u8> {
        let d = &record.definition;
        let build = &d.build;
        let old = ClassRecord {
            definition: ClassDefinition {
                name: d.name.clone(),
                clips: d.clips.clone(),
                build: BuildSettings {
                    fps: build.fps,
                    window: build.window,
                    threshold: build.threshold.clone(),
                },
                variants: d.variants.clone(),
            },
            version: record.version,
        };
        postcard::to_extend(&old, vec![1]).expect("plain data encodes")
    }
}

#[cfg(test)]
pub(super) use v1::encode as encode_v1_class;

/// Encodes a record for storage.
pub(crate) fn encode<T: Serialize>(record: &T) -> Result<Vec<u8>, StoreError> {
    // Plain derived data always encodes; an error here would be a bug.
    postcard::to_extend(record, vec![FORMAT_VERSION])
        .map_err(|e| StoreError::Database(format!("encoding a record: {e}")))
}

/// Decodes a stored record; anything unreadable is [`StoreError::Corrupt`]
/// at `table` and `key`, never a panic.
pub(crate) fn decode<T: Record>(
    table: &'static str,
    key: &str,
    bytes: &[u8],
) -> Result<T, StoreError> {
    let corrupt = |reason: String| StoreError::Corrupt { table, key: key.to_owned(), reason };
    let Some((&version, body)) = bytes.split_first() else {
        return Err(corrupt("empty record".into()));
    };
    let taken = match version {
        1..FORMAT_VERSION => T::take_old(version, body),
        FORMAT_VERSION => postcard::take_from_bytes(body),
        _ => {
            return Err(corrupt(format!(
                "format version {version}, expected 1 to {FORMAT_VERSION}"
            )));
        }
    };
    let (record, rest) = taken.map_err(|e| corrupt(e.to_string()))?;
    if !rest.is_empty() {
        return Err(corrupt(format!("{} bytes after the record", rest.len())));
    }
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn class() -> ClassRecord {
        ClassRecord {
            definition: ClassDefinition {
                name: "walker".into(),
                clips: vec![ClassClip { clip_id: "a".into(), labels: vec!["walk".into()] }],
                build: BuildSettings {
                    fps: 30.0,
                    window: 10,
                    threshold: ThresholdSetting::Percentile(0.2),
                    mirror: true,
                    endurance: Some(Endurance::SOLDIER),
                },
                variants: vec![VariantRecord {
                    name: "slow".into(),
                    edits: vec![EditRecord::MaxSpeed(1.5), EditRecord::DisableEdges(vec![3, 4])],
                }],
                arrival_spread_s: 0.3,
            },
            version: 2,
        }
    }

    #[test]
    fn older_records_still_read_with_defaults() {
        let new = class();
        let bytes = encode_v1_class(&new);
        let read: ClassRecord = decode("classes", "walker", &bytes).unwrap();
        let default = crate::costmap::reach::DEFAULT_SPREAD_S;
        let build =
            BuildSettings { mirror: false, endurance: None, ..new.definition.build.clone() };
        let expected =
            ClassDefinition { arrival_spread_s: default, build, ..new.definition.clone() };
        assert_eq!(read, ClassRecord { definition: expected, version: new.version });
        // A version-1 or -2 clip reads as unmeasured, a graph as the first
        // reader's.
        let old_clip = v2::ClipRecord {
            id: "c".into(),
            name: "16_15.amc".into(),
            format: "amc".into(),
            unit: "auto".into(),
            meters_per_unit: 0.0254,
            unit_inferred: true,
            skeleton: Some("s".into()),
            labels: vec!["walk".into()],
            label_ranges: String::new(),
            frames: 120,
            fps: 120.0,
            duration_s: 1.0,
            joints: 31,
            height_m: 1.7,
            size_bytes: 99,
        };
        for version in [1, 2] {
            let bytes = postcard::to_extend(&old_clip, vec![version]).unwrap();
            let clip = decode::<ClipRecord>("clips", "c", &bytes).unwrap();
            assert_eq!(
                (clip.name.as_str(), clip.height_m, clip.size_bytes),
                ("16_15.amc", 1.7, 99)
            );
            assert!(!clip.accept_implausible && clip.warnings.is_empty());
            assert_eq!((clip.top_speed_mps, clip.facing_source.as_str()), (0.0, ""));
            assert_eq!(clip.format, ClipFormat::Amc);
            let graph = v2::GraphRecord {
                class: "walker".into(),
                version: 2,
                graph: vec![1, 2],
                report: vec![3],
            };
            let bytes = postcard::to_extend(&graph, vec![version]).unwrap();
            let read = decode::<GraphRecord>("graphs", "walker", &bytes).unwrap();
            assert_eq!((read.reader_version, read.graph), (1, vec![1, 2]));
            assert_eq!(read.report, BuildReport::default());
        }
        // A version-3 class reads without mirror.
        let v3 = v3::ClassRecord {
            definition: v3::ClassDefinition {
                name: "walker".into(),
                clips: new.definition.clips.clone(),
                build: v3::BuildSettings {
                    fps: 30.0,
                    window: 10,
                    threshold: ThresholdSetting::Percentile(0.2),
                },
                variants: new.definition.variants.clone(),
                arrival_spread_s: 0.3,
            },
            version: 2,
        };
        let bytes = postcard::to_extend(&v3, vec![3]).unwrap();
        let read: ClassRecord = decode("classes", "walker", &bytes).unwrap();
        let build =
            BuildSettings { mirror: false, endurance: None, ..new.definition.build.clone() };
        assert_eq!(read.definition, ClassDefinition { build, ..new.definition.clone() });
        // A version-4 class reads with its mirror and without endurance.
        let v4 = v4::ClassRecord {
            definition: v4::ClassDefinition {
                name: "walker".into(),
                clips: new.definition.clips.clone(),
                build: v4::BuildSettings {
                    fps: 30.0,
                    window: 10,
                    threshold: ThresholdSetting::Percentile(0.2),
                    mirror: true,
                },
                variants: new.definition.variants.clone(),
                arrival_spread_s: 0.3,
            },
            version: 2,
        };
        let bytes = postcard::to_extend(&v4, vec![4]).unwrap();
        let read: ClassRecord = decode("classes", "walker", &bytes).unwrap();
        let build = BuildSettings { endurance: None, ..new.definition.build.clone() };
        assert_eq!(read.definition, ClassDefinition { build, ..new.definition.clone() });
        // A version-3 clip and graph read as they are.
        let clip = ClipRecord { name: "16_15.amc".into(), ..ClipRecord::default() };
        let bytes = postcard::to_extend(&clip, vec![3]).unwrap();
        assert_eq!(decode::<ClipRecord>("clips", "c", &bytes).unwrap(), clip);
        // A class written now is not readable as version 1 would have it.
        let mut relabelled = encode(&new).unwrap();
        relabelled[0] = 1;
        assert!(decode::<ClassRecord>("classes", "walker", &relabelled).is_err());
    }

    #[test]
    fn round_trip() {
        let bytes = encode(&class()).unwrap();
        assert_eq!(bytes[0], FORMAT_VERSION);
        assert_eq!(decode::<ClassRecord>("classes", "walker", &bytes).unwrap(), class());
        // A set recovery time constant keeps its value.
        let mut tau = class();
        let endurance = Endurance { recovery_tau_s: Some(30.0), ..Endurance::SOLDIER };
        tau.definition.build.endurance = Some(endurance);
        let bytes = encode(&tau).unwrap();
        assert_eq!(decode::<ClassRecord>("classes", "walker", &bytes).unwrap(), tau);
    }

    #[test]
    fn unreadable_bytes_are_corrupt() {
        let mut bytes = encode(&class()).unwrap();
        for bad in [&[][..], &[9, 1, 2][..], &bytes[..bytes.len() / 2]] {
            let err = decode::<ClassRecord>("classes", "walker", bad).unwrap_err();
            assert!(matches!(err, StoreError::Corrupt { table: "classes", .. }), "{err}");
        }
        bytes.push(0);
        assert!(matches!(
            decode::<ClassRecord>("classes", "walker", &bytes),
            Err(StoreError::Corrupt { .. })
        ));
    }
}
