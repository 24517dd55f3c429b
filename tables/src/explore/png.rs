//! Raster copies of the tools' SVG figures (the map's heat map): the SVG itself rendered
//! by resvg, so the PNG is the same picture, labels, legend and Unicode (µ, →) included.
//!
//! Text is set in DejaVu Sans, bundled by the `dejavu` crate and the only font the
//! renderer sees (no system font is read), so a PNG is the same on every machine; the
//! figures ask for it among their font families.
//!
//! Promise: [`svg_to_png`] never panics: an SVG that does not parse, a scale outside
//! (0, [`MAX_SCALE`]], or a picture more than [`MAX_SIDE_PX`] a side is refused with the
//! reason.

use resvg::tiny_skia;
use resvg::usvg;
use std::sync::{Arc, OnceLock};

/// The largest side of a PNG, px (a 4096 x 4096 RGBA picture is 64 MiB in memory).
pub const MAX_SIDE_PX: u32 = 4096;

/// The largest scale, PNG pixels per SVG pixel.
pub const MAX_SCALE: f32 = 8.0;

/// The fonts every rendering uses: DejaVu Sans, regular and bold.
fn fonts() -> Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = usvg::fontdb::Database::new();
            for face in [dejavu::sans::regular(), dejavu::sans::bold()] {
                db.load_font_source(usvg::fontdb::Source::Binary(Arc::new(face)));
            }
            db.set_sans_serif_family("DejaVu Sans");
            Arc::new(db)
        })
        .clone()
}

/// The size in px of `svg` rendered at `scale`, or why it cannot be.
pub fn png_size(svg: &str, scale: f32) -> Result<(u32, u32), String> {
    let tree = parse(svg)?;
    scaled_size(&tree, scale)
}

fn parse(svg: &str) -> Result<usvg::Tree, String> {
    let opt = usvg::Options {
        fontdb: fonts(),
        font_family: "DejaVu Sans".into(),
        ..usvg::Options::default()
    };
    usvg::Tree::from_str(svg, &opt).map_err(|e| format!("the SVG does not parse: {e}"))
}

fn scaled_size(tree: &usvg::Tree, scale: f32) -> Result<(u32, u32), String> {
    if !(scale > 0.0 && scale <= MAX_SCALE) {
        return Err(format!(
            "the scale must lie in (0, {MAX_SCALE}], found {scale}"
        ));
    }
    let size = tree.size();
    let (w, h) = (
        (size.width() * scale).ceil(),
        (size.height() * scale).ceil(),
    );
    if !(w >= 1.0 && h >= 1.0 && w <= MAX_SIDE_PX as f32 && h <= MAX_SIDE_PX as f32) {
        return Err(format!(
            "at scale {scale} the picture would be {w} x {h} px; at most {MAX_SIDE_PX} a side"
        ));
    }
    Ok((w as u32, h as u32))
}

/// `svg` rendered at `scale` PNG pixels per SVG pixel, as a PNG file.
pub fn svg_to_png(svg: &str, scale: f32) -> Result<Vec<u8>, String> {
    let tree = parse(svg)?;
    let (w, h) = scaled_size(&tree, scale)?;
    let mut pixmap =
        tiny_skia::Pixmap::new(w, h).ok_or_else(|| format!("no {w} x {h} px picture"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| format!("the PNG could not be encoded: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The RGBA pixel at (x, y) of a decoded PNG.
    fn pixel(png: &[u8], x: u32, y: u32) -> [u8; 4] {
        let p = tiny_skia::Pixmap::decode_png(png).expect("a PNG");
        let c = p.pixel(x, y).expect("inside").demultiply();
        [c.red(), c.green(), c.blue(), c.alpha()]
    }

    #[test]
    fn renders_shapes_and_text_at_the_scale_asked() {
        let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="40" height="20" font-family="Inter, 'DejaVu Sans', sans-serif">
<rect x="0" y="0" width="20" height="20" fill="#1d5fa7"/>
<text x="22" y="15" font-size="14" fill="#000000">µ→</text></svg>"##;
        let png = svg_to_png(svg, 2.0).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(png_size(svg, 2.0).unwrap(), (80, 40));
        // The rectangle's colour, and white where nothing is drawn.
        assert_eq!(pixel(&png, 10, 10), [0x1d, 0x5f, 0xa7, 255]);
        assert_eq!(pixel(&png, 79, 0), [255, 255, 255, 255]);
        // The glyphs left ink: some dark pixels right of the rectangle.
        let p = tiny_skia::Pixmap::decode_png(&png).unwrap();
        let dark = (44..80)
            .flat_map(|x| (0..40).map(move |y| (x, y)))
            .filter(|&(x, y)| p.pixel(x, y).is_some_and(|c| c.red() < 100))
            .count();
        assert!(dark > 20, "{dark} dark pixels: the text was not drawn");
    }

    #[test]
    fn refuses_bad_input_with_the_reason() {
        assert!(svg_to_png("<svg", 1.0).unwrap_err().contains("parse"));
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="1000" height="10"/>"#;
        assert!(svg_to_png(svg, 0.0).unwrap_err().contains("scale"));
        assert!(svg_to_png(svg, f32::NAN).unwrap_err().contains("scale"));
        assert!(svg_to_png(svg, 8.0).unwrap_err().contains("4096"));
        assert_eq!(png_size(svg, 4.0).unwrap(), (4000, 40));
    }
}
