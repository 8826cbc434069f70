//! ROS `map_server` maps: the YAML that describes an occupancy image, and
//! the raster it makes, with `map_server`'s semantics exactly.
//!
//! - A pixel's occupancy is `p = (255 − v) / 255` (white is free), or
//!   `v / 255` with `negate: 1`; a colour pixel's `v` is the mean of its
//!   colour channels.
//! - `mode: trinary` (the default) and `scale`: occupied when
//!   `p > occupied_thresh`; free when `p < free_thresh`; unknown between.
//!   `scale` also reads a transparent pixel as unknown. `raw`: `v` is the
//!   occupancy in percent (0–100; above is unknown), occupied when
//!   `v > 100 · occupied_thresh`. Unknown cells do not block (they are not
//!   walls anyone mapped).
//! - Image row 0 is the top (largest y): cell `(i, j)` of the image has its
//!   centre at `origin + R(yaw) · resolution · (i + ½, rows − 1 − j + ½)`.
//!
//! The YAML read is the flat subset `map_server` files use: one
//! `key: value` a line, `#` comments, `origin` a flow list `[x, y, yaw]`,
//! strings optionally quoted. Unknown keys are ignored, as ROS does.

use super::error::WorldError;
use super::image::{Gray, decode};
use super::limits::WorldLimits;
use crate::costmap::Occupancy;

/// How pixel values become occupancy (`mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Trinary,
    Scale,
    Raw,
}

/// A map's YAML, read.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMapMeta {
    /// The image file, relative to the YAML's directory.
    pub image: String,
    /// Meters per pixel.
    pub resolution: f64,
    /// The pose of the image's bottom-left corner: x, y (m), yaw (rad).
    pub origin: [f64; 3],
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub negate: bool,
    pub mode: Mode,
}

fn yaml_field(key: &str) -> String {
    format!("yaml.{key}")
}

fn unquote(value: &str) -> &str {
    let v = value.trim();
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|v| v.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

fn number(key: &str, value: &str) -> Result<f64, WorldError> {
    let v: f64 = unquote(value)
        .parse()
        .map_err(|_| WorldError::invalid(yaml_field(key), format!("{value:?} is not a number")))?;
    if !v.is_finite() {
        return Err(WorldError::invalid(yaml_field(key), format!("{value:?} is not finite")));
    }
    Ok(v)
}

/// Reads a `map_server` YAML (`image`, `resolution`, `origin`,
/// `occupied_thresh`, `free_thresh`, `negate`, `mode`).
///
/// # Errors
/// Text over `max_yaml_bytes`, a line that is no `key: value`, a missing
/// `image`, `resolution` or `origin`, a value of the wrong kind, or
/// thresholds outside `[0, 1]`.
pub fn parse_yaml(text: &str, limits: &WorldLimits) -> Result<RosMapMeta, WorldError> {
    let size = text.len() as u64;
    WorldError::check(
        "max_yaml_bytes",
        "yaml",
        "bytes of YAML",
        size,
        limits.max_yaml_bytes as u64,
    )?;
    let (mut image, mut resolution, mut origin) = (None, None, None);
    let mut meta = RosMapMeta {
        image: String::new(),
        resolution: 0.0,
        origin: [0.0; 3],
        occupied_thresh: 0.65,
        free_thresh: 0.196,
        negate: false,
        mode: Mode::Trinary,
    };
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split_once(" #").map_or(raw, |(l, _)| l).trim();
        if line.is_empty() || line.starts_with('#') || line == "---" {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            let reason = format!("line {}: expected `key: value`, found {line:?}", n + 1);
            return Err(WorldError::invalid("yaml", reason));
        };
        let (key, value) = (key.trim(), value.trim());
        match key {
            "image" => image = Some(unquote(value).to_string()),
            "resolution" => resolution = Some(number(key, value)?),
            "origin" => origin = Some(parse_origin(value)?),
            "occupied_thresh" => meta.occupied_thresh = number(key, value)?,
            "free_thresh" => meta.free_thresh = number(key, value)?,
            "negate" => {
                meta.negate = match unquote(value) {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    other => {
                        let reason = format!("{other:?} is not 0 or 1");
                        return Err(WorldError::invalid(yaml_field(key), reason));
                    }
                }
            }
            "mode" => {
                meta.mode = match unquote(value) {
                    "trinary" => Mode::Trinary,
                    "scale" => Mode::Scale,
                    "raw" => Mode::Raw,
                    other => {
                        let reason = format!("{other:?} is not trinary, scale or raw");
                        return Err(WorldError::invalid(yaml_field(key), reason));
                    }
                }
            }
            _ => {}
        }
    }
    let missing = |key: &str| WorldError::invalid(yaml_field(key), "is required");
    meta.image = image.ok_or_else(|| missing("image"))?;
    meta.resolution = resolution.ok_or_else(|| missing("resolution"))?;
    meta.origin = origin.ok_or_else(|| missing("origin"))?;
    if meta.resolution <= 0.0 {
        let reason = format!("{} is not a positive size in meters", meta.resolution);
        return Err(WorldError::invalid(yaml_field("resolution"), reason));
    }
    for (key, v) in [("occupied_thresh", meta.occupied_thresh), ("free_thresh", meta.free_thresh)] {
        if !(0.0..=1.0).contains(&v) {
            return Err(WorldError::invalid(yaml_field(key), format!("{v} is not in [0, 1]")));
        }
    }
    if meta.free_thresh > meta.occupied_thresh {
        let reason =
            format!("{} is over occupied_thresh {}", meta.free_thresh, meta.occupied_thresh);
        return Err(WorldError::invalid(yaml_field("free_thresh"), reason));
    }
    Ok(meta)
}

fn parse_origin(value: &str) -> Result<[f64; 3], WorldError> {
    let inner = value.trim().strip_prefix('[').and_then(|v| v.strip_suffix(']'));
    let bad = || WorldError::invalid(yaml_field("origin"), format!("{value:?} is not [x, y, yaw]"));
    let inner = inner.ok_or_else(bad)?;
    let parts: Vec<&str> = inner.split(',').collect();
    let [x, y, yaw] = parts.as_slice() else { return Err(bad()) };
    Ok([number("origin", x)?, number("origin", y)?, number("origin", yaw)?])
}

/// Whether a pixel is occupied under `meta`'s mode and thresholds.
fn occupied(meta: &RosMapMeta, v: u8, alpha: Option<u8>) -> bool {
    if meta.mode == Mode::Raw {
        return v <= 100 && f64::from(v) > 100.0 * meta.occupied_thresh;
    }
    if meta.mode == Mode::Scale && alpha.is_some_and(|a| a < 255) {
        return false;
    }
    let p = if meta.negate { f64::from(v) / 255.0 } else { (255.0 - f64::from(v)) / 255.0 };
    p > meta.occupied_thresh
}

/// The raster of a decoded image under `meta`.
///
/// # Errors
/// A raster the image cannot make (it was already bounded when decoded).
pub fn raster(meta: &RosMapMeta, image: &Gray) -> Result<Occupancy, WorldError> {
    let (w, h) = (image.width as usize, image.height as usize);
    let cells = w * h;
    if image.pixels.len() != cells || image.alpha.as_ref().is_some_and(|a| a.len() != cells) {
        return Err(WorldError::invalid("image", "pixels and size disagree"));
    }
    let mut bits = vec![0u8; cells.div_ceil(8)];
    for j in 0..h {
        // Image row j (from the top) is raster row h − 1 − j (from the bottom).
        let row = h - 1 - j;
        for i in 0..w {
            let k = j * w + i;
            let alpha = image.alpha.as_ref().map(|a| a[k]);
            if occupied(meta, image.pixels[k], alpha) {
                let c = row * w + i;
                bits[c >> 3] |= 1 << (c & 7);
            }
        }
    }
    let [x, y, yaw] = meta.origin;
    Occupancy::new(image.width, image.height, meta.resolution, [x, y], yaw, bits)
        .map_err(|e| WorldError::invalid("image", e.to_string()))
}

/// A ROS map from its YAML text and its image's bytes.
///
/// # Errors
/// As [`parse_yaml`], [`decode`] and [`raster`].
pub fn ros_map(yaml: &str, image: &[u8], limits: &WorldLimits) -> Result<Occupancy, WorldError> {
    let meta = parse_yaml(yaml, limits)?;
    let gray = decode(image, limits.max_raster_cells)?;
    raster(&meta, &gray)
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image: map.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\n\
                        occupied_thresh: 0.65\nfree_thresh: 0.196 # ROS's\nnegate: 0\n";

    #[test]
    fn yaml_reads_with_defaults_and_comments() {
        let meta = parse_yaml(YAML, &WorldLimits::default()).unwrap();
        assert_eq!(meta.image, "map.pgm");
        assert_eq!(meta.origin, [-1.0, 2.0, 0.0]);
        assert_eq!((meta.negate, meta.mode), (false, Mode::Trinary));
        let short =
            parse_yaml("image: 'm.png'\nresolution: 1\norigin: [0,0,0]\n", &WorldLimits::default())
                .unwrap();
        assert_eq!((short.image.as_str(), short.occupied_thresh), ("m.png", 0.65));
    }

    #[test]
    fn bad_yaml_names_its_field() {
        let limits = WorldLimits::default();
        let field = |text: &str| parse_yaml(text, &limits).unwrap_err().field().map(String::from);
        assert_eq!(field("resolution: 1\norigin: [0,0,0]"), Some("yaml.image".into()));
        assert_eq!(
            field("image: a\nresolution: x\norigin: [0,0,0]"),
            Some("yaml.resolution".into())
        );
        assert_eq!(field("image: a\nresolution: 1\norigin: [0,0]"), Some("yaml.origin".into()));
        assert_eq!(field("image: a\nresolution: 1\norigin: [nan,0,0]"), Some("yaml.origin".into()));
        assert_eq!(
            field("image: a\nresolution: -1\norigin: [0,0,0]"),
            Some("yaml.resolution".into())
        );
        assert_eq!(field("just words"), Some("yaml".into()));
        let thresh = "image: a\nresolution: 1\norigin: [0,0,0]\noccupied_thresh: 2";
        assert_eq!(field(thresh), Some("yaml.occupied_thresh".into()));
        let mode = "image: a\nresolution: 1\norigin: [0,0,0]\nmode: fancy";
        assert_eq!(field(mode), Some("yaml.mode".into()));
    }

    #[test]
    fn ros_semantics_top_row_is_max_y() {
        // 2 × 2: top-left black (occupied), bottom-right grey 100 (p = 0.61,
        // not over 0.65: free), others white.
        let pgm = b"P5 2 2 255\n\x00\xff\xff\x64";
        let occ = ros_map(YAML, pgm, &WorldLimits::default()).unwrap();
        assert_eq!((occ.cols(), occ.rows()), (2, 2));
        // The top-left image pixel is raster row 1 (from the bottom), col 0.
        assert!(occ.occupied(0, 1));
        assert_eq!(occ.occupied_cells(), 1);
        // Its centre: origin + 0.5 · (0.5, 1.5) = (-0.75, 2.75).
        let c = occ.cell_corners(0, 1);
        assert_eq!(c[0], [-1.0, 2.5]);
        assert_eq!(c[2], [-0.5, 3.0]);
        // Negated, white is occupied and black free.
        let negated = YAML.replace("negate: 0", "negate: 1");
        let occ = ros_map(&negated, pgm, &WorldLimits::default()).unwrap();
        assert!(!occ.occupied(0, 1) && occ.occupied(1, 1) && occ.occupied(0, 0));
        assert!(!occ.occupied(1, 0));
    }
}
