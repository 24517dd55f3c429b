//! Raster copies of the tools' SVG figures (the map's heat map): the SVG itself rendered
//! by resvg, so the PNG is the same picture, labels, legend and Unicode (µ, →) included.
//!
//! Text is set in DejaVu Sans, bundled by the `dejavu` crate and the only font the
//! renderer sees (no system font is read), so a PNG is the same on every machine; the
//! figures ask for it among their font families.
//!
//! [`layout_faults`] reads a figure as the renderer lays it out (every text set in that
//! font) and names each text that leaves the canvas and each pair of legend entries that
//! overlap: the figure test (`host-tests/tests/figures.rs`) runs it on every figure the
//! tools write.
//!
//! Promise: [`svg_to_png`] and [`layout_faults`] never panic: an SVG that does not parse,
//! a scale outside (0, [`MAX_SCALE`]], or a picture more than [`MAX_SIDE_PX`] a side is
//! refused with the reason.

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

/// How far a text may reach past the canvas or into another legend entry before it is a
/// fault, px (rounding of the layout).
const LAYOUT_SLACK_PX: f32 = 0.5;

/// A text's characters, its lines joined by " / ".
fn text_of(t: &usvg::Text) -> String {
    t.chunks()
        .iter()
        .map(|c| c.text().trim())
        .filter(|c| !c.is_empty())
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Every text under `g`, with its box on the canvas.
fn texts(g: &usvg::Group, out: &mut Vec<(String, usvg::Rect)>) {
    for n in g.children() {
        match n {
            usvg::Node::Group(c) => texts(c, out),
            usvg::Node::Text(t) => out.push((text_of(t), t.abs_bounding_box())),
            _ => {}
        }
    }
}

/// The legend entries under `g` (groups whose id starts with `legend-`, as
/// [`crate::plot`] writes each entry: swatch and text), with their text and box.
fn legend_entries(g: &usvg::Group, out: &mut Vec<(String, usvg::Rect)>) {
    for n in g.children() {
        if let usvg::Node::Group(c) = n {
            if c.id().starts_with("legend-") {
                let mut t = Vec::new();
                texts(c, &mut t);
                let name = t.into_iter().map(|(s, _)| s).collect::<Vec<_>>().join(" ");
                out.push((name, c.abs_bounding_box()));
            } else {
                legend_entries(c, out);
            }
        }
    }
}

fn overlap(a: &usvg::Rect, b: &usvg::Rect) -> bool {
    a.left() < b.right() - LAYOUT_SLACK_PX
        && b.left() < a.right() - LAYOUT_SLACK_PX
        && a.top() < b.bottom() - LAYOUT_SLACK_PX
        && b.top() < a.bottom() - LAYOUT_SLACK_PX
}

/// The faults of a figure's layout, each a sentence naming the text: a text (or a legend
/// entry, swatch included) that reaches outside the canvas, and two legend entries that
/// overlap. Texts are measured as the renderer sets them (DejaVu Sans, its metrics: the
/// box of each line from ascent to descent and advance to advance). Empty when the
/// layout is clean; `Err` when the SVG does not parse.
pub fn layout_faults(svg: &str) -> Result<Vec<String>, String> {
    let tree = parse(svg)?;
    let (w, h) = (tree.size().width(), tree.size().height());
    let outside = |r: &usvg::Rect| {
        r.left() < -LAYOUT_SLACK_PX
            || r.top() < -LAYOUT_SLACK_PX
            || r.right() > w + LAYOUT_SLACK_PX
            || r.bottom() > h + LAYOUT_SLACK_PX
    };
    let place = |r: &usvg::Rect| {
        format!(
            "x {:.1} .. {:.1}, y {:.1} .. {:.1}",
            r.left(),
            r.right(),
            r.top(),
            r.bottom()
        )
    };
    let mut faults = Vec::new();
    let mut all = Vec::new();
    texts(tree.root(), &mut all);
    for (s, r) in &all {
        if outside(r) {
            faults.push(format!(
                "text \"{s}\" leaves the {w} x {h} px canvas ({})",
                place(r)
            ));
        }
    }
    let mut legend = Vec::new();
    legend_entries(tree.root(), &mut legend);
    for (i, (s, r)) in legend.iter().enumerate() {
        if outside(r) {
            faults.push(format!(
                "legend entry \"{s}\" leaves the {w} x {h} px canvas ({})",
                place(r)
            ));
        }
        for (t, q) in &legend[i + 1..] {
            if overlap(r, q) {
                faults.push(format!(
                    "legend entries \"{s}\" ({}) and \"{t}\" ({}) overlap",
                    place(r),
                    place(q)
                ));
            }
        }
    }
    Ok(faults)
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
    fn layout_faults_name_texts_off_the_canvas_and_overlapping_legend_entries() {
        let clean = r##"<svg xmlns="http://www.w3.org/2000/svg" width="300" height="60" font-family="DejaVu Sans">
<text x="10" y="20" font-size="12">inside</text>
<g id="legend-0-0"><rect x="10" y="30" width="10" height="10"/><text x="24" y="40" font-size="12">one</text></g>
<g id="legend-0-1"><rect x="80" y="30" width="10" height="10"/><text x="94" y="40" font-size="12">two</text></g>
</svg>"##;
        assert_eq!(layout_faults(clean).unwrap(), Vec::<String>::new());
        let bad = r##"<svg xmlns="http://www.w3.org/2000/svg" width="300" height="60" font-family="DejaVu Sans">
<text x="-30" y="20" font-size="12">cut off</text>
<text x="290" y="20" font-size="12" text-anchor="start">past the right</text>
<text x="150" y="59" font-size="12">below</text>
<g id="legend-0-0"><text x="24" y="40" font-size="12">a long first entry</text></g>
<g id="legend-0-1"><text x="60" y="40" font-size="12">second</text></g>
</svg>"##;
        let f = layout_faults(bad).unwrap();
        let has = |s: &str| f.iter().any(|x| x.contains(s));
        assert!(has("text \"cut off\" leaves"), "{f:#?}");
        assert!(has("text \"past the right\" leaves"), "{f:#?}");
        assert!(has("text \"below\" leaves"), "{f:#?}");
        assert!(
            has("legend entries \"a long first entry\"") && has("and \"second\""),
            "{f:#?}"
        );
        assert!(!has("\"inside\""), "{f:#?}");
        assert!(layout_faults("<svg").unwrap_err().contains("parse"));
    }

    #[test]
    fn a_long_legend_wraps_inside_the_canvas() {
        use crate::plot::{Figure, Panel, Series};
        let mut p = Panel::new("x", "y");
        for i in 0..14 {
            let pts = vec![(i as f64, 1.0)];
            p = p.series(Series::cells(
                format!("a long legend entry {i}"),
                pts,
                1.0,
                1.0,
                "#123456",
            ));
        }
        let svg = Figure::new("legend").size(600.0, 200.0).panel(p).to_svg();
        assert_eq!(layout_faults(&svg).unwrap(), Vec::<String>::new());
        assert_eq!(svg.matches(r#"<g id="legend-0-"#).count(), 14);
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
