//! The records a store keeps, as plain data, and their byte encoding.
//!
//! Records are independent of the engine, so every [`Store`](super::Store)
//! implementation shares them and their encoding: postcard behind a
//! one-byte format version, so that a later layout can be told from this
//! one and migrated rather than misread. Version 2 added a class's arrival
//! spread; version 1 records still read (see [`Record`]).

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::StoreError;

/// An uploaded clip: what was asked for, and what parsing it found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipRecord {
    pub id: String,
    pub name: String,
    /// `bvh`, `asf` or `amc`.
    pub format: String,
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
    /// The build report, opaque here: the service's encoding.
    pub report: Vec<u8>,
}

/// The first byte of every encoded record.
const FORMAT_VERSION: u8 = 2;

/// A stored record type and how it reads the bodies of older format
/// versions. Only classes changed since version 1; the others read it as
/// they read version 2.
pub(crate) trait Record: Serialize + DeserializeOwned {
    fn take_v1(body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        postcard::take_from_bytes(body)
    }
}

impl Record for ClipRecord {}
impl Record for GraphRecord {}

impl Record for ClassRecord {
    /// A version-1 class had no arrival spread: it gets the default.
    fn take_v1(body: &[u8]) -> postcard::Result<(Self, &[u8])> {
        let (old, rest) = postcard::take_from_bytes::<v1::ClassRecord>(body)?;
        let v1::ClassDefinition { name, clips, build, variants } = old.definition;
        let arrival_spread_s = crate::costmap::reach::DEFAULT_SPREAD_S;
        let definition = ClassDefinition { name, clips, build, variants, arrival_spread_s };
        Ok((ClassRecord { definition, version: old.version }, rest))
    }
}

/// Format version 1's layouts of the records that changed since.
mod v1 {
    use serde::{Deserialize, Serialize};

    use super::{BuildSettings, ClassClip, VariantRecord};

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

    /// `record` as format version 1 wrote it (its spread dropped).
    #[cfg(test)]
    pub fn encode(record: &super::ClassRecord) -> Vec<u8> {
        let d = &record.definition;
        let old = ClassRecord {
            definition: ClassDefinition {
                name: d.name.clone(),
                clips: d.clips.clone(),
                build: d.build.clone(),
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
        1 => T::take_v1(body),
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
    fn a_version_1_class_still_reads_with_the_default_spread() {
        let new = class();
        let bytes = encode_v1_class(&new);
        let read: ClassRecord = decode("classes", "walker", &bytes).unwrap();
        let default = crate::costmap::reach::DEFAULT_SPREAD_S;
        let expected = ClassDefinition { arrival_spread_s: default, ..new.definition.clone() };
        assert_eq!(read, ClassRecord { definition: expected, version: new.version });
        // Other records kept their layout: a version-1 clip reads as is.
        let clip = ClipRecord {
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
        let mut old_clip = encode(&clip).unwrap();
        old_clip[0] = 1;
        assert_eq!(decode::<ClipRecord>("clips", "c", &old_clip).unwrap(), clip);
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
