//! An upload's header and bytes into a parsed clip and the record the
//! store keeps. Parsing is the same whether the clip arrives now or is
//! read back from the store for a build, so both go through [`parse`].

use super::convert::labels;
use super::error::{ServiceError, ServiceResult};
use super::pb::{ClipFormat as PbFormat, UploadHeader};
use crate::digest::Digest;
use crate::mocap::{self, Clip, ClipFormat, ClipHeader, Labels, LengthUnit, Limits, Skeleton};
use crate::store::ClipRecord;

/// What an upload parsed into.
pub enum Parsed {
    Skeleton(Skeleton),
    Clip(Box<Clip>),
}

/// The upload's format name as records spell it.
pub fn format_name(format: PbFormat) -> ServiceResult<&'static str> {
    match format {
        PbFormat::Bvh => Ok("bvh"),
        PbFormat::Asf => Ok("asf"),
        PbFormat::Amc => Ok("amc"),
        PbFormat::Unspecified => {
            Err(ServiceError::invalid("header.format", "name the format: BVH, ASF or AMC"))
        }
    }
}

/// The content id: the header fields that shape the clip and the bytes
/// (not the name, so the same capture under another name is the same
/// clip).
pub fn clip_id(header: &UploadHeader, bytes: &[u8]) -> Digest {
    let labels = header.labels.join("\n");
    let fps = header.amc_fps.map(f64::to_bits).unwrap_or(0).to_le_bytes();
    Digest::of_parts(&[
        &header.format.to_le_bytes(),
        header.unit.as_bytes(),
        header.skeleton_id.as_bytes(),
        labels.as_bytes(),
        header.label_ranges.as_bytes(),
        &fps,
        bytes,
    ])
}

/// Parses an upload; an AMC needs its skeleton's ASF bytes.
pub fn parse(
    header: &UploadHeader,
    bytes: &[u8],
    skeleton_asf: Option<&[u8]>,
    limits: &Limits,
) -> ServiceResult<Parsed> {
    let at = |e: mocap::ParseError| ServiceError::from(crate::Error::from(e.in_file(&header.name)));
    let format = PbFormat::try_from(header.format).unwrap_or(PbFormat::Unspecified);
    format_name(format)?;
    labels(&header.labels, "header.labels")?;
    let unit_text = if header.unit.is_empty() { "auto" } else { header.unit.as_str() };
    let unit = LengthUnit::parse(unit_text).ok_or_else(|| {
        ServiceError::invalid("header.unit", format!("{unit_text:?} is not a length unit"))
    })?;
    if let Some(fps) = header.amc_fps
        && !(limits.min_fps..=limits.max_fps).contains(&fps)
    {
        return Err(ServiceError::invalid("header.amc_fps", format!("{fps} Hz is out of range")));
    }
    if format == PbFormat::Asf {
        let mut skeleton = mocap::asf::parse(bytes, limits).map_err(at)?;
        if let Some(m) = unit.meters() {
            skeleton.meters_per_unit = Some(m);
        }
        return Ok(Parsed::Skeleton(skeleton));
    }
    let skeleton = match (format, skeleton_asf) {
        (PbFormat::Amc, Some(asf)) => Some(mocap::asf::parse(asf, limits).map_err(at)?),
        (PbFormat::Amc, None) => {
            return Err(ServiceError::invalid(
                "header.skeleton_id",
                "an AMC upload names the id of its uploaded ASF skeleton",
            ));
        }
        _ => None,
    };
    let clip_format = if format == PbFormat::Amc { ClipFormat::Amc } else { ClipFormat::Bvh };
    let clip_header = ClipHeader {
        name: header.name.clone(),
        unit,
        labels: Labels { clip: header.labels.clone(), ranges: Vec::new() },
        skeleton: skeleton.as_ref(),
        amc_fps: header.amc_fps,
        accept_implausible: header.accept_implausible,
    };
    let mut clip = mocap::read_clip(bytes, clip_format, clip_header, limits).map_err(at)?;
    if !header.label_ranges.is_empty() {
        let in_ranges = |e: mocap::ParseError| {
            ServiceError::from(crate::Error::from(e.in_file("header.label_ranges")))
        };
        let frames = clip.motion.frame_count();
        let ranges = mocap::labels::parse(header.label_ranges.as_bytes(), frames, limits)
            .map_err(in_ranges)?;
        clip.add_labels(ranges, limits).map_err(in_ranges)?;
    }
    Ok(Parsed::Clip(Box::new(clip)))
}

/// The record of a parsed upload.
pub fn record(header: &UploadHeader, id: Digest, size: usize, parsed: &Parsed) -> ClipRecord {
    let format = PbFormat::try_from(header.format).unwrap_or(PbFormat::Unspecified);
    let mut record = ClipRecord {
        id: id.hex(),
        name: header.name.clone(),
        format: format_name(format).unwrap_or("bvh").to_string(),
        unit: String::new(),
        meters_per_unit: 0.0,
        unit_inferred: false,
        skeleton: (!header.skeleton_id.is_empty()).then(|| header.skeleton_id.clone()),
        labels: header.labels.clone(),
        label_ranges: header.label_ranges.clone(),
        frames: 0,
        fps: 0.0,
        duration_s: 0.0,
        joints: 0,
        height_m: 0.0,
        size_bytes: size as u64,
        accept_implausible: header.accept_implausible,
        mean_speed_mps: 0.0,
        top_speed_mps: 0.0,
        facing_source: String::new(),
        facing_confidence: 0.0,
        warnings: Vec::new(),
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

/// The upload header a stored record was parsed from, to parse it again.
pub fn header_of(record: &ClipRecord) -> UploadHeader {
    let format = match record.format.as_str() {
        "asf" => PbFormat::Asf,
        "amc" => PbFormat::Amc,
        _ => PbFormat::Bvh,
    };
    UploadHeader {
        name: record.name.clone(),
        format: format as i32,
        unit: record.unit.clone(),
        skeleton_id: record.skeleton.clone().unwrap_or_default(),
        labels: record.labels.clone(),
        label_ranges: record.label_ranges.clone(),
        amc_fps: (record.format == "amc").then_some(record.fps),
        accept_implausible: record.accept_implausible,
    }
}
