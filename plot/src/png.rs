//! The PNG backend: plotters' bitmap backend with text laid out and rasterised here (see
//! the module documentation of [`crate`] for why).
//!
//! Why not render the SVG to PNG with `resvg` instead (evaluated 2026-12-16): the current
//! resvg (0.51) does not resolve from the registry (its dependency `filtra` is missing);
//! 0.45 builds (without its default raster-image and system-font features) but brings about
//! 30 crates (usvg, rustybuzz, fontdb, tiny-skia, svgtypes, ...), and it renders the SVG
//! exactly as plotters writes it: the legend text sits above its marker (plotters' SVG
//! baseline attributes), the dense 2 px traces come out as thin hatching rather than a
//! filled envelope, and the file is about 6 times larger (818 KB against 136 KB for the
//! figure of tests/it/plot.rs). The PNG would look worse and the fixes would move into the SVG,
//! so this backend stays.

use ab_glyph::{Font, FontRef, Glyph, GlyphId, PxScale, ScaleFont, point};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendTextStyle, DrawingErrorKind};

/// Plotters' bitmap backend with its own text layout and round-joined thick lines (see the
/// module documentation for why). Everything else is delegated.
pub(super) struct PngBackend<'a> {
    pub(super) inner: BitMapBackend<'a>,
    pub(super) font: FontRef<'static>,
}

type PngResult =
    Result<(), DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

impl DrawingBackend for PngBackend<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> PngResult {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> PngResult {
        self.inner.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> PngResult {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> PngResult {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> PngResult {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> PngResult {
        if style.stroke_width() <= 1 {
            return self.inner.draw_path(path, style);
        }
        let points: Vec<BackendCoord> = path.into_iter().collect();
        let half = f64::from(style.stroke_width()) / 2.0;
        let color = style.color();
        for w in points.windows(2) {
            if let Some(quad) = segment_quad(w[0], w[1], half) {
                self.inner.fill_polygon(quad, &color)?;
            }
        }
        for &p in points.iter().skip(1).take(points.len().saturating_sub(2)) {
            self.inner
                .draw_circle(p, style.stroke_width() / 2, &color, true)?;
        }
        Ok(())
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> PngResult {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> PngResult {
        self.inner.fill_polygon(vert, style)
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> PngResult {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        let layout = TextLayout::new(&self.font, style.size(), text);
        Ok((layout.width.ceil() as u32, layout.height.ceil() as u32))
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> PngResult {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let layout = TextLayout::new(&self.font, style.size(), text);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0.0,
            HPos::Center => -layout.width / 2.0,
            HPos::Right => -layout.width,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0.0,
            VPos::Center => -layout.height / 2.0,
            VPos::Bottom => -layout.height,
        };
        let transform = style.transform();
        let pixels = layout.coverage(&self.font, dx, dy);
        for (x, y, coverage) in pixels {
            let (tx, ty) = transform.transform(x, y);
            let c = BackendColor {
                alpha: color.alpha * f64::from(coverage),
                rgb: color.rgb,
            };
            if c.alpha > 0.0 {
                self.inner.draw_pixel((pos.0 + tx, pos.1 + ty), c)?;
            }
        }
        Ok(())
    }
}

/// The rectangle covering the segment `a`-`b` widened by `half` on each side.
fn segment_quad(a: BackendCoord, b: BackendCoord, half: f64) -> Option<Vec<BackendCoord>> {
    let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
    let len = dx.hypot(dy);
    if len == 0.0 {
        return None;
    }
    let (nx, ny) = (-dy / len * half, dx / len * half);
    let offset = |p: BackendCoord, s: f64| {
        (
            (f64::from(p.0) + s * nx).round() as i32,
            (f64::from(p.1) + s * ny).round() as i32,
        )
    };
    Some(vec![
        offset(a, 1.0),
        offset(b, 1.0),
        offset(b, -1.0),
        offset(a, -1.0),
    ])
}

/// A line of text laid out with advances, kerning and side bearings (baseline at `ascent`).
struct TextLayout {
    glyphs: Vec<(GlyphId, f32)>,
    scale: PxScale,
    width: f32,
    height: f32,
    ascent: f32,
}

impl TextLayout {
    /// Lays out `text` at `size_px` (the same pixel scale plotters' own `ab_glyph` layout
    /// uses, so the PNG and SVG agree on box sizes).
    fn new(font: &FontRef<'static>, size_px: f64, text: &str) -> Self {
        let scale = PxScale::from(size_px as f32);
        let scaled = font.as_scaled(scale);
        let mut glyphs = Vec::with_capacity(text.len());
        let mut pen = 0.0f32;
        let mut previous: Option<GlyphId> = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(p) = previous {
                pen += scaled.kern(p, id);
            }
            glyphs.push((id, pen));
            pen += scaled.h_advance(id);
            previous = Some(id);
        }
        TextLayout {
            glyphs,
            scale,
            width: pen,
            height: scaled.ascent() - scaled.descent(),
            ascent: scaled.ascent(),
        }
    }

    /// Pixel coverage `(x, y, 0..=1)` of the text with the layout box's top-left corner at
    /// `(dx, dy)`.
    fn coverage(&self, font: &FontRef<'static>, dx: f32, dy: f32) -> Vec<(i32, i32, f32)> {
        let mut pixels = Vec::new();
        for glyph in self.glyphs(dx, dy) {
            if let Some(outline) = font.outline_glyph(glyph) {
                let bounds = outline.px_bounds();
                outline.draw(|gx, gy, c| {
                    let x = (bounds.min.x + gx as f32).round() as i32;
                    let y = (bounds.min.y + gy as f32).round() as i32;
                    pixels.push((x, y, c.min(1.0)));
                });
            }
        }
        pixels
    }

    /// The positioned glyphs, the layout box's top-left corner moved to `(dx, dy)`.
    fn glyphs(&self, dx: f32, dy: f32) -> impl Iterator<Item = Glyph> + '_ {
        self.glyphs.iter().map(move |&(id, x)| Glyph {
            id,
            scale: self.scale,
            position: point(dx + x, dy + self.ascent),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_layout_advances_and_fills_its_box() {
        let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).expect("font");
        let narrow = TextLayout::new(&font, 15.0, "iii");
        let wide = TextLayout::new(&font, 15.0, "WWW");
        assert!(0.0 < narrow.width && narrow.width < wide.width);
        assert!(wide.glyphs.windows(2).all(|w| w[0].1 < w[1].1));
        let pixels = wide.coverage(&font, 0.0, 0.0);
        assert!(!pixels.is_empty());
        let inside = |&(x, y, _): &(i32, i32, f32)| {
            (-1..=wide.width.ceil() as i32 + 1).contains(&x)
                && (-1..=wide.height.ceil() as i32 + 1).contains(&y)
        };
        assert!(pixels.iter().all(inside));
    }

    #[test]
    fn thick_segments_are_rectangles_of_the_stroke_width() {
        let quad = segment_quad((0, 0), (10, 0), 1.0).expect("non-degenerate");
        assert_eq!(quad, vec![(0, 1), (10, 1), (10, -1), (0, -1)]);
        assert!(segment_quad((3, 3), (3, 3), 1.0).is_none());
    }
}
