//! The records a store keeps, as plain data, and their byte encoding.
//!
//! Records are independent of the engine, so every [`Store`](super::Store)
//! implementation shares them and their encoding: postcard behind a
//! one-byte format version, so that a later layout can be told from this
//! one and migrated rather than misread.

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
const FORMAT_VERSION: u8 = 1;

/// Encodes a record for storage.
pub(crate) fn encode<T: Serialize>(record: &T) -> Result<Vec<u8>, StoreError> {
    // Plain derived data always encodes; an error here would be a bug.
    postcard::to_extend(record, vec![FORMAT_VERSION])
        .map_err(|e| StoreError::Database(format!("encoding a record: {e}")))
}

/// Decodes a stored record; anything unreadable is [`StoreError::Corrupt`]
/// at `table` and `key`, never a panic.
pub(crate) fn decode<T: DeserializeOwned>(
    table: &'static str,
    key: &str,
    bytes: &[u8],
) -> Result<T, StoreError> {
    let corrupt = |reason: String| StoreError::Corrupt { table, key: key.to_owned(), reason };
    let Some((&version, body)) = bytes.split_first() else {
        return Err(corrupt("empty record".into()));
    };
    if version != FORMAT_VERSION {
        return Err(corrupt(format!("format version {version}, expected {FORMAT_VERSION}")));
    }
    let (record, rest) = postcard::take_from_bytes(body).map_err(|e| corrupt(e.to_string()))?;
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
            },
            version: 2,
        }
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
