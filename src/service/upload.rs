//! An upload's description and bytes into a parsed clip and the record the
//! store keeps. Parsing is the same whether the clip arrives now or is
//! read back from the store for a build, so both go through [`parse`],
//! from an [`Upload`]: what the uploader said, checked once at the edge.

use super::error::{ServiceError, ServiceResult};
use crate::digest::Digest;
use crate::mocap::{self, Clip, ClipFormat, ClipHeader, Labels, LengthUnit, Limits, Skeleton};
use crate::store::ClipRecord;

/// What an uploader says about a file besides its bytes, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Upload {
    /// For people and reports, e.g. `16_35.amc`.
    pub name: String,
    pub format: ClipFormat,
    /// The unit to apply.
    pub unit: LengthUnit,
    /// The unit as the uploader spelled it (`auto`, `cm`, `0.0254`): part of
    /// the clip's id, so that an upload repeated word for word finds itself.
    pub unit_text: String,
    /// An AMC's uploaded skeleton.
    pub skeleton_id: Option<String>,
    /// Labels of every frame.
    pub labels: Vec<String>,
    /// Frame-range labels in the sidecar format.
    pub label_ranges: String,
    /// An AMC's frame rate, when not the CMU database's.
    pub amc_fps: Option<f64>,
    /// Keep a clip no person could have made, with its warning.
    pub accept_implausible: bool,
}

impl Upload {
    /// The content id: the fields that shape the clip and the bytes (not
    /// the name, so the same capture under another name is the same
    /// clip). The format is hashed as the number uploads have always
    /// used for it (BVH 1, ASF 2, AMC 3), so ids never change.
    #[must_use]
    pub fn id(&self, bytes: &[u8]) -> Digest {
        let number: i32 = match self.format {
            ClipFormat::Bvh => 1,
            ClipFormat::Asf => 2,
            ClipFormat::Amc => 3,
        };
        let labels = self.labels.join("\n");
        let fps = self.amc_fps.map(f64::to_bits).unwrap_or(0).to_le_bytes();
        Digest::of_parts(&[
            &number.to_le_bytes(),
            self.unit_text.as_bytes(),
            self.skeleton_id.as_deref().unwrap_or("").as_bytes(),
            labels.as_bytes(),
            self.label_ranges.as_bytes(),
            &fps,
            bytes,
        ])
    }

    /// The upload a stored record was parsed from, to parse it again: with
    /// the unit applied then, so a clip reads in the same unit for good.
    #[must_use]
    pub fn of_record(record: &ClipRecord) -> Self {
        Self {
            name: record.name.clone(),
            format: record.format,
            unit: LengthUnit::parse(&record.unit).unwrap_or_default(),
            unit_text: record.unit.clone(),
            skeleton_id: record.skeleton.clone(),
            labels: record.labels.clone(),
            label_ranges: record.label_ranges.clone(),
            amc_fps: (record.format == ClipFormat::Amc).then_some(record.fps),
            accept_implausible: record.accept_implausible,
        }
    }
}

/// What an upload parsed into.
pub enum Parsed {
    Skeleton(Skeleton),
    Clip(Box<Clip>),
}

/// Parses an upload; an AMC needs its skeleton's ASF bytes.
///
/// # Errors
/// The parser's error, in the upload's name; an AMC without a skeleton,
/// or a skeleton id given for a file that is not an AMC.
pub fn parse(
    upload: &Upload,
    bytes: &[u8],
    skeleton_asf: Option<&[u8]>,
    limits: &Limits,
) -> ServiceResult<Parsed> {
    let at = |e: mocap::ParseError| ServiceError::from(crate::Error::from(e.in_file(&upload.name)));
    let skeleton = match (upload.format, skeleton_asf) {
        (ClipFormat::Asf, None) => {
            let mut skeleton = mocap::asf::parse(bytes, limits).map_err(at)?;
            if let Some(m) = upload.unit.meters() {
                skeleton.meters_per_unit = Some(m);
            }
            return Ok(Parsed::Skeleton(skeleton));
        }
        (ClipFormat::Amc, Some(asf)) => Some(mocap::asf::parse(asf, limits).map_err(at)?),
        (ClipFormat::Amc, None) => {
            return Err(ServiceError::invalid(
                "header.skeleton_id",
                "an AMC upload names the id of its uploaded ASF skeleton",
            ));
        }
        (ClipFormat::Bvh | ClipFormat::Asf, Some(_)) => {
            return Err(ServiceError::invalid("header.skeleton_id", "only an AMC has one"));
        }
        (ClipFormat::Bvh, None) => None,
    };
    let header = ClipHeader {
        name: upload.name.clone(),
        unit: upload.unit,
        labels: Labels { clip: upload.labels.clone(), ranges: Vec::new() },
        skeleton: skeleton.as_ref(),
        amc_fps: upload.amc_fps,
        accept_implausible: upload.accept_implausible,
    };
    let mut clip = mocap::read_clip(bytes, upload.format, header, limits).map_err(at)?;
    if !upload.label_ranges.is_empty() {
        let in_ranges = |e: mocap::ParseError| {
            ServiceError::from(crate::Error::from(e.in_file("header.label_ranges")))
        };
        let frames = clip.motion.frame_count();
        let ranges = mocap::labels::parse(upload.label_ranges.as_bytes(), frames, limits)
            .map_err(in_ranges)?;
        clip.add_labels(ranges, limits).map_err(in_ranges)?;
    }
    Ok(Parsed::Clip(Box::new(clip)))
}

/// The record of a parsed upload.
#[must_use]
pub fn record(upload: &Upload, id: Digest, size: usize, parsed: &Parsed) -> ClipRecord {
    let mut record = ClipRecord {
        id: id.hex(),
        name: upload.name.clone(),
        format: upload.format,
        skeleton: upload.skeleton_id.clone(),
        labels: upload.labels.clone(),
        label_ranges: upload.label_ranges.clone(),
        size_bytes: size as u64,
        accept_implausible: upload.accept_implausible,
        ..ClipRecord::default()
    };
    match parsed {
        Parsed::Skeleton(s) => {
            let m = s.meters_per_unit.unwrap_or(1.0);
            record.unit = LengthUnit::from_meters(m).name();
            record.meters_per_unit = m;
            record.joints = s.joints.len() as u32;
        }
        Parsed::Clip(c) => {
            record.unit = c.unit.name();
            record.meters_per_unit = c.meters_per_unit;
            record.unit_inferred = c.unit_inferred;
            record.frames = c.motion.frame_count() as u64;
            record.fps = c.poses.fps;
            record.duration_s = c.poses.duration_s();
            record.joints = c.motion.skeleton.joints.len() as u32;
            record.height_m = c.height_m();
            record.mean_speed_mps = c.figure.mean_speed_mps;
            record.top_speed_mps = c.figure.top_speed_mps;
            record.facing_source = c.figure.facing.source.name().to_string();
            record.facing_confidence = c.figure.facing.confidence;
            record.warnings = c.warnings().iter().map(ToString::to_string).collect();
        }
    }
    record
}
