//! Raster figures for the study reports: a small canvas (rectangles, lines, text, pasted maps)
//! and the two chart shapes the studies need, stacked histograms and line charts.
//!
//! Why not a plotting crate: the figures are few and simple, and drawing them here keeps them
//! identical on every machine (no system fonts, see [`super::font`]) and the PNGs small (flat
//! colours compress well), which matters because they are committed under `docs/`.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::font;
use super::StudyError;

pub const WHITE: [u8; 3] = [255, 255, 255];
pub const BLACK: [u8; 3] = [0, 0, 0];
pub const GREY: [u8; 3] = [128, 128, 128];
pub const LIGHT: [u8; 3] = [225, 225, 225];

/// Distinct colours for up to 8 series, in order.
pub const SERIES: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// An RGB image with drawing helpers; everything is clipped at the edges, so callers never
/// need to bounds-check coordinates.
pub struct Canvas {
    img: RgbImage,
}

impl Canvas {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Self {
        Canvas {
            img: RgbImage::from_pixel(width as u32, height as u32, Rgb(background)),
        }
    }

    pub fn width(&self) -> usize {
        self.img.width() as usize
    }

    pub fn height(&self) -> usize {
        self.img.height() as usize
    }

    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width() && (y as usize) < self.height() {
            self.img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    pub fn rect(&mut self, x: i64, y: i64, w: usize, h: usize, c: [u8; 3]) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.put(xx, yy, c);
            }
        }
    }

    /// A line `thick` pixels wide (a square brush along Bresenham's line).
    pub fn line(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3], thick: usize) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        let half = (thick / 2) as i64;
        loop {
            self.rect(x - half, y - half, thick.max(1), thick.max(1), c);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// Text with its top-left corner at `(x, y)`, each font pixel `scale` screen pixels.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: usize, c: [u8; 3]) {
        let s = scale.max(1) as i64;
        for (i, ch) in text.chars().enumerate() {
            let gx = x + i as i64 * (font::WIDTH as i64 + 1) * s;
            for (row, bits) in font::glyph(ch).iter().enumerate() {
                for col in 0..font::WIDTH {
                    if bits & (1 << (font::WIDTH - 1 - col)) != 0 {
                        self.rect(
                            gx + col as i64 * s,
                            y + row as i64 * s,
                            s as usize,
                            s as usize,
                            c,
                        );
                    }
                }
            }
        }
    }

    /// Text centred horizontally on `cx`.
    pub fn text_centred(&mut self, cx: i64, y: i64, text: &str, scale: usize, c: [u8; 3]) {
        let w = font::text_width(text, scale) as i64;
        self.text(cx - w / 2, y, text, scale, c);
    }

    /// Pastes `img` with its top-left at `(x, y)`, every pixel enlarged `scale` times.
    pub fn blit(&mut self, img: &RgbImage, x: i64, y: i64, scale: usize) {
        let s = scale.max(1);
        for (px, py, p) in img.enumerate_pixels() {
            self.rect(
                x + (px as usize * s) as i64,
                y + (py as usize * s) as i64,
                s,
                s,
                p.0,
            );
        }
    }

    pub fn into_image(self) -> RgbImage {
        self.img
    }

    pub fn save(self, path: &Path) -> Result<(), StudyError> {
        save_png(&self.img, path)
    }
}

pub fn save_png(img: &RgbImage, path: &Path) -> Result<(), StudyError> {
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| StudyError::Image {
            what: path.display().to_string(),
            source: e,
        })
}

/// One histogram of a stacked figure.
#[derive(Debug, Clone)]
pub struct HistPanel {
    pub label: String,
    pub values: Vec<f64>,
    pub colour: [u8; 3],
}

/// Bin counts of `values` over `[lo, hi]` in `bins` equal bins; values outside are clamped
/// into the edge bins and non-finite ones are skipped.
pub fn bin_counts(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let mut counts = vec![0usize; bins.max(1)];
    let n = counts.len();
    let span = hi - lo;
    for &v in values.iter().filter(|v| v.is_finite()) {
        let t = if span > 0.0 { (v - lo) / span } else { 0.0 };
        let b = ((t * n as f64).floor().max(0.0) as usize).min(n - 1);
        counts[b] += 1;
    }
    counts
}

const MARGIN_L: usize = 60;
const MARGIN_R: usize = 20;
const MARGIN_T: usize = 40;
const MARGIN_B: usize = 50;

fn fmt_tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 && v.abs() >= 1.0 {
        format!("{}", v.round() as i64)
    } else {
        format!("{v:.1}")
    }
}

/// Histograms stacked vertically on one x axis `[lo, hi]`, one panel per entry, each with its
/// label, sample size and a dashed line at its median.
pub fn histogram_panels(
    title: &str,
    x_label: &str,
    panels: &[HistPanel],
    lo: f64,
    hi: f64,
    bins: usize,
) -> RgbImage {
    let panel_h = 120usize;
    let plot_w = 600usize;
    let gap = 16usize;
    let h = MARGIN_T + panels.len().max(1) * (panel_h + gap) + MARGIN_B;
    let w = MARGIN_L + plot_w + MARGIN_R;
    let mut cv = Canvas::new(w, h, WHITE);
    cv.text_centred((w / 2) as i64, 12, title, 2, BLACK);
    let counts: Vec<Vec<usize>> = panels
        .iter()
        .map(|p| bin_counts(&p.values, lo, hi, bins))
        .collect();
    let ymax = counts.iter().flatten().copied().max().unwrap_or(0).max(1);
    let x_of = |v: f64| -> i64 {
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
        MARGIN_L as i64 + (t.clamp(0.0, 1.0) * plot_w as f64).round() as i64
    };
    for (k, (p, c)) in panels.iter().zip(&counts).enumerate() {
        let top = (MARGIN_T + k * (panel_h + gap)) as i64;
        let base = top + panel_h as i64;
        cv.rect(MARGIN_L as i64, top, plot_w, panel_h, [248, 248, 248]);
        let bw = plot_w as f64 / c.len() as f64;
        for (b, &n) in c.iter().enumerate() {
            let bh = (n as f64 / ymax as f64 * (panel_h - 14) as f64).round() as usize;
            let x0 = MARGIN_L as i64 + (b as f64 * bw).round() as i64;
            let x1 = MARGIN_L as i64 + ((b + 1) as f64 * bw).round() as i64;
            cv.rect(
                x0 + 1,
                base - bh as i64,
                (x1 - x0 - 1).max(1) as usize,
                bh,
                p.colour,
            );
        }
        let finite: Vec<f64> = p.values.iter().copied().filter(|v| v.is_finite()).collect();
        if let Ok(s) = crate::scoring::summarize(&finite) {
            let mx = x_of(s.median);
            let mut y = top;
            while y < base {
                cv.rect(mx - 1, y, 2, 5, BLACK);
                y += 9;
            }
        }
        cv.text(
            MARGIN_L as i64 + 6,
            top + 5,
            &format!("{} (N={})", p.label, finite.len()),
            1,
            BLACK,
        );
        // y axis: 0 and the shared maximum.
        cv.line(MARGIN_L as i64, top, MARGIN_L as i64, base, BLACK, 1);
        cv.text(MARGIN_L as i64 - 12, base - 7, "0", 1, BLACK);
        let ytxt = ymax.to_string();
        cv.text(
            MARGIN_L as i64 - 6 - font::text_width(&ytxt, 1) as i64,
            top + 14,
            &ytxt,
            1,
            BLACK,
        );
        cv.line(
            MARGIN_L as i64,
            base,
            (MARGIN_L + plot_w) as i64,
            base,
            BLACK,
            1,
        );
    }
    let axis_y = (MARGIN_T + panels.len().max(1) * (panel_h + gap) - gap) as i64;
    for i in 0..=5 {
        let v = lo + (hi - lo) * i as f64 / 5.0;
        let x = x_of(v);
        cv.line(x, axis_y, x, axis_y + 4, BLACK, 1);
        cv.text_centred(x, axis_y + 8, &fmt_tick(v), 1, BLACK);
    }
    cv.text_centred(
        (MARGIN_L + plot_w / 2) as i64,
        axis_y + 24,
        x_label,
        1,
        BLACK,
    );
    cv.text(4, 20, "COUNT", 1, GREY);
    cv.into_image()
}

/// One polyline of a line chart.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: [u8; 3],
}

/// A line chart over `x in [x0, x1]`, `y in [y0, y1]` with a legend in the lower right; an
/// optional horizontal reference line (e.g. the 95 % target).
#[allow(clippy::too_many_arguments)]
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    reference: Option<f64>,
) -> RgbImage {
    let (plot_w, plot_h) = (600usize, 360usize);
    let (w, h) = (MARGIN_L + plot_w + MARGIN_R, MARGIN_T + plot_h + MARGIN_B);
    let mut cv = Canvas::new(w, h, WHITE);
    cv.text_centred((w / 2) as i64, 12, title, 2, BLACK);
    let px = |x: f64| -> i64 {
        let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 0.0 };
        MARGIN_L as i64 + (t.clamp(0.0, 1.0) * plot_w as f64).round() as i64
    };
    let py = |y: f64| -> i64 {
        let t = if y1 > y0 { (y - y0) / (y1 - y0) } else { 0.0 };
        (MARGIN_T + plot_h) as i64 - (t.clamp(0.0, 1.0) * plot_h as f64).round() as i64
    };
    cv.rect(
        MARGIN_L as i64,
        MARGIN_T as i64,
        plot_w,
        plot_h,
        [248, 248, 248],
    );
    for i in 0..=5 {
        let xv = x0 + (x1 - x0) * i as f64 / 5.0;
        let yv = y0 + (y1 - y0) * i as f64 / 5.0;
        cv.line(px(xv), MARGIN_T as i64, px(xv), py(y0), LIGHT, 1);
        cv.line(px(x0), py(yv), px(x1), py(yv), LIGHT, 1);
        cv.text_centred(px(xv), py(y0) + 8, &fmt_tick(xv), 1, BLACK);
        let t = format!("{yv:.2}");
        cv.text(
            MARGIN_L as i64 - 6 - font::text_width(&t, 1) as i64,
            py(yv) - 3,
            &t,
            1,
            BLACK,
        );
    }
    if let Some(r) = reference {
        let mut x = px(x0);
        while x < px(x1) {
            cv.rect(x, py(r), 6, 1, GREY);
            x += 10;
        }
    }
    for s in series {
        for seg in s.points.windows(2) {
            let (a, b) = (seg[0], seg[1]);
            if a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite() {
                cv.line(px(a.0), py(a.1), px(b.0), py(b.1), s.colour, 2);
            }
        }
    }
    cv.line(px(x0), py(y0), px(x1), py(y0), BLACK, 1);
    cv.line(px(x0), py(y0), px(x0), py(y1), BLACK, 1);
    cv.text_centred(
        (MARGIN_L + plot_w / 2) as i64,
        py(y0) + 26,
        x_label,
        1,
        BLACK,
    );
    cv.text(4, 22, y_label, 1, BLACK);
    let lx = (MARGIN_L + plot_w) as i64 - 170;
    let mut ly = (MARGIN_T + plot_h) as i64 - 14 * series.len() as i64 - 8;
    for s in series {
        cv.rect(lx, ly + 2, 14, 4, s.colour);
        cv.text(lx + 20, ly, &s.label, 1, BLACK);
        ly += 14;
    }
    cv.into_image()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn drawing_is_clipped_and_lines_reach_both_ends() {
        let mut cv = Canvas::new(20, 10, WHITE);
        cv.rect(-5, -5, 100, 7, BLACK); // partly off-canvas: rows 0 and 1 remain
        cv.line(0, 9, 19, 9, [1, 2, 3], 1);
        cv.line(-50, -50, 50, 50, [9, 9, 9], 3);
        let img = cv.into_image();
        assert_eq!(img.get_pixel(15, 1).0, BLACK);
        assert_eq!(img.get_pixel(15, 2).0, WHITE);
        assert_eq!(img.get_pixel(19, 9).0, [1, 2, 3]);
        assert_eq!(img.get_pixel(0, 9).0, [1, 2, 3]);
        assert_eq!(img.get_pixel(5, 5).0, [9, 9, 9]);
    }

    #[test]
    fn text_draws_the_glyph_bits() {
        let mut cv = Canvas::new(20, 10, WHITE);
        cv.text(0, 0, "1", 1, BLACK);
        let img = cv.into_image();
        // '1' has 1+2+1+1+1+1+3 = 10 set bits.
        assert_eq!(count(&img, BLACK), 10);
        assert_eq!(img.get_pixel(2, 0).0, BLACK);
        assert_eq!(img.get_pixel(0, 0).0, WHITE);
    }

    #[test]
    fn bins_clamp_and_skip_non_finite() {
        let c = bin_counts(
            &[0.0, 0.05, 0.5, 0.99, 1.0, 7.0, -1.0, f64::NAN],
            0.0,
            1.0,
            10,
        );
        assert_eq!(c.iter().sum::<usize>(), 7);
        assert_eq!(c[0], 3); // 0.0, 0.05, -1.0
        assert_eq!(c[5], 1);
        assert_eq!(c[9], 3); // 0.99, 1.0, 7.0
    }

    #[test]
    fn histogram_bars_scale_with_counts() {
        let panels = [
            HistPanel {
                label: "A".into(),
                values: vec![0.1; 4],
                colour: SERIES[0],
            },
            HistPanel {
                label: "B".into(),
                values: vec![0.9; 2],
                colour: SERIES[1],
            },
        ];
        let img = histogram_panels("T", "X", &panels, 0.0, 1.0, 10);
        let a = count(&img, SERIES[0]);
        let b = count(&img, SERIES[1]);
        assert!(a > 0 && b > 0);
        // Same bin width, half the count: about half the bar area.
        let ratio = b as f64 / a as f64;
        assert!((ratio - 0.5).abs() < 0.05, "{ratio}");
    }

    #[test]
    fn line_chart_draws_every_series() {
        let s = [
            Series {
                label: "UP".into(),
                points: vec![(0.0, 0.0), (1.0, 1.0)],
                colour: SERIES[2],
            },
            Series {
                label: "FLAT".into(),
                points: vec![(0.0, 0.5), (1.0, f64::NAN)],
                colour: SERIES[3],
            },
        ];
        let img = line_chart("T", "X", "Y", &s, (0.0, 1.0), (0.0, 1.0), Some(0.95));
        assert!(count(&img, SERIES[2]) > 600);
        // The NaN segment is skipped; only the legend swatch is drawn.
        assert_eq!(count(&img, SERIES[3]), 14 * 4);
    }
}
