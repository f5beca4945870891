//! Image outputs of a render: an RGBA PNG, a heat map of per-pixel step (or query) counts with a
//! labelled colour bar, and an OpenEXR file of the per-pixel numbers (depth, steps, queries).
//!
//! Everything here takes plain row-major slices (`y · width + x`, top row first) so it does not
//! depend on the renderer's types. Choices made here:
//! - The heat map uses viridis (perceptually uniform, lightness rising monotonically, readable by
//!   colour-blind viewers), scaled from 0 to `max`; counts above `max` saturate. Its colour bar
//!   carries tick labels 0, ⌊max/2⌋ and max and an optional title, drawn with a built-in 3×5 pixel
//!   font (digits, A–Z and a little punctuation) scaled with the image height, so the PNG explains
//!   itself without a font crate or a legend file.
//! - The EXR holds single-precision float channels `Z` (depth along the ray in normalised units;
//!   a miss is +∞), `steps`, `sdf_queries` and `value_queries`, ZIP-compressed (lossless). Counts
//!   are exact up to 2²⁴ per pixel, far beyond any `max_steps` a renderer uses.
//! - Every file is encoded in memory and then written atomically, like a `.nif`
//!   ([`nif_core::files`]): an existing image survives a crash or `kill -9` mid-write.

use std::path::{Path, PathBuf};

/// What can go wrong writing an output image.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file could not be created or written.
    #[error("{path}: {error}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The underlying error (in the message, so not also its `source`: an error chain
        /// printed whole would say it twice).
        error: std::io::Error,
    },
    /// The encoder refused the image (e.g. a zero-sized image).
    #[error("{path}: cannot encode the image: {problem}")]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// What the encoder said.
        problem: String,
    },
    /// A per-pixel slice whose length is not `width × height`.
    #[error("{what} has {found} values, but the image needs {expected} (width × height)")]
    Size {
        /// Which slice is wrong.
        what: &'static str,
        /// `width × height`.
        expected: usize,
        /// The slice's length.
        found: usize,
    },
}

/// `Result` with [`OutputError`].
pub type Result<T> = std::result::Result<T, OutputError>;

/// `width × height` as a length, or a [`OutputError::Size`] if it does not fit in memory.
fn pixel_count(width: u32, height: u32, what: &'static str) -> Result<usize> {
    usize::try_from(u64::from(width) * u64::from(height)).map_err(|_| OutputError::Size {
        what,
        expected: usize::MAX,
        found: 0,
    })
}

/// Checks that a per-pixel slice has `width × height` entries.
fn check_len(len: usize, width: u32, height: u32, what: &'static str) -> Result<()> {
    let expected = pixel_count(width, height, what)?;
    if len == expected {
        Ok(())
    } else {
        Err(OutputError::Size {
            what,
            expected,
            found: len,
        })
    }
}

fn check_nonempty(path: &Path, width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(OutputError::Encode {
            path: path.to_path_buf(),
            problem: format!("a {width}×{height} image has no pixels"),
        });
    }
    Ok(())
}

/// Writes an 8-bit sRGB RGBA PNG of `width × height` pixels (row-major, top row first),
/// atomically (`write_encoded`).
pub fn write_png(path: &Path, width: u32, height: u32, rgba: &[[u8; 4]]) -> Result<()> {
    check_len(rgba.len(), width, height, "the RGBA pixel slice")?;
    check_nonempty(path, width, height)?;
    let mut png = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut png),
        rgba.as_flattened(),
        width,
        height,
        image::ExtendedColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .map_err(|e| OutputError::Encode {
        path: path.to_path_buf(),
        problem: e.to_string(),
    })?;
    write_encoded(path, &png)
}

/// Writes an encoded image as every output of nif is written
/// ([`nif_core::files::write_atomically`]): to a temporary file renamed over `path`, so a crash
/// or `kill -9` leaves the old image or the new one, never a torn file; a new file gets mode
/// `0666` less the umask.
fn write_encoded(path: &Path, bytes: &[u8]) -> Result<()> {
    nif_core::files::write_atomically(path, bytes).map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        error: source,
    })
}

/// Viridis sampled at t = 0, 0.1, …, 1 (matplotlib's map; the values of R's `viridis(11)`).
/// Eleven points interpolated linearly stay within a couple of levels of the full 256-entry table.
const VIRIDIS: [[u8; 3]; 11] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x25, 0x76],
    [0x41, 0x44, 0x87],
    [0x35, 0x60, 0x8d],
    [0x2a, 0x78, 0x8e],
    [0x21, 0x90, 0x8c],
    [0x22, 0xa8, 0x84],
    [0x43, 0xbf, 0x71],
    [0x7a, 0xd1, 0x51],
    [0xbb, 0xdf, 0x27],
    [0xfd, 0xe7, 0x25],
];

/// The viridis colour at `t ∈ [0, 1]` (clamped; NaN maps to 0), opaque.
pub fn viridis(t: f32) -> [u8; 4] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f32;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |c: usize| (f32::from(a[c]) + f * (f32::from(b[c]) - f32::from(a[c]))).round() as u8;
    [mix(0), mix(1), mix(2), 255]
}

/// Background of the colour-bar panel and of any rows added below a short image.
const BACKGROUND: [u8; 4] = [24, 24, 24, 255];
/// Colour of the tick marks, labels and title.
const INK: [u8; 4] = [235, 235, 235, 255];

/// A 3×5 glyph: five rows of three bits, most significant bit on the left.
type Glyph = [u8; 5];

/// The pixel font: digits, capitals and the punctuation labels are likely to use.
fn glyph(c: char) -> Glyph {
    match c.to_ascii_uppercase() {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b001, 0b001, 0b001],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        'A' => [0b010, 0b101, 0b111, 0b101, 0b101],
        'B' => [0b110, 0b101, 0b110, 0b101, 0b110],
        'C' => [0b011, 0b100, 0b100, 0b100, 0b011],
        'D' => [0b110, 0b101, 0b101, 0b101, 0b110],
        'E' => [0b111, 0b100, 0b110, 0b100, 0b111],
        'F' => [0b111, 0b100, 0b110, 0b100, 0b100],
        'G' => [0b011, 0b100, 0b101, 0b101, 0b011],
        'H' => [0b101, 0b101, 0b111, 0b101, 0b101],
        'I' => [0b111, 0b010, 0b010, 0b010, 0b111],
        'J' => [0b001, 0b001, 0b001, 0b101, 0b010],
        'K' => [0b101, 0b101, 0b110, 0b101, 0b101],
        'L' => [0b100, 0b100, 0b100, 0b100, 0b111],
        'M' => [0b101, 0b111, 0b111, 0b101, 0b101],
        'N' => [0b110, 0b101, 0b101, 0b101, 0b101],
        'O' => [0b010, 0b101, 0b101, 0b101, 0b010],
        'P' => [0b110, 0b101, 0b110, 0b100, 0b100],
        'Q' => [0b010, 0b101, 0b101, 0b110, 0b011],
        'R' => [0b110, 0b101, 0b110, 0b101, 0b101],
        'S' => [0b011, 0b100, 0b010, 0b001, 0b110],
        'T' => [0b111, 0b010, 0b010, 0b010, 0b010],
        'U' => [0b101, 0b101, 0b101, 0b101, 0b111],
        'V' => [0b101, 0b101, 0b101, 0b101, 0b010],
        'W' => [0b101, 0b101, 0b111, 0b111, 0b101],
        'X' => [0b101, 0b101, 0b010, 0b101, 0b101],
        'Y' => [0b101, 0b101, 0b010, 0b010, 0b010],
        'Z' => [0b111, 0b001, 0b010, 0b100, 0b111],
        ' ' => [0; 5],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        '=' => [0b000, 0b111, 0b000, 0b111, 0b000],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        ',' => [0b000, 0b000, 0b000, 0b010, 0b100],
        ':' => [0b000, 0b010, 0b000, 0b010, 0b000],
        '_' => [0b000, 0b000, 0b000, 0b000, 0b111],
        '/' => [0b001, 0b001, 0b010, 0b100, 0b100],
        '%' => [0b101, 0b001, 0b010, 0b100, 0b101],
        '(' => [0b001, 0b010, 0b010, 0b010, 0b001],
        ')' => [0b100, 0b010, 0b010, 0b010, 0b100],
        '×' | '*' => [0b000, 0b101, 0b010, 0b101, 0b000],
        _ => [0b111, 0b001, 0b010, 0b000, 0b010], // '?'
    }
}

/// An RGBA canvas to draw the colour bar on.
struct Canvas {
    width: u32,
    height: u32,
    px: Vec<[u8; 4]>,
}

impl Canvas {
    fn fill_rect(&mut self, x: u32, y: u32, w: u32, h: u32, c: [u8; 4]) {
        for yy in y..(y + h).min(self.height) {
            for xx in x..(x + w).min(self.width) {
                self.px[(yy as usize) * self.width as usize + xx as usize] = c;
            }
        }
    }

    /// Draws `text` with its top-left corner at (x, y), each font pixel `scale` pixels wide.
    fn text(&mut self, x: u32, y: u32, text: &str, scale: u32, c: [u8; 4]) {
        for (k, ch) in text.chars().enumerate() {
            let g = glyph(ch);
            let gx = x + k as u32 * 4 * scale;
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) != 0 {
                        let px = gx + col * scale;
                        let py = y + row as u32 * scale;
                        self.fill_rect(px, py, scale, scale, c);
                    }
                }
            }
        }
    }
}

/// Pixel width of `chars` characters of the font at `scale` (no trailing gap).
fn text_width(chars: usize, scale: u32) -> u32 {
    if chars == 0 {
        0
    } else {
        (chars as u32 * 4 - 1) * scale
    }
}

/// The heat map of `values` (e.g. queries per pixel) with a colour bar appended on the right, as
/// `(pixels, out width, out height, scale max)`. `max` = `None` scales to the largest value (at
/// least 1). The image keeps its pixels at the top left; the output is wider by the colour-bar
/// panel and, for images shorter than the bar needs, taller (padded with the background).
pub fn heatmap_rgba(
    values: &[u32],
    width: u32,
    height: u32,
    max: Option<u32>,
) -> Result<(Vec<[u8; 4]>, u32, u32, u32)> {
    render_heatmap(values, width, height, max, "")
}

fn render_heatmap(
    values: &[u32],
    width: u32,
    height: u32,
    max: Option<u32>,
    title: &str,
) -> Result<(Vec<[u8; 4]>, u32, u32, u32)> {
    check_len(values.len(), width, height, "the per-pixel count slice")?;
    let scale_max = max
        .unwrap_or_else(|| values.iter().copied().max().unwrap_or(0))
        .max(1);

    // Layout, in font pixels of size s: the font grows with the image so the labels stay legible.
    let s = (height / 160).clamp(1, 6);
    let glyph_h = 5 * s;
    let half = glyph_h.div_ceil(2);
    let pad = 2 * s;
    let gap = 3 * s;
    let bar_w = 6 * s;
    let tick_w = 2 * s;
    let mid = scale_max / 2;
    let labels: Vec<u32> = if mid > 0 && mid < scale_max {
        vec![0, mid, scale_max]
    } else {
        vec![0, scale_max]
    };
    let label_chars = labels
        .iter()
        .map(|v| v.to_string().len())
        .max()
        .unwrap_or(1);
    let label_w = text_width(label_chars, s);
    let title_w = text_width(title.chars().count(), s);
    let panel_w = (bar_w + tick_w + s + label_w).max(title_w);
    let out_w = width
        .checked_add(gap + panel_w + pad)
        .ok_or(OutputError::Size {
            what: "the heat map's width",
            expected: (u32::MAX - gap - panel_w - pad) as usize,
            found: width as usize,
        })?;
    let title_h = if title.is_empty() { 0 } else { glyph_h + pad };
    let bar_top = pad + title_h + half;
    // Room for the mid label a third of the way along in the worst case (max = 3).
    let min_bar = 18 * s;
    let out_h = height.max(bar_top + min_bar + half + pad + 1);
    let bar_bottom = out_h - 1 - pad - half; // inclusive
    let bar_len = bar_bottom - bar_top;

    let out_px = pixel_count(out_w, out_h, "the heat map")?;
    let mut canvas = Canvas {
        width: out_w,
        height: out_h,
        px: vec![BACKGROUND; out_px],
    };
    let (w, sm) = (width as usize, scale_max as f32);
    for (y, row) in values.chunks(w.max(1)).enumerate() {
        let dst = y * out_w as usize;
        for (x, &v) in row.iter().enumerate() {
            canvas.px[dst + x] = viridis(v.min(scale_max) as f32 / sm);
        }
    }
    let bar_x = width + gap;
    for y in bar_top..=bar_bottom {
        let t = (bar_bottom - y) as f32 / bar_len as f32;
        canvas.fill_rect(bar_x, y, bar_w, 1, viridis(t));
    }
    for &v in &labels {
        let y =
            bar_bottom - (f64::from(v) / f64::from(scale_max) * f64::from(bar_len)).round() as u32;
        let tick_y = y.saturating_sub(s / 2);
        canvas.fill_rect(bar_x + bar_w, tick_y, tick_w, s, INK);
        let text_y = y.saturating_sub(glyph_h / 2);
        canvas.text(bar_x + bar_w + tick_w + s, text_y, &v.to_string(), s, INK);
    }
    if !title.is_empty() {
        canvas.text(bar_x, pad, title, s, INK);
    }
    Ok((canvas.px, out_w, out_h, scale_max))
}

/// Writes the heat map of `steps` (see [`heatmap_rgba`]) as a PNG, with `label` (e.g. "steps")
/// as the colour bar's title.
pub fn write_heatmap_png(
    path: &Path,
    width: u32,
    height: u32,
    steps: &[u32],
    max: Option<u32>,
    label: &str,
) -> Result<()> {
    check_nonempty(path, width, height)?;
    let (rgba, w, h, _) = render_heatmap(steps, width, height, max, label)?;
    write_png(path, w, h, &rgba)
}

/// Writes an OpenEXR file with the float channels `Z` (depth, +∞ for a miss), `steps`,
/// `sdf_queries` and `value_queries`, each `width × height` row-major, atomically (see
/// [`write_png`]).
pub fn write_exr(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
    steps: &[u32],
    sdf_queries: &[u32],
    value_queries: &[u32],
) -> Result<()> {
    use exr::prelude::*;

    check_len(depth.len(), width, height, "the depth slice")?;
    check_len(steps.len(), width, height, "the steps slice")?;
    check_len(sdf_queries.len(), width, height, "the sdf_queries slice")?;
    check_len(
        value_queries.len(),
        width,
        height,
        "the value_queries slice",
    )?;
    check_nonempty(path, width, height)?;
    let counts = |v: &[u32]| FlatSamples::F32(v.iter().map(|&c| c as f32).collect());
    let channels = vec![
        AnyChannel::new("Z", FlatSamples::F32(depth.to_vec())),
        AnyChannel::new("steps", counts(steps)),
        AnyChannel::new("sdf_queries", counts(sdf_queries)),
        AnyChannel::new("value_queries", counts(value_queries)),
    ];
    let attributes = LayerAttributes {
        software_name: Text::new_or_none(format!("nif {}", env!("CARGO_PKG_VERSION"))),
        comments: Text::new_or_none(
            "Z: depth along the ray in normalised units (inf = miss); steps, sdf_queries, \
             value_queries: per-pixel counts",
        ),
        ..LayerAttributes::default()
    };
    let layer = Layer::new(
        (width as usize, height as usize),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    let mut exr = Vec::new();
    Image::from_layer(layer)
        .write()
        .to_buffered(std::io::Cursor::new(&mut exr))
        .map_err(|e| OutputError::Encode {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })?;
    write_encoded(path, &exr)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Relative luminance (Rec. 709 weights on linearised sRGB).
    fn luminance(c: [u8; 4]) -> f64 {
        let lin = |v: u8| {
            let v = f64::from(v) / 255.0;
            if v <= 0.04045 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        };
        0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2])
    }

    #[test]
    fn viridis_hits_its_control_points_and_clamps() {
        assert_eq!(viridis(0.0), [0x44, 0x01, 0x54, 255]);
        assert_eq!(viridis(0.5), [0x21, 0x90, 0x8c, 255]);
        assert_eq!(viridis(1.0), [0xfd, 0xe7, 0x25, 255]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f32::NAN), viridis(0.0));
        assert_eq!(viridis(f32::INFINITY), viridis(1.0));
    }

    /// CIE L* lightness (0–100) of a colour, from its relative luminance.
    fn lightness(c: [u8; 4]) -> f64 {
        let y = luminance(c);
        if y > 216.0 / 24389.0 {
            116.0 * y.cbrt() - 16.0
        } else {
            y * 24389.0 / 27.0
        }
    }

    #[test]
    fn colour_scale_is_monotone_in_luminance() {
        // The control points rise strictly.
        let points: Vec<f64> = VIRIDIS
            .iter()
            .map(|c| luminance([c[0], c[1], c[2], 255]))
            .collect();
        assert!(points.windows(2).all(|p| p[1] > p[0]), "{points:?}");
        // Between them, rounding to 8 bits can dip by at most one level (~0.3 L* here, where one
        // channel falls while another has not yet stepped up); a real reversal is far larger.
        let mut best = lightness(viridis(0.0));
        for i in 1..=1000 {
            let t = i as f32 / 1000.0;
            let l = lightness(viridis(t));
            assert!(l >= best - 0.5, "lightness drops at t = {t}: {best} → {l}");
            best = best.max(l);
        }
        assert!(lightness(viridis(1.0)) - lightness(viridis(0.0)) > 70.0);
    }

    #[test]
    fn heatmap_pixels_and_colour_bar_follow_the_scale() {
        let (w, h) = (40u32, 200u32);
        let values: Vec<u32> = (0..w * h).map(|i| (i % w) * 3).collect(); // 0..=117 along x
        let (px, ow, oh, max) = heatmap_rgba(&values, w, h, None).unwrap();
        assert_eq!(max, 117);
        assert_eq!((px.len(), oh), ((ow * oh) as usize, h));
        assert!(ow > w + 10, "no room for a colour bar: {ow}");
        // The image part: each pixel is the colour of its value.
        for y in [0, 77, h - 1] {
            for x in 0..w {
                let v = values[(y * w + x) as usize];
                assert_eq!(
                    px[(y * ow + x) as usize],
                    viridis(v as f32 / 117.0),
                    "({x}, {y})"
                );
            }
        }
        // Luminance rises along x in the image and upwards along the bar.
        let lum_x: Vec<f64> = (0..w).map(|x| lightness(px[x as usize])).collect();
        assert!(lum_x.windows(2).all(|p| p[1] >= p[0] - 0.5));
        let bar_x = (w + 4..ow)
            .find(|&x| px[(h / 2 * ow + x) as usize] != BACKGROUND)
            .unwrap();
        let column: Vec<[u8; 4]> = (0..oh)
            .map(|y| px[(y * ow + bar_x) as usize])
            .filter(|&c| c != BACKGROUND)
            .collect();
        assert!(
            column.len() > (h as usize) * 3 / 4,
            "bar is {} px",
            column.len()
        );
        assert_eq!(column[0], viridis(1.0), "the top of the bar is the maximum");
        assert_eq!(*column.last().unwrap(), viridis(0.0), "the bottom is zero");
        let lum: Vec<f64> = column.iter().map(|&c| luminance(c)).collect();
        assert!(
            lum.windows(2).all(|p| p[1] <= p[0] + 1e-4),
            "bar not monotone"
        );
        // There are labels: ink to the right of the bar.
        let ink = px.iter().filter(|&&c| c == INK).count();
        assert!(ink > 20, "only {ink} ink pixels");
    }

    #[test]
    fn heatmap_max_saturates_and_defaults() {
        let values = [0, 5, 10, 20];
        let (px, ow, _, max) = heatmap_rgba(&values, 4, 1, Some(10)).unwrap();
        assert_eq!(max, 10);
        assert_eq!(px[2], viridis(1.0));
        assert_eq!(px[3], viridis(1.0), "above max saturates");
        assert_eq!(px[1], viridis(0.5));
        assert!(ow > 4);
        // All zero: the scale is 0..1, not a division by zero.
        let (px, _, oh, max) = heatmap_rgba(&[0; 6], 3, 2, None).unwrap();
        assert_eq!(max, 1);
        assert_eq!(px[0], viridis(0.0));
        assert!(oh > 2, "a short image grows to fit the bar: {oh}");
    }

    /// Renders the digits with the font and reads them back by matching glyphs, so the labels are
    /// checked to say the scale's numbers.
    fn read_text(px: &[[u8; 4]], ow: u32, x0: u32, y0: u32, chars: usize, s: u32) -> String {
        let mut out = String::new();
        for k in 0..chars as u32 {
            let mut g: Glyph = [0; 5];
            for (row, bits) in g.iter_mut().enumerate() {
                for col in 0..3u32 {
                    let x = x0 + (k * 4 + col) * s;
                    let y = y0 + row as u32 * s;
                    if px[(y * ow + x) as usize] == INK {
                        *bits |= 0b100 >> col;
                    }
                }
            }
            out.push("0123456789".chars().find(|&c| glyph(c) == g).unwrap_or('?'));
        }
        out
    }

    #[test]
    fn colour_bar_labels_say_min_mid_and_max() {
        let (w, h) = (10u32, 100u32);
        let (px, ow, _, max) = heatmap_rgba(&vec![3; 1000], w, h, Some(250)).unwrap();
        assert_eq!(max, 250);
        // Find every row where a label starts: the first ink row of each run, right of the ticks.
        let s = 1;
        let text_x = w + 3 * s + 6 * s + 2 * s + s;
        let ink_row = |y: u32| (text_x..ow).any(|x| px[(y * ow + x) as usize] == INK);
        let mut starts = Vec::new();
        for y in 0..h {
            if ink_row(y) && (y == 0 || !ink_row(y - 1)) {
                starts.push(y);
            }
        }
        let read: Vec<String> = starts
            .iter()
            .map(|&y| {
                read_text(&px, ow, text_x, y, 3, s)
                    .trim_end_matches('?')
                    .to_string()
            })
            .collect();
        assert_eq!(read, vec!["250", "125", "0"]);
    }

    #[test]
    fn png_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let (w, h) = (7u32, 3u32);
        let rgba: Vec<[u8; 4]> = (0..w * h)
            .map(|i| [i as u8 * 10, 255 - i as u8, (i * i) as u8, 128 + i as u8])
            .collect();
        write_png(&path, w, h, &rgba).unwrap();
        let back = image::open(&path).unwrap().to_rgba8();
        assert_eq!(back.dimensions(), (w, h));
        for (i, p) in back.pixels().enumerate() {
            assert_eq!(p.0, rgba[i], "pixel {i}");
        }
        // The heat-map PNG opens and has the colour bar's extra width.
        let hm = dir.path().join("steps.png");
        let steps: Vec<u32> = (0..w * h).collect();
        write_heatmap_png(&hm, w, h, &steps, None, "steps").unwrap();
        let back = image::open(&hm).unwrap().to_rgba8();
        let (rgba, ow, oh, _) = render_heatmap(&steps, w, h, None, "steps").unwrap();
        assert_eq!(back.dimensions(), (ow, oh));
        assert!(ow >= w + text_width(5, 1));
        assert_eq!(back.as_raw().as_slice(), rgba.as_flattened());
    }

    #[test]
    fn images_replace_old_files_whole_and_leave_no_temporary_files() {
        let dir = tempfile::tempdir().unwrap();
        let (png, exr) = (dir.path().join("a.png"), dir.path().join("a.exr"));
        std::fs::write(&png, b"an old image").unwrap();
        std::fs::write(&exr, b"an old exr").unwrap();
        write_png(&png, 2, 1, &[[1, 2, 3, 4], [5, 6, 7, 8]]).unwrap();
        write_exr(&exr, 2, 1, &[0.5, f32::INFINITY], &[1, 2], &[3, 4], &[5, 6]).unwrap();
        assert_eq!(image::open(&png).unwrap().to_rgba8().dimensions(), (2, 1));
        assert!(exr::prelude::read_first_flat_layer_from_file(&exr).is_ok());
        let mut names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        assert_eq!(names, ["a.exr", "a.png"].map(std::ffi::OsString::from));
    }

    #[test]
    fn exr_round_trips_every_channel() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frame.exr");
        let (w, h) = (5u32, 3u32); // not square, so a transposition would show
        let n = (w * h) as usize;
        let depth: Vec<f32> = (0..n)
            .map(|i| {
                if i % 4 == 0 {
                    f32::INFINITY
                } else {
                    0.1 + i as f32 * 0.013
                }
            })
            .collect();
        let steps: Vec<u32> = (0..n as u32).map(|i| i * 7 + 1).collect();
        let sdf: Vec<u32> = (0..n as u32).map(|i| 1000 + i).collect();
        let val: Vec<u32> = (0..n as u32).map(|i| (1 << 20) + 3 * i).collect();
        write_exr(&path, w, h, &depth, &steps, &sdf, &val).unwrap();

        let image = exr::prelude::read_first_flat_layer_from_file(&path).unwrap();
        let layer = &image.layer_data;
        assert_eq!(layer.size, exr::math::Vec2(w as usize, h as usize));
        let channel = |name: &str| -> Vec<f32> {
            let c = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.eq(name))
                .unwrap_or_else(|| panic!("no channel {name}"));
            match &c.sample_data {
                exr::prelude::FlatSamples::F32(v) => v.clone(),
                other => panic!("channel {name} is not f32: {other:?}"),
            }
        };
        let z = channel("Z");
        for i in 0..n {
            assert_eq!(z[i].to_bits(), depth[i].to_bits(), "Z[{i}]");
        }
        for (name, want) in [
            ("steps", &steps),
            ("sdf_queries", &sdf),
            ("value_queries", &val),
        ] {
            let got = channel(name);
            assert_eq!(got.len(), n);
            for i in 0..n {
                assert_eq!(got[i], want[i] as f32, "{name}[{i}]");
            }
        }
        assert_eq!(layer.channel_data.list.len(), 4);
    }

    #[test]
    fn mismatched_lengths_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x");
        let e = write_png(&p, 4, 4, &[[0; 4]; 15]).unwrap_err();
        assert!(
            matches!(
                e,
                OutputError::Size {
                    expected: 16,
                    found: 15,
                    ..
                }
            ),
            "{e}"
        );
        let e = heatmap_rgba(&[1; 5], 2, 2, None).unwrap_err();
        assert!(
            matches!(
                e,
                OutputError::Size {
                    expected: 4,
                    found: 5,
                    ..
                }
            ),
            "{e}"
        );
        let e = write_heatmap_png(&p, 2, 2, &[1; 3], None, "steps").unwrap_err();
        assert!(matches!(e, OutputError::Size { .. }), "{e}");
        let ok = [0u32; 6];
        let z = [0f32; 6];
        let e = write_exr(&p, 3, 2, &z, &ok, &ok[..5], &ok).unwrap_err();
        assert!(e.to_string().contains("sdf_queries"), "{e}");
        let e = write_exr(&p, 3, 2, &z[..1], &ok, &ok, &ok).unwrap_err();
        assert!(e.to_string().contains("depth"), "{e}");
        // Nothing was written by a refused call.
        assert!(!p.exists());
        // Zero-sized images are refused by name, not by a panic in an encoder.
        assert!(matches!(
            write_png(&p, 0, 3, &[]),
            Err(OutputError::Encode { .. })
        ));
        assert!(matches!(
            write_exr(&p, 0, 0, &[], &[], &[], &[]),
            Err(OutputError::Encode { .. })
        ));
        // A directory that does not exist is an I/O error naming the path.
        let bad = dir.path().join("missing/dir/a.png");
        match write_png(&bad, 1, 1, &[[0; 4]]) {
            Err(OutputError::Io { path, .. }) => assert_eq!(path, bad),
            other => panic!("expected an I/O error, got {other:?}"),
        }
        let bad = dir.path().join("missing/dir/a.exr");
        match write_exr(&bad, 1, 1, &[0.0], &[0], &[0], &[0]) {
            Err(OutputError::Io { path, .. }) => assert_eq!(path, bad),
            other => panic!("expected an I/O error, got {other:?}"),
        }
    }
}
