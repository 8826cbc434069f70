//! The few raster primitives the heat maps need (blocks, frames, dots,
//! clipped lines, 8×8 bitmap text) over an RGB buffer that encodes to PNG,
//! so the figures need no drawing crate. Every write is bounds-checked:
//! off-canvas pixels are dropped, never a panic.

use std::io::Write;

use font8x8::legacy::BASIC_LEGACY;

use super::RenderError;

pub type Rgb = [u8; 3];

/// Largest side a picture may have, pixels.
pub const MAX_SIDE_PX: usize = 16_384;

pub struct Canvas {
    pub width: usize,
    pub height: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `background`.
    pub fn new(width: usize, height: usize, background: Rgb) -> Result<Self, RenderError> {
        if width > MAX_SIDE_PX || height > MAX_SIDE_PX {
            return Err(RenderError::TooLarge { width, height });
        }
        Ok(Self { width, height, rgb: background.repeat(width * height) })
    }

    pub fn put(&mut self, x: usize, y: usize, c: Rgb) {
        if x < self.width && y < self.height {
            let i = 3 * (y * self.width + x);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    pub fn fill(&mut self, x: usize, y: usize, w: usize, h: usize, c: Rgb) {
        for yy in y..y.saturating_add(h).min(self.height) {
            for xx in x..x.saturating_add(w).min(self.width) {
                self.put(xx, yy, c);
            }
        }
    }

    /// A rectangle outline `t` pixels thick, inside `(x, y, w, h)`.
    pub fn frame(&mut self, x: usize, y: usize, w: usize, h: usize, t: usize, c: Rgb) {
        self.fill(x, y, w, t, c);
        self.fill(x, (y + h).saturating_sub(t), w, t, c);
        self.fill(x, y, t, h, c);
        self.fill((x + w).saturating_sub(t), y, t, h, c);
    }

    /// A filled disc in a thin `ring` so it stands out on any colour.
    pub fn disc(&mut self, (cx, cy): (f64, f64), r: f64, c: Rgb, ring: Rgb) {
        let span = |v: f64| (v - r - 2.0).max(0.0) as usize..=(v + r + 2.0).max(0.0) as usize;
        for y in span(cy) {
            for x in span(cx) {
                let d = (x as f64 + 0.5 - cx).hypot(y as f64 + 0.5 - cy);
                if d <= r {
                    self.put(x, y, c);
                } else if d <= r + 1.5 {
                    self.put(x, y, ring);
                }
            }
        }
    }

    /// ASCII text, top-left at `(x, y)`, each font pixel `scale` pixels.
    pub fn text(&mut self, x: usize, y: usize, s: &str, scale: usize, c: Rgb) {
        for (i, ch) in s.chars().enumerate() {
            let glyph = BASIC_LEGACY[if ch.is_ascii() { ch as usize } else { '?' as usize }];
            for (gy, bits) in glyph.iter().enumerate() {
                // font8x8 stores the leftmost pixel in bit 0.
                for gx in (0..8).filter(|b| bits & (1 << b) != 0) {
                    self.fill(x + (8 * i + gx) * scale, y + gy * scale, scale, scale, c);
                }
            }
        }
    }

    /// A 2 px line from `a` to `b`, clipped to `rect = (x0, y0, x1, y1)`.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), rect: (f64, f64, f64, f64), c: Rgb) {
        let Some((a, b)) = clip(a, b, rect) else {
            return;
        };
        let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize;
        for s in 0..=steps {
            let f = if steps == 0 { 0.0 } else { s as f64 / steps as f64 };
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            self.fill(x as usize, y as usize, 2, 2, c);
        }
    }

    pub fn encode(&self, out: impl Write) -> Result<(), RenderError> {
        let too_large = || RenderError::TooLarge { width: self.width, height: self.height };
        let w = u32::try_from(self.width).map_err(|_| too_large())?;
        let h = u32::try_from(self.height).map_err(|_| too_large())?;
        let mut encoder = png::Encoder::new(out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&self.rgb)?;
        writer.finish()?;
        Ok(())
    }
}

/// Liang–Barsky: the part of segment `a`–`b` inside `(x0, y0, x1, y1)`,
/// `None` if there is none or a coordinate is not finite.
fn clip(
    a: (f64, f64),
    b: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [(-dx, a.0 - x0), (dx, x1 - a.0), (-dy, a.1 - y0), (dy, y1 - a.1)] {
        if !(p.is_finite() && q.is_finite()) {
            return None;
        }
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    (t0 <= t1).then_some(((a.0 + t0 * dx, a.1 + t0 * dy), (a.0 + t1 * dx, a.1 + t1 * dy)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_keeps_inside_part_only() {
        let rect = (0.0, 0.0, 10.0, 10.0);
        assert_eq!(clip((-10.0, 5.0), (20.0, 5.0), rect), Some(((0.0, 5.0), (10.0, 5.0))));
        assert_eq!(clip((-10.0, -5.0), (20.0, -5.0), rect), None);
        assert_eq!(clip((f64::NAN, 5.0), (2.0, 5.0), rect), None);
    }

    #[test]
    fn off_canvas_writes_are_dropped() {
        let mut c = Canvas::new(4, 4, [0; 3]).expect("small");
        let at = |c: &Canvas, x: usize, y: usize| c.rgb[3 * (y * 4 + x)];
        c.fill(2, 2, usize::MAX, usize::MAX, [9; 3]);
        assert_eq!((at(&c, 3, 3), at(&c, 1, 1)), (9, 0));
        // Non-ASCII draws as '?', whose top row is 0x1E: pixels 1..=4.
        c.text(0, 0, "é", 1, [7; 3]);
        assert_eq!((at(&c, 0, 0), at(&c, 1, 0)), (0, 7));
    }
}
