//! The images a ROS map names: binary (P5) and ASCII (P2) PGM, and PNG,
//! decoded to one 8-bit grey value per pixel (a colour pixel is the mean
//! of its colour channels, as `map_server` takes it) and its alpha.
//!
//! The size comes from the header and is checked against the caller's
//! bound before a pixel buffer is allocated, so `P5 100000 100000 255`
//! costs nothing but its error. A file cut short, or with numbers out of
//! range, is an error naming where; nothing here panics on input.

use super::error::WorldError;

/// A decoded image: rows from the top, as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct Gray {
    pub width: u32,
    pub height: u32,
    /// 0 (black) to 255 (white), `width × height`, row-major from the top.
    pub pixels: Vec<u8>,
    /// Alpha per pixel, for images that have it.
    pub alpha: Option<Vec<u8>>,
}

const FIELD: &str = "image";

fn bad(reason: impl Into<String>) -> WorldError {
    WorldError::invalid(FIELD, reason)
}

/// Decodes a PGM (P5 or P2) or PNG image of at most `max_cells` pixels.
///
/// # Errors
/// An unknown format, a header over `max_cells` (a limit error naming
/// `max_raster_cells`), or a body that does not hold the image.
pub fn decode(bytes: &[u8], max_cells: u64) -> Result<Gray, WorldError> {
    match bytes {
        [b'P', b'5', ..] | [b'P', b'2', ..] => pgm(bytes, max_cells),
        [0x89, b'P', b'N', b'G', ..] => png(bytes, max_cells),
        _ => Err(bad("not a PGM (P5, P2) or PNG image")),
    }
}

fn check_size(width: u64, height: u64, max_cells: u64) -> Result<(), WorldError> {
    if width == 0 || height == 0 {
        return Err(bad(format!("a {width} × {height} image has no pixels")));
    }
    let what = format!("raster cells ({width} × {height} image)");
    WorldError::check("max_raster_cells", FIELD, &what, width.saturating_mul(height), max_cells)
}

/// The PGM header's next number, after whitespace and `#` comments.
fn header_number(bytes: &[u8], at: &mut usize, name: &str) -> Result<u64, WorldError> {
    loop {
        match bytes.get(*at) {
            Some(b'#') => {
                while bytes.get(*at).is_some_and(|&b| b != b'\n') {
                    *at += 1;
                }
            }
            Some(b) if b.is_ascii_whitespace() => *at += 1,
            _ => break,
        }
    }
    let start = *at;
    while bytes.get(*at).is_some_and(u8::is_ascii_digit) {
        *at += 1;
    }
    let digits = &bytes[start..*at];
    if digits.is_empty() || digits.len() > 12 {
        return Err(bad(format!("PGM header: expected the {name} at byte {start}")));
    }
    // Twelve digits or fewer always parse.
    Ok(digits.iter().fold(0u64, |n, d| n * 10 + u64::from(d - b'0')))
}

fn pgm(bytes: &[u8], max_cells: u64) -> Result<Gray, WorldError> {
    let ascii = bytes[1] == b'2';
    let mut at = 2;
    let width = header_number(bytes, &mut at, "width")?;
    let height = header_number(bytes, &mut at, "height")?;
    let maxval = header_number(bytes, &mut at, "maximum value")?;
    check_size(width, height, max_cells)?;
    if !(1..=65535).contains(&maxval) {
        return Err(bad(format!("PGM maximum value {maxval} is not in 1..=65535")));
    }
    // Checked against max_cells (a u64 far below usize::MAX cells on any
    // machine this runs on) just above.
    let cells = (width * height) as usize;
    let scale = |v: u64| ((v * 255 + maxval / 2) / maxval) as u8;
    let pixels = if ascii {
        let mut pixels = Vec::with_capacity(cells);
        for k in 0..cells {
            let v = header_number(bytes, &mut at, "next pixel").map_err(|_| {
                bad(format!("PGM (P2) ends after {k} of its {cells} pixels, at byte {at}"))
            })?;
            if v > maxval {
                return Err(bad(format!("PGM pixel {k} is {v}, over the maximum {maxval}")));
            }
            pixels.push(scale(v));
        }
        pixels
    } else {
        // Exactly one whitespace byte ends a binary header.
        if !bytes.get(at).is_some_and(u8::is_ascii_whitespace) {
            return Err(bad(format!("PGM (P5) header does not end with whitespace at byte {at}")));
        }
        let body = &bytes[at + 1..];
        let wide = maxval > 255;
        let need = cells * if wide { 2 } else { 1 };
        if body.len() < need {
            return Err(bad(format!(
                "PGM (P5) is cut short: {} bytes of pixels, {need} needed for {width} × {height}",
                body.len()
            )));
        }
        if wide {
            body[..need]
                .chunks_exact(2)
                .map(|p| scale(u64::from(u16::from_be_bytes([p[0], p[1]])).min(maxval)))
                .collect()
        } else {
            body[..need].iter().map(|&v| scale(u64::from(v).min(maxval))).collect()
        }
    };
    Ok(Gray { width: width as u32, height: height as u32, pixels, alpha: None })
}

fn png(bytes: &[u8], max_cells: u64) -> Result<Gray, WorldError> {
    use ::png::{ColorType, Decoder, Limits, Transformations};
    // Room for the decoded image at 8 bits and 4 channels, no more.
    let limits =
        Limits { bytes: usize::try_from(max_cells.saturating_mul(8)).unwrap_or(usize::MAX) };
    let mut decoder = Decoder::new_with_limits(std::io::Cursor::new(bytes), limits);
    decoder.set_transformations(Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(|e| bad(format!("PNG: {e}")))?;
    let (width, height) = reader.info().size();
    check_size(u64::from(width), u64::from(height), max_cells)?;
    let size = reader.output_buffer_size().ok_or_else(|| bad("PNG: too large to decode"))?;
    let mut buffer = vec![0u8; size];
    let frame = reader.next_frame(&mut buffer).map_err(|e| bad(format!("PNG: {e}")))?;
    let (color, _) = reader.output_color_type();
    let channels = match color {
        ColorType::Grayscale => 1,
        ColorType::GrayscaleAlpha => 2,
        ColorType::Rgb => 3,
        ColorType::Rgba => 4,
        ColorType::Indexed => return Err(bad("PNG: a palette image did not expand")),
    };
    let line = frame.line_size;
    let has_alpha = channels == 2 || channels == 4;
    let colours = if has_alpha { channels - 1 } else { channels };
    let cells = width as usize * height as usize;
    let mut pixels = Vec::with_capacity(cells);
    let mut alpha = has_alpha.then(|| Vec::with_capacity(cells));
    for row in 0..height as usize {
        let data = buffer.get(row * line..row * line + width as usize * channels);
        let data = data.ok_or_else(|| bad("PNG: the frame is shorter than its size"))?;
        for px in data.chunks_exact(channels) {
            let sum: u32 = px[..colours].iter().map(|&c| u32::from(c)).sum();
            pixels.push(((sum + colours as u32 / 2) / colours as u32) as u8);
            if let Some(a) = &mut alpha {
                a.push(px[channels - 1]);
            }
        }
    }
    Ok(Gray { width, height, pixels, alpha })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_and_ascii_pgm_read_alike() {
        let p5 = b"P5\n# a comment\n3 2\n255\n\x00\x80\xff\xff\x00\x10".to_vec();
        let p2 = b"P2 3 2 255\n0 128 255\n255 0 16\n".to_vec();
        let (a, b) = (decode(&p5, 100).unwrap(), decode(&p2, 100).unwrap());
        assert_eq!(a, b);
        assert_eq!((a.width, a.height), (3, 2));
        assert_eq!(a.pixels, [0, 128, 255, 255, 0, 16]);
        // 16-bit P5 scales to 8 bits.
        let wide = b"P5 1 1 65535 \xff\xff".to_vec();
        assert_eq!(decode(&wide, 1).unwrap().pixels, [255]);
    }

    #[test]
    fn bad_images_are_errors_not_panics() {
        let cut = b"P5 10 10 255\n\x00\x00".to_vec();
        assert!(decode(&cut, 1000).unwrap_err().to_string().contains("cut short"));
        let short = b"P2 2 2 255\n0 0 0".to_vec();
        assert!(decode(&short, 1000).unwrap_err().to_string().contains("3 of its 4"));
        assert!(decode(b"P2 2 1 10\n0 11", 1000).is_err());
        assert!(decode(b"P5 2 1 0\n\x00\x00", 1000).is_err());
        assert!(decode(b"P5", 1000).is_err());
        assert!(decode(b"GIF89a", 1000).is_err());
        assert!(decode(b"\x89PNG\r\n\x1a\n garbage", 1000).is_err());
        let whole = b"P5 3 2 255\n\x00\x80\xff\xff\x00\x10";
        for n in 0..whole.len() {
            assert!(decode(&whole[..n], 100).is_err(), "{n} bytes");
        }
    }

    #[test]
    fn a_huge_header_is_refused_before_allocating() {
        let e = decode(b"P5 100000 100000 255\n", 1 << 22).unwrap_err();
        let WorldError::Limit { field, source } = &e else { panic!("{e}") };
        assert_eq!((field.as_str(), source.limit), ("image", "max_raster_cells"));
        assert_eq!(source.value, 1e10);
        assert!(e.to_string().contains("100000 × 100000"), "{e}");
    }

    #[test]
    fn png_grey_and_colour() {
        let mut bytes = Vec::new();
        {
            let mut enc = ::png::Encoder::new(&mut bytes, 2, 1);
            enc.set_color(::png::ColorType::Rgb);
            enc.set_depth(::png::BitDepth::Eight);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&[0, 0, 0, 30, 60, 90]).unwrap();
        }
        let g = decode(&bytes, 10).unwrap();
        assert_eq!((g.width, g.height, g.pixels.clone()), (2, 1, vec![0, 60]));
        assert!(decode(&bytes, 1).is_err());
    }
}
