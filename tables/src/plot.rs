//! A small, dependency-free SVG writer for the plots the tools draw: curves against
//! displacement now, time series and histograms later.
//!
//! A [`Figure`] is a title over one or more [`Panel`]s stacked vertically (optionally
//! sharing their x axis). A panel holds [`Series`] (lines, steps or bars), [`Marker`]s
//! (points, optionally labelled), [`Band`]s (shaded spans) and [`Rule`]s (reference
//! lines); its axes pick "nice" ticks (1, 2, 2.5, 5 x 10^k) unless given a range.
//!
//! Promises: [`Figure::to_svg`] never panics on any data (non-finite points break a line
//! and are otherwise skipped), every piece of text is XML-escaped, and the output is one
//! standalone `<svg>` document with no external references.
//!
//! ```
//! use dttm_tables::plot::{Figure, Marker, Panel, Series, palette};
//! let pts: Vec<(f64, f64)> = (0..50).map(|i| (i as f64, (i as f64 / 8.0).sin())).collect();
//! let svg = Figure::new("A sine")
//!     .panel(Panel::new("t (s)", "y").series(Series::line("sin", pts, palette::BLUE))
//!         .marker(Marker::new(12.57, 0.0, palette::RED).open().legend("zero")))
//!     .to_svg();
//! assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
//! ```

use std::fmt::{self, Write as _};

/// Colours that read well together on white, and in grey print.
pub mod palette {
    /// Main curve.
    pub const BLUE: &str = "#1d5fa7";
    /// Second curve.
    pub const ORANGE: &str = "#d9691e";
    /// Emphasis, thresholds.
    pub const RED: &str = "#c0392b";
    /// Good, stable.
    pub const GREEN: &str = "#2e8b57";
    /// Quiet accents.
    pub const PURPLE: &str = "#7b4fa0";
    /// Neutral ink for text and axes.
    pub const INK: &str = "#222831";
    /// Secondary text.
    pub const GREY: &str = "#6b7280";
    /// Grid lines.
    pub const GRID: &str = "#e6e8ec";
    /// The series colours in order, for plots that do not care which is which.
    pub const CYCLE: [&str; 5] = [BLUE, ORANGE, GREEN, PURPLE, RED];
}

const FONT: &str = "Inter, 'Helvetica Neue', Helvetica, Arial, 'DejaVu Sans', sans-serif";
const MARGIN_LEFT: f64 = 84.0;
const MARGIN_RIGHT: f64 = 32.0;
const MARGIN_BOTTOM: f64 = 58.0;
const PANEL_GAP: f64 = 34.0;
const LEGEND_ROW: f64 = 26.0;
/// Each further row of a legend above a panel, px.
const LEGEND_LINE: f64 = 20.0;
/// A legend entry's swatch, and the gaps after it and between entries, px.
const SWATCH: f64 = 26.0;
const SWATCH_GAP: f64 = 6.0;
const ENTRY_GAP: f64 = 18.0;

/// A whole picture: a title, a subtitle, and panels stacked top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Large text at the top.
    pub title: String,
    /// Smaller text under the title (lines separated by `\n`).
    pub subtitle: String,
    /// Small grey text at the bottom right (provenance, units).
    pub footer: String,
    /// Total width, px.
    pub width_px: f64,
    /// Height of each panel's plotting area, px.
    pub panel_height_px: f64,
    /// When true, every panel uses the union of their x ranges and only the bottom one
    /// shows x tick labels and the x label.
    pub share_x: bool,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
}

/// One plotting area with its two axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Horizontal axis.
    pub x_axis: Axis,
    /// Vertical axis.
    pub y_axis: Axis,
    /// Shaded spans, drawn first.
    pub bands: Vec<Band>,
    /// Reference lines, drawn over the bands.
    pub rules: Vec<Rule>,
    /// Data, drawn over the rules.
    pub series: Vec<Series>,
    /// Points, drawn last.
    pub markers: Vec<Marker>,
    /// Where the legend goes.
    pub legend: LegendPlace,
}

/// One axis of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Label, with its unit (`"x (µm)"`).
    pub label: String,
    /// Fixed range; `None` fits the data with a small margin.
    pub range: Option<(f64, f64)>,
    /// Draw a darker line where this coordinate is zero (when in range).
    pub zero_line: bool,
    /// Tick labels without their sign (mirrored histograms, counted both ways from zero).
    pub magnitude_labels: bool,
    /// Ticks at whole numbers only, a step of 1, 2, 5, 10, ... (counts).
    pub whole_ticks: bool,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeriesKind {
    /// Straight segments between the points.
    Line,
    /// Holds each value until the next point (sampled signals, counters).
    Steps,
    /// A bar from zero to each point, centred on x, this wide in x units (histograms).
    Bars {
        /// Bar width in data units of x.
        width: f64,
    },
    /// A filled rectangle this wide and high (data units) centred on each point: the
    /// cells of a heat map, one series per colour (a category or a band of values).
    Cells {
        /// Cell width in data units of x.
        width: f64,
        /// Cell height in data units of y.
        height: f64,
    },
}

/// A sequence of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; empty keeps it out of the legend.
    pub label: String,
    /// The data, in the order to draw them.
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: String,
    /// Stroke width, px.
    pub width_px: f64,
    /// SVG dash pattern (`"6 4"`), empty for solid.
    pub dash: String,
    /// Line, steps or bars.
    pub kind: SeriesKind,
    /// The edge of each cell of a [`SeriesKind::Cells`] series, a CSS colour (drawn
    /// 0.8 px wide, and so in its legend swatch); empty: a hairline of the fill's own
    /// colour, which hides the seams between neighbouring cells.
    pub outline: String,
}

/// Marker shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// A circle.
    Circle,
    /// A square standing on a corner.
    Diamond,
    /// A triangle pointing up.
    TriangleUp,
    /// A triangle pointing down.
    TriangleDown,
}

/// Where a marker's label sits relative to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Centred above.
    Above,
    /// Centred below.
    Below,
    /// To the left, vertically centred.
    Left,
    /// To the right, vertically centred.
    Right,
}

/// A point drawn as a symbol, optionally labelled on the plot and named in the legend.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Position, data units.
    pub x: f64,
    /// Position, data units.
    pub y: f64,
    /// CSS colour.
    pub color: String,
    /// Symbol.
    pub shape: Shape,
    /// Filled (true) or open (white inside, coloured outline).
    pub filled: bool,
    /// Radius, px.
    pub size_px: f64,
    /// Text beside the marker (lines separated by `\n`); empty for none.
    pub label: String,
    /// Where the label goes (flipped automatically when it would leave the panel).
    pub label_side: Side,
    /// Legend entry; markers with the same text share one entry. Empty for none.
    pub legend: String,
}

/// A shaded span across the whole panel: between two y values or two x values.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Horizontal band (between y values) when true, vertical (between x values) when false.
    pub horizontal: bool,
    /// One edge, data units.
    pub from: f64,
    /// The other edge, data units.
    pub to: f64,
    /// CSS colour (drawn translucent).
    pub color: String,
    /// Small text inside the band; empty for none.
    pub label: String,
    /// Where the label sits: `Left` or `Right` end of a horizontal band, `Above` (top)
    /// or `Below` (bottom) of a vertical one.
    pub label_side: Side,
}

/// A straight reference line across the panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    /// Horizontal (at a y value) when true, vertical (at an x value) when false.
    pub horizontal: bool,
    /// Where, data units.
    pub at: f64,
    /// CSS colour.
    pub color: String,
    /// Dashed when true.
    pub dashed: bool,
    /// Small text at the end of the line; empty for none.
    pub label: String,
}

/// Where a panel's legend is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegendPlace {
    /// A row above the panel, right-aligned: never covers data.
    Above,
    /// Inside, top left corner.
    TopLeft,
    /// Inside, top right corner.
    TopRight,
    /// Inside, bottom left corner.
    BottomLeft,
    /// Inside, bottom right corner.
    BottomRight,
    /// No legend.
    Hidden,
}

impl Figure {
    /// An empty figure, 960 px wide with 300 px panels.
    pub fn new(title: impl Into<String>) -> Figure {
        Figure {
            title: title.into(),
            subtitle: String::new(),
            footer: String::new(),
            width_px: 960.0,
            panel_height_px: 300.0,
            share_x: false,
            panels: Vec::new(),
        }
    }
    /// Sets the subtitle.
    pub fn subtitle(mut self, s: impl Into<String>) -> Figure {
        self.subtitle = s.into();
        self
    }
    /// Sets the footer.
    pub fn footer(mut self, s: impl Into<String>) -> Figure {
        self.footer = s.into();
        self
    }
    /// Sets the size: total width and the height of each panel's plotting area, px.
    pub fn size(mut self, width_px: f64, panel_height_px: f64) -> Figure {
        self.width_px = width_px;
        self.panel_height_px = panel_height_px;
        self
    }
    /// Makes the panels share their x axis.
    pub fn share_x(mut self) -> Figure {
        self.share_x = true;
        self
    }
    /// Adds a panel below the others.
    pub fn panel(mut self, p: Panel) -> Figure {
        self.panels.push(p);
        self
    }

    /// The figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let mut body = String::new();
        let w = self.width_px.max(200.0);
        let subtitle_lines: Vec<&str> = if self.subtitle.is_empty() {
            Vec::new()
        } else {
            self.subtitle.lines().collect()
        };
        let mut y = 20.0;
        if !self.title.is_empty() {
            y += 20.0;
            let _ = writeln!(
                body,
                r#"<text x="{MARGIN_LEFT}" y="{y}" font-size="20" font-weight="600" fill="{}">{}</text>"#,
                palette::INK,
                esc(&self.title)
            );
        }
        for line in &subtitle_lines {
            y += 19.0;
            let _ = writeln!(
                body,
                r#"<text x="{MARGIN_LEFT}" y="{y}" font-size="13" fill="{}">{}</text>"#,
                palette::GREY,
                esc(line)
            );
        }
        y += 16.0;

        let shared_x = if self.share_x {
            let mut r: Option<(f64, f64)> = None;
            for p in &self.panels {
                let pr = p.data_x_range();
                r = Some(match r {
                    None => pr,
                    Some((a, b)) => (a.min(pr.0), b.max(pr.1)),
                });
            }
            r
        } else {
            None
        };

        let mut defs = String::new();
        let n = self.panels.len();
        for (i, p) in self.panels.iter().enumerate() {
            let width = (w - MARGIN_LEFT - MARGIN_RIGHT).max(50.0);
            if p.legend == LegendPlace::Above && p.has_legend() {
                let rows = p.legend_rows(width).len();
                y += LEGEND_ROW + LEGEND_LINE * rows.saturating_sub(1) as f64;
            }
            let last = i + 1 == n;
            let frame = Frame {
                left: MARGIN_LEFT,
                top: y,
                width,
                height: self.panel_height_px.max(50.0),
            };
            let show_x = !self.share_x || last;
            p.render(&mut body, &mut defs, i, frame, shared_x, show_x);
            y += frame.height;
            y += if show_x { MARGIN_BOTTOM } else { PANEL_GAP };
        }
        if !self.footer.is_empty() {
            y += 12.0;
            let _ = writeln!(
                body,
                r#"<text x="{:.1}" y="{:.1}" font-size="11" fill="{}" text-anchor="end">{}</text>"#,
                w - MARGIN_RIGHT,
                y - 8.0,
                palette::GREY,
                esc(&self.footer)
            );
            y += 6.0;
        }
        let h = y.ceil();
        let mut s = String::with_capacity(body.len() + defs.len() + 512);
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="{FONT}">"#
        );
        let _ = writeln!(s, "<title>{}</title>", esc(&self.title));
        if !defs.is_empty() {
            let _ = writeln!(s, "<defs>\n{defs}</defs>");
        }
        let _ = writeln!(
            s,
            r##"<rect x="0" y="0" width="{w:.0}" height="{h:.0}" fill="#ffffff"/>"##
        );
        s.push_str(&body);
        s.push_str("</svg>\n");
        s
    }
}

impl fmt::Display for Figure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_svg())
    }
}

impl Axis {
    /// An axis that fits its data.
    pub fn new(label: impl Into<String>) -> Axis {
        Axis {
            label: label.into(),
            range: None,
            zero_line: true,
            magnitude_labels: false,
            whole_ticks: false,
        }
    }
}

impl Panel {
    /// An empty panel with these axis labels; the legend goes above it, a line marks
    /// y = 0 (not x = 0: see [`Panel::x_zero_line`]).
    pub fn new(x_label: impl Into<String>, y_label: impl Into<String>) -> Panel {
        Panel {
            x_axis: Axis {
                zero_line: false,
                ..Axis::new(x_label)
            },
            y_axis: Axis::new(y_label),
            bands: Vec::new(),
            rules: Vec::new(),
            series: Vec::new(),
            markers: Vec::new(),
            legend: LegendPlace::Above,
        }
    }
    /// Fixes the x range.
    pub fn x_range(mut self, lo: f64, hi: f64) -> Panel {
        self.x_axis.range = Some((lo, hi));
        self
    }
    /// Fixes the y range.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Panel {
        self.y_axis.range = Some((lo, hi));
        self
    }
    /// Labels the y ticks without their sign (a mirrored histogram: one set of bars up
    /// from zero, the other down, both counted from zero).
    pub fn y_magnitude_labels(mut self) -> Panel {
        self.y_axis.magnitude_labels = true;
        self
    }
    /// Puts the y ticks at whole numbers only (counts).
    pub fn y_whole_ticks(mut self) -> Panel {
        self.y_axis.whole_ticks = true;
        self
    }
    /// Also marks x = 0 with a line (displacement plots, where zero is a place).
    pub fn x_zero_line(mut self) -> Panel {
        self.x_axis.zero_line = true;
        self
    }
    /// Moves the legend.
    pub fn legend(mut self, place: LegendPlace) -> Panel {
        self.legend = place;
        self
    }
    /// Adds a series.
    pub fn series(mut self, s: Series) -> Panel {
        self.series.push(s);
        self
    }
    /// Adds a marker.
    pub fn marker(mut self, m: Marker) -> Panel {
        self.markers.push(m);
        self
    }
    /// Adds a band.
    pub fn band(mut self, b: Band) -> Panel {
        self.bands.push(b);
        self
    }
    /// Adds a reference line.
    pub fn rule(mut self, r: Rule) -> Panel {
        self.rules.push(r);
        self
    }

    fn has_legend(&self) -> bool {
        !self.legend_entries().is_empty()
    }

    /// The legend's entries (indices into [`Panel::legend_entries`]) by row, for a legend
    /// above a panel `width` px wide: as many to a row as fit, the rest on further rows.
    fn legend_rows(&self, width: f64) -> Vec<Vec<usize>> {
        let mut rows: Vec<Vec<usize>> = Vec::new();
        let mut used = 0.0;
        for (i, e) in self.legend_entries().iter().enumerate() {
            let w = e.width();
            match rows.last_mut() {
                Some(row) if used + ENTRY_GAP + w <= width => {
                    row.push(i);
                    used += ENTRY_GAP + w;
                }
                _ => {
                    rows.push(vec![i]);
                    used = w;
                }
            }
        }
        rows
    }

    fn data_x_range(&self) -> (f64, f64) {
        if let Some(r) = self.x_axis.range {
            return fix_range(r);
        }
        let mut ext = Extent::default();
        for s in &self.series {
            for &(x, _) in &s.points {
                ext.add(x);
                if let SeriesKind::Bars { width } | SeriesKind::Cells { width, .. } = s.kind {
                    ext.add(x - width / 2.0);
                    ext.add(x + width / 2.0);
                }
            }
        }
        for m in &self.markers {
            ext.add(m.x);
        }
        for b in self.bands.iter().filter(|b| !b.horizontal) {
            ext.add(b.from);
            ext.add(b.to);
        }
        ext.padded(0.03)
    }

    fn data_y_range(&self, (xlo, xhi): (f64, f64), height_px: f64) -> (f64, f64) {
        if let Some(r) = self.y_axis.range {
            return fix_range(r);
        }
        let mut ext = Extent::default();
        let inside = |x: f64| x >= xlo && x <= xhi;
        for s in &self.series {
            for &(x, y) in &s.points {
                if inside(x) {
                    ext.add(y);
                    if let SeriesKind::Cells { height, .. } = s.kind {
                        ext.add(y - height / 2.0);
                        ext.add(y + height / 2.0);
                    }
                }
            }
            if matches!(s.kind, SeriesKind::Bars { .. }) {
                ext.add(0.0);
            }
        }
        for m in self.markers.iter().filter(|m| inside(m.x)) {
            ext.add(m.y);
        }
        for b in self.bands.iter().filter(|b| b.horizontal) {
            ext.add(b.from);
            ext.add(b.to);
        }
        let (mut lo, mut hi) = ext.padded(0.08);
        // Bars stand on zero: no margin below them when nothing is negative.
        let bars = self
            .series
            .iter()
            .any(|s| matches!(s.kind, SeriesKind::Bars { .. }));
        if bars && ext.any && ext.lo >= 0.0 {
            lo = 0.0;
        }
        if self.y_axis.range.is_none() {
            // Make room for the labels of markers near the top or bottom edge: grow the
            // range until each label's pixel extent fits in the panel.
            for _ in 0..3 {
                for m in self
                    .markers
                    .iter()
                    .filter(|m| !m.label.is_empty() && inside(m.x))
                {
                    if !m.y.is_finite() {
                        continue;
                    }
                    let h = 15.0 * m.label.lines().count() as f64;
                    let d = m.size_px + 7.0;
                    let (up, down) = match m.label_side {
                        Side::Above => (d + h + 2.0, 0.0),
                        Side::Below => (0.0, d + h + 2.0),
                        Side::Left | Side::Right => (h / 2.0 + 4.0, h / 2.0 + 4.0),
                    };
                    let k_up = (up / height_px).min(0.45);
                    let k_down = (down / height_px).min(0.45);
                    // Top: (hi - y) / (hi - lo) >= k_up, likewise at the bottom.
                    if (hi - m.y) < k_up * (hi - lo) {
                        hi = (m.y - lo * k_up) / (1.0 - k_up);
                    }
                    if (m.y - lo) < k_down * (hi - lo) {
                        lo = (m.y - hi * k_down) / (1.0 - k_down);
                    }
                }
            }
        }
        fix_range((lo, hi))
    }

    fn legend_entries(&self) -> Vec<LegendEntry<'_>> {
        let mut v = Vec::new();
        for s in self.series.iter().filter(|s| !s.label.is_empty()) {
            v.push(LegendEntry::Series(s));
        }
        let mut seen: Vec<&str> = Vec::new();
        for m in self.markers.iter().filter(|m| !m.legend.is_empty()) {
            if !seen.contains(&m.legend.as_str()) {
                seen.push(&m.legend);
                v.push(LegendEntry::Marker(m));
            }
        }
        if self.legend == LegendPlace::Hidden {
            v.clear();
        }
        v
    }

    fn render(
        &self,
        out: &mut String,
        defs: &mut String,
        index: usize,
        f: Frame,
        shared_x: Option<(f64, f64)>,
        show_x: bool,
    ) {
        let xr = shared_x.unwrap_or_else(|| self.data_x_range());
        let yr = self.data_y_range(xr, f.height);
        let map = Map { f, x: xr, y: yr };
        let xt = ticks(xr.0, xr.1, (f.width / 90.0).clamp(3.0, 12.0));
        let y_target = (f.height / 55.0).clamp(3.0, 10.0);
        let yt = if self.y_axis.whole_ticks {
            whole_ticks(yr.0, yr.1, y_target)
        } else {
            ticks(yr.0, yr.1, y_target)
        };
        let clip = format!("dttm-clip-{index}");
        let _ = writeln!(
            defs,
            r#"<clipPath id="{clip}"><rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}"/></clipPath>"#,
            f.left, f.top, f.width, f.height
        );
        let _ = writeln!(out, r#"<g class="panel" id="panel-{index}">"#);
        self.render_grid(out, &map, &xt, &yt);
        self.render_contents(out, &map, &clip);
        self.render_markers(out, &map);
        self.render_axes(out, &map, &xt, &yt, show_x);
        self.render_legend(out, index, f);
        let _ = writeln!(out, "</g>");
    }

    /// The plot area's background and grid lines.
    fn render_grid(&self, out: &mut String, map: &Map, xt: &Ticks, yt: &Ticks) {
        let f = map.f;
        // Plot area and grid.
        let _ = writeln!(
            out,
            r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="#fbfbfc" stroke="none"/>"##,
            f.left, f.top, f.width, f.height
        );
        let mut grid = String::new();
        for &t in &xt.values {
            let px = map.px(t);
            let _ = write!(grid, "M{px:.2} {:.2}V{:.2}", f.top, f.bottom());
        }
        for &t in &yt.values {
            let py = map.py(t);
            let _ = write!(grid, "M{:.2} {py:.2}H{:.2}", f.left, f.right());
        }
        let _ = writeln!(
            out,
            r#"<path d="{grid}" stroke="{}" stroke-width="1" fill="none"/>"#,
            palette::GRID
        );
    }

    /// What the plot area clips: bands, zero lines, rules and series.
    fn render_contents(&self, out: &mut String, map: &Map, clip: &str) {
        let (f, xr, yr) = (map.f, map.x, map.y);
        let _ = writeln!(out, r#"<g clip-path="url(#{clip})">"#);
        for b in &self.bands {
            b.render(out, map);
        }
        if self.y_axis.zero_line && yr.0 < 0.0 && yr.1 > 0.0 {
            let py = map.py(0.0);
            let _ = writeln!(
                out,
                r##"<line x1="{:.2}" y1="{py:.2}" x2="{:.2}" y2="{py:.2}" stroke="#9aa1ab" stroke-width="1.2"/>"##,
                f.left,
                f.right()
            );
        }
        if self.x_axis.zero_line && xr.0 < 0.0 && xr.1 > 0.0 {
            let px = map.px(0.0);
            let _ = writeln!(
                out,
                r##"<line x1="{px:.2}" y1="{:.2}" x2="{px:.2}" y2="{:.2}" stroke="#c3c8cf" stroke-width="1"/>"##,
                f.top,
                f.bottom()
            );
        }
        for r in &self.rules {
            r.render(out, map);
        }
        for s in &self.series {
            s.render(out, map);
        }
        let _ = writeln!(out, "</g>");
    }

    /// The markers within the ranges, then their labels.
    fn render_markers(&self, out: &mut String, map: &Map) {
        let (xr, yr) = (map.x, map.y);
        for m in &self.markers {
            if m.x.is_finite()
                && m.y.is_finite()
                && m.x >= xr.0
                && m.x <= xr.1
                && m.y >= yr.0
                && m.y <= yr.1
            {
                m.render_symbol(out, map.px(m.x), map.py(m.y), m.size_px);
            }
        }
        for m in &self.markers {
            if !m.label.is_empty() && m.x >= xr.0 && m.x <= xr.1 && m.y >= yr.0 && m.y <= yr.1 {
                m.render_label(out, map);
            }
        }
    }

    /// The frame, the ticks and their labels, the axes' titles (the x axis' only when
    /// `show_x`).
    fn render_axes(&self, out: &mut String, map: &Map, xt: &Ticks, yt: &Ticks, show_x: bool) {
        let f = map.f;
        // Axes: a light frame, ticks outside, labels.
        let _ = writeln!(
            out,
            r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="none" stroke="#b9bec6" stroke-width="1"/>"##,
            f.left, f.top, f.width, f.height
        );
        let mut tick_path = String::new();
        for &t in &xt.values {
            let px = map.px(t);
            let _ = write!(tick_path, "M{px:.2} {:.2}v5", f.bottom());
        }
        for &t in &yt.values {
            let py = map.py(t);
            let _ = write!(tick_path, "M{:.2} {py:.2}h-5", f.left);
        }
        let _ = writeln!(
            out,
            r##"<path d="{tick_path}" stroke="#8a919b" stroke-width="1" fill="none"/>"##
        );
        if show_x {
            for &t in &xt.values {
                let _ = writeln!(
                    out,
                    r#"<text x="{:.2}" y="{:.2}" font-size="12" fill="{}" text-anchor="middle">{}</text>"#,
                    map.px(t),
                    f.bottom() + 20.0,
                    palette::GREY,
                    xt.label(t)
                );
            }
            let _ = writeln!(
                out,
                r#"<text x="{:.2}" y="{:.2}" font-size="13" fill="{}" text-anchor="middle">{}</text>"#,
                f.left + f.width / 2.0,
                f.bottom() + 42.0,
                palette::INK,
                esc(&self.x_axis.label)
            );
        }
        for &t in &yt.values {
            let _ = writeln!(
                out,
                r#"<text x="{:.2}" y="{:.2}" font-size="12" fill="{}" text-anchor="end">{}</text>"#,
                f.left - 9.0,
                map.py(t) + 4.0,
                palette::GREY,
                if self.y_axis.magnitude_labels {
                    yt.label(t.abs())
                } else {
                    yt.label(t)
                }
            );
        }
        let (lx, ly) = (f.left - 60.0, f.top + f.height / 2.0);
        let _ = writeln!(
            out,
            r#"<text x="{lx:.2}" y="{ly:.2}" font-size="13" fill="{}" text-anchor="middle" transform="rotate(-90 {lx:.2} {ly:.2})">{}</text>"#,
            palette::INK,
            esc(&self.y_axis.label)
        );
    }

    fn render_legend(&self, out: &mut String, index: usize, f: Frame) {
        let entries = self.legend_entries();
        if entries.is_empty() {
            return;
        }
        // Where each entry's swatch starts, and its text's baseline less 4 px.
        let mut places = vec![(0.0, 0.0); entries.len()];
        if self.legend == LegendPlace::Above {
            // Rows above the panel, each right-aligned, the last just above it.
            let rows = self.legend_rows(f.width);
            let n = rows.len();
            for (r, row) in rows.iter().enumerate() {
                let total = row.iter().map(|&i| entries[i].width()).sum::<f64>()
                    + ENTRY_GAP * (row.len() as f64 - 1.0);
                let y = f.top - 13.0 - LEGEND_LINE * (n - 1 - r) as f64;
                let mut x = f.right() - total;
                for &i in row {
                    places[i] = (x, y);
                    x += entries[i].width() + ENTRY_GAP;
                }
            }
        } else {
            // Inside the panel the entries stack in a box.
            let w = entries.iter().map(|e| e.width()).fold(0.0, f64::max) + 20.0;
            let h = entries.len() as f64 * 19.0 + 10.0;
            let (x0, y0) = match self.legend {
                LegendPlace::TopLeft => (f.left + 10.0, f.top + 10.0),
                LegendPlace::TopRight => (f.right() - 10.0 - w, f.top + 10.0),
                LegendPlace::BottomLeft => (f.left + 10.0, f.bottom() - 10.0 - h),
                _ => (f.right() - 10.0 - w, f.bottom() - 10.0 - h),
            };
            let _ = writeln!(
                out,
                r##"<rect x="{x0:.2}" y="{y0:.2}" width="{w:.2}" height="{h:.2}" rx="4" fill="#ffffff" fill-opacity="0.92" stroke="#d5d9df"/>"##
            );
            for (i, p) in places.iter_mut().enumerate() {
                *p = (x0 + 10.0, y0 + 14.5 + 19.0 * i as f64);
            }
        }
        for (k, (e, &(x, y))) in entries.iter().zip(&places).enumerate() {
            // Each entry, swatch and text, is one group: `explore::png::layout_faults`
            // finds the legend by these ids.
            let _ = writeln!(out, r#"<g id="legend-{index}-{k}">"#);
            match e {
                LegendEntry::Series(s) => match s.kind {
                    SeriesKind::Bars { .. } => {
                        let _ = writeln!(
                            out,
                            r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="10" fill="{}" fill-opacity="0.75"/>"#,
                            x + 6.0,
                            y - 5.0,
                            SWATCH - 12.0,
                            esc(&s.color)
                        );
                    }
                    SeriesKind::Cells { .. } => {
                        // A cell as the map draws one (see `render_cells`).
                        let (stroke, sw) = s.cell_stroke();
                        let _ = writeln!(
                            out,
                            r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="10" fill="{}" stroke="{}" stroke-width="{sw:.2}"/>"#,
                            x + 6.0,
                            y - 5.0,
                            SWATCH - 12.0,
                            esc(&s.color),
                            esc(stroke)
                        );
                    }
                    _ => {
                        let dash = if s.dash.is_empty() {
                            String::new()
                        } else {
                            format!(r#" stroke-dasharray="{}""#, esc(&s.dash))
                        };
                        let _ = writeln!(
                            out,
                            r#"<line x1="{x:.2}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="{}" stroke-width="{:.2}" stroke-linecap="round"{dash}/>"#,
                            x + SWATCH,
                            esc(&s.color),
                            s.width_px.clamp(1.0, 4.0)
                        );
                    }
                },
                LegendEntry::Marker(m) => {
                    m.render_symbol(out, x + SWATCH / 2.0, y, m.size_px.min(6.0));
                }
            }
            let _ = writeln!(
                out,
                r#"<text x="{:.2}" y="{:.2}" font-size="12" fill="{}">{}</text>"#,
                x + SWATCH + SWATCH_GAP,
                y + 4.0,
                palette::INK,
                esc(e.text())
            );
            let _ = writeln!(out, "</g>");
        }
    }
}

enum LegendEntry<'a> {
    Series(&'a Series),
    Marker(&'a Marker),
}

impl LegendEntry<'_> {
    fn text(&self) -> &str {
        match self {
            LegendEntry::Series(s) => &s.label,
            LegendEntry::Marker(m) => &m.legend,
        }
    }
    /// Swatch and text, px.
    fn width(&self) -> f64 {
        SWATCH + SWATCH_GAP + text_width(self.text(), 12.0)
    }
}

impl Series {
    /// A solid line, 2 px wide.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: &str) -> Series {
        Series {
            label: label.into(),
            points,
            color: color.into(),
            width_px: 2.0,
            dash: String::new(),
            kind: SeriesKind::Line,
            outline: String::new(),
        }
    }
    /// A step line (each value held until the next point).
    pub fn steps(label: impl Into<String>, points: Vec<(f64, f64)>, color: &str) -> Series {
        Series {
            kind: SeriesKind::Steps,
            ..Series::line(label, points, color)
        }
    }
    /// Bars from zero, `bar_width` wide in x units, centred on each point's x.
    pub fn bars(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        bar_width: f64,
        color: &str,
    ) -> Series {
        Series {
            kind: SeriesKind::Bars { width: bar_width },
            ..Series::line(label, points, color)
        }
    }
    /// Heat-map cells, `cell_width` by `cell_height` in data units, centred on each point.
    pub fn cells(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        cell_width: f64,
        cell_height: f64,
        color: &str,
    ) -> Series {
        Series {
            kind: SeriesKind::Cells {
                width: cell_width,
                height: cell_height,
            },
            ..Series::line(label, points, color)
        }
    }
    /// Sets the stroke width, px.
    pub fn width(mut self, px: f64) -> Series {
        self.width_px = px;
        self
    }
    /// Makes the line dashed.
    pub fn dashed(mut self) -> Series {
        self.dash = "6 4".into();
        self
    }
    /// Edges each cell in `color` (cells that must show on any background, white ones
    /// included).
    pub fn outlined(mut self, color: &str) -> Series {
        self.outline = color.into();
        self
    }

    /// A cell's edge: colour and width, px.
    fn cell_stroke(&self) -> (&str, f64) {
        if self.outline.is_empty() {
            (&self.color, 0.4)
        } else {
            (&self.outline, 0.8)
        }
    }

    fn render(&self, out: &mut String, map: &Map) {
        let color = esc(&self.color);
        match self.kind {
            SeriesKind::Bars { width } => {
                let y0 = map.py(0.0);
                for &(x, y) in &self.points {
                    if !(x.is_finite() && y.is_finite()) {
                        continue;
                    }
                    let xa = map.px(x - width / 2.0);
                    let xb = map.px(x + width / 2.0);
                    let yv = map.py(y);
                    let _ = writeln!(
                        out,
                        r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="{color}" fill-opacity="0.75" stroke="#ffffff" stroke-width="0.8"/>"##,
                        xa.min(xb),
                        yv.min(y0),
                        (xb - xa).abs(),
                        (yv - y0).abs()
                    );
                }
            }
            SeriesKind::Cells { width, height } => {
                let (stroke, sw) = self.cell_stroke();
                let stroke = (esc(stroke), sw);
                render_cells(out, map, (&color, stroke), width, height, &self.points)
            }
            SeriesKind::Line | SeriesKind::Steps => {
                let dash = if self.dash.is_empty() {
                    String::new()
                } else {
                    format!(r#" stroke-dasharray="{}""#, esc(&self.dash))
                };
                let steps = self.kind == SeriesKind::Steps;
                for run in finite_runs(&self.points) {
                    let mut pts = String::new();
                    let mut prev: Option<(f64, f64)> = None;
                    for &(x, y) in run {
                        let (px, py) = (map.px(x), map.py(y));
                        if let (true, Some((_, qy))) = (steps, prev) {
                            let _ = write!(pts, "{px:.2},{qy:.2} ");
                        }
                        let _ = write!(pts, "{px:.2},{py:.2} ");
                        prev = Some((px, py));
                    }
                    let _ = writeln!(
                        out,
                        r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="{:.2}" stroke-linejoin="round" stroke-linecap="round"{dash}/>"#,
                        pts.trim_end(),
                        self.width_px
                    );
                }
            }
        }
    }
}

/// Heat-map cells as one path; horizontal neighbours of a row are merged into one
/// rectangle, so a map of many cells stays small (unless the cells are outlined in
/// another colour than their fill: each keeps its edges).
fn render_cells(
    out: &mut String,
    map: &Map,
    (color, (stroke, stroke_px)): (&str, (String, f64)),
    width: f64,
    height: f64,
    points: &[(f64, f64)],
) {
    let mut cells: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if cells.is_empty() || !(width.is_finite() && height.is_finite()) {
        return;
    }
    cells.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.total_cmp(&b.0)));
    let merge = stroke == color;
    let mut d = String::new();
    let mut i = 0;
    while i < cells.len() {
        let (x0, y) = cells[i];
        let mut j = i;
        while merge
            && j + 1 < cells.len()
            && cells[j + 1].1 == y
            && (cells[j + 1].0 - cells[j].0 - width).abs() <= 1e-6 * width.abs()
        {
            j += 1;
        }
        let xa = map.px(x0 - width / 2.0);
        let xb = map.px(cells[j].0 + width / 2.0);
        let ya = map.py(y + height / 2.0);
        let yb = map.py(y - height / 2.0);
        let _ = write!(
            d,
            "M{:.2} {:.2}H{:.2}V{:.2}H{:.2}Z",
            xa.min(xb),
            ya.min(yb),
            xa.max(xb),
            ya.max(yb),
            xa.min(xb)
        );
        i = j + 1;
    }
    // A hairline of the same colour hides the seams between neighbouring cells (or the
    // series' outline edges them).
    let _ = writeln!(
        out,
        r#"<path d="{d}" fill="{color}" stroke="{stroke}" stroke-width="{stroke_px:.2}"/>"#
    );
}

/// Maximal runs of consecutive finite points.
fn finite_runs(points: &[(f64, f64)]) -> impl Iterator<Item = &[(f64, f64)]> {
    points
        .split(|(x, y)| !(x.is_finite() && y.is_finite()))
        .filter(|r| !r.is_empty())
}

impl Marker {
    /// A filled circle of radius 5 px.
    pub fn new(x: f64, y: f64, color: &str) -> Marker {
        Marker {
            x,
            y,
            color: color.into(),
            shape: Shape::Circle,
            filled: true,
            size_px: 5.0,
            label: String::new(),
            label_side: Side::Right,
            legend: String::new(),
        }
    }
    /// Open symbol (white inside).
    pub fn open(mut self) -> Marker {
        self.filled = false;
        self
    }
    /// Sets the symbol.
    pub fn shape(mut self, shape: Shape) -> Marker {
        self.shape = shape;
        self
    }
    /// Sets the radius, px.
    pub fn size(mut self, px: f64) -> Marker {
        self.size_px = px;
        self
    }
    /// Labels the marker on the plot.
    pub fn label(mut self, text: impl Into<String>, side: Side) -> Marker {
        self.label = text.into();
        self.label_side = side;
        self
    }
    /// Names the marker in the legend.
    pub fn legend(mut self, text: impl Into<String>) -> Marker {
        self.legend = text.into();
        self
    }

    fn render_symbol(&self, out: &mut String, cx: f64, cy: f64, r: f64) {
        let color = esc(&self.color);
        let (fill, stroke, sw) = if self.filled {
            (color.clone(), "#ffffff".to_string(), 1.5)
        } else {
            ("#ffffff".to_string(), color.clone(), 2.0)
        };
        let style = format!(r#"fill="{fill}" stroke="{stroke}" stroke-width="{sw}""#);
        match self.shape {
            Shape::Circle => {
                let _ = writeln!(
                    out,
                    r#"<circle cx="{cx:.2}" cy="{cy:.2}" r="{r:.2}" {style}/>"#
                );
            }
            Shape::Diamond => {
                let r = r * 1.25;
                let _ = writeln!(
                    out,
                    r#"<path d="M{cx:.2} {:.2}L{:.2} {cy:.2}L{cx:.2} {:.2}L{:.2} {cy:.2}Z" {style}/>"#,
                    cy - r,
                    cx + r,
                    cy + r,
                    cx - r
                );
            }
            Shape::TriangleUp | Shape::TriangleDown => {
                let r = r * 1.25;
                let s = if self.shape == Shape::TriangleUp {
                    1.0
                } else {
                    -1.0
                };
                let _ = writeln!(
                    out,
                    r#"<path d="M{cx:.2} {:.2}L{:.2} {:.2}L{:.2} {:.2}Z" {style}/>"#,
                    cy - s * r,
                    cx + 0.87 * r,
                    cy + s * 0.5 * r,
                    cx - 0.87 * r,
                    cy + s * 0.5 * r
                );
            }
        }
    }

    fn render_label(&self, out: &mut String, map: &Map) {
        let (cx, cy) = (map.px(self.x), map.py(self.y));
        let lines: Vec<&str> = self.label.lines().collect();
        let w = lines
            .iter()
            .map(|l| text_width(l, 12.0))
            .fold(0.0, f64::max);
        let line_h = 15.0;
        let h = line_h * lines.len() as f64;
        let d = self.size_px + 7.0;
        let f = map.f;
        // Flip a label that would run out of the panel.
        let side = match self.label_side {
            Side::Right if cx + d + w > f.right() => Side::Left,
            Side::Left if cx - d - w < f.left => Side::Right,
            Side::Above if cy - d - h < f.top => Side::Below,
            Side::Below if cy + d + h > f.bottom() => Side::Above,
            s => s,
        };
        let (x, anchor, y_first) = match side {
            Side::Right => (cx + d, "start", cy - h / 2.0 + 11.0),
            Side::Left => (cx - d, "end", cy - h / 2.0 + 11.0),
            Side::Above => (cx, "middle", cy - d - h + 11.0),
            Side::Below => (cx, "middle", cy + d + 11.0),
        };
        let _ = write!(
            out,
            r##"<text x="{x:.2}" y="{y_first:.2}" font-size="12" fill="{}" text-anchor="{anchor}" stroke="#ffffff" stroke-width="3.5" stroke-linejoin="round" paint-order="stroke">"##,
            esc(&self.color)
        );
        for (i, line) in lines.iter().enumerate() {
            let weight = if i == 0 && lines.len() > 1 {
                r#" font-weight="600""#
            } else {
                ""
            };
            let _ = write!(
                out,
                r#"<tspan x="{x:.2}" dy="{}"{weight}>{}</tspan>"#,
                if i == 0 { 0.0 } else { line_h },
                esc(line)
            );
        }
        let _ = writeln!(out, "</text>");
    }
}

impl Band {
    /// A band between two y values.
    pub fn horizontal(from: f64, to: f64, color: &str) -> Band {
        Band {
            horizontal: true,
            from,
            to,
            color: color.into(),
            label: String::new(),
            label_side: Side::Left,
        }
    }
    /// A band between two x values.
    pub fn vertical(from: f64, to: f64, color: &str) -> Band {
        Band {
            horizontal: false,
            label_side: Side::Above,
            ..Band::horizontal(from, to, color)
        }
    }
    /// Labels the band (at its left end, or top for a vertical band).
    pub fn label(mut self, text: impl Into<String>) -> Band {
        self.label = text.into();
        self
    }
    /// Moves the label (see [`Band::label_side`]).
    pub fn label_at(mut self, side: Side) -> Band {
        self.label_side = side;
        self
    }

    fn render(&self, out: &mut String, map: &Map) {
        if !(self.from.is_finite() && self.to.is_finite()) {
            return;
        }
        let f = map.f;
        let color = esc(&self.color);
        let (x, y, w, h) = if self.horizontal {
            let (a, b) = (map.py(self.from), map.py(self.to));
            (f.left, a.min(b), f.width, (a - b).abs())
        } else {
            let (a, b) = (map.px(self.from), map.px(self.to));
            (a.min(b), f.top, (a - b).abs(), f.height)
        };
        let _ = writeln!(
            out,
            r#"<rect x="{x:.2}" y="{y:.2}" width="{w:.2}" height="{h:.2}" fill="{color}" fill-opacity="0.10"/>"#
        );
        // Thin edges make the span readable where it is narrow.
        let edges = if self.horizontal {
            format!(
                "M{x:.2} {y:.2}H{:.2}M{x:.2} {:.2}H{:.2}",
                x + w,
                y + h,
                x + w
            )
        } else {
            format!(
                "M{x:.2} {y:.2}V{:.2}M{:.2} {y:.2}V{:.2}",
                y + h,
                x + w,
                y + h
            )
        };
        let _ = writeln!(
            out,
            r#"<path d="{edges}" stroke="{color}" stroke-opacity="0.35" stroke-width="1" stroke-dasharray="3 3" fill="none"/>"#
        );
        if !self.label.is_empty() {
            let (lx, ly, anchor) = match (self.horizontal, self.label_side) {
                (true, Side::Right) => (f.right() - 8.0, y + h / 2.0 + 4.0, "end"),
                (true, _) => (f.left + 8.0, y + h / 2.0 + 4.0, "start"),
                (false, Side::Below) => (x + w / 2.0, f.bottom() - 8.0, "middle"),
                (false, _) => (x + w / 2.0, f.top + 14.0, "middle"),
            };
            let _ = writeln!(
                out,
                r#"<text x="{lx:.2}" y="{ly:.2}" font-size="11" fill="{color}" text-anchor="{anchor}" font-style="italic">{}</text>"#,
                esc(&self.label)
            );
        }
    }
}

impl Rule {
    /// A horizontal line at `y`.
    pub fn horizontal(y: f64, color: &str) -> Rule {
        Rule {
            horizontal: true,
            at: y,
            color: color.into(),
            dashed: true,
            label: String::new(),
        }
    }
    /// A vertical line at `x`.
    pub fn vertical(x: f64, color: &str) -> Rule {
        Rule {
            horizontal: false,
            ..Rule::horizontal(x, color)
        }
    }
    /// Labels the line.
    pub fn label(mut self, text: impl Into<String>) -> Rule {
        self.label = text.into();
        self
    }
    /// Makes the line solid.
    pub fn solid(mut self) -> Rule {
        self.dashed = false;
        self
    }

    fn render(&self, out: &mut String, map: &Map) {
        if !self.at.is_finite() {
            return;
        }
        let f = map.f;
        let color = esc(&self.color);
        let dash = if self.dashed {
            r#" stroke-dasharray="5 4""#
        } else {
            ""
        };
        let (x1, y1, x2, y2) = if self.horizontal {
            let y = map.py(self.at);
            (f.left, y, f.right(), y)
        } else {
            let x = map.px(self.at);
            (x, f.top, x, f.bottom())
        };
        let _ = writeln!(
            out,
            r#"<line x1="{x1:.2}" y1="{y1:.2}" x2="{x2:.2}" y2="{y2:.2}" stroke="{color}" stroke-width="1.2"{dash}/>"#
        );
        if !self.label.is_empty() {
            let (lx, ly, anchor) = if self.horizontal {
                (f.right() - 6.0, y1 - 5.0, "end")
            } else {
                (x1 + 5.0, f.top + 14.0, "start")
            };
            let _ = writeln!(
                out,
                r#"<text x="{lx:.2}" y="{ly:.2}" font-size="11" fill="{color}" text-anchor="{anchor}">{}</text>"#,
                esc(&self.label)
            );
        }
    }
}

/// The pixel rectangle of a panel's plotting area.
#[derive(Debug, Clone, Copy)]
struct Frame {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
}

impl Frame {
    fn right(&self) -> f64 {
        self.left + self.width
    }
    fn bottom(&self) -> f64 {
        self.top + self.height
    }
}

/// Data to pixels.
struct Map {
    f: Frame,
    x: (f64, f64),
    y: (f64, f64),
}

impl Map {
    fn px(&self, x: f64) -> f64 {
        let v = self.f.left + (x - self.x.0) / (self.x.1 - self.x.0) * self.f.width;
        v.clamp(-1e6, 1e6)
    }
    fn py(&self, y: f64) -> f64 {
        let v = self.f.bottom() - (y - self.y.0) / (self.y.1 - self.y.0) * self.f.height;
        v.clamp(-1e6, 1e6)
    }
}

#[derive(Default)]
struct Extent {
    lo: f64,
    hi: f64,
    any: bool,
}

impl Extent {
    fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        if self.any {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        } else {
            (self.lo, self.hi, self.any) = (v, v, true);
        }
    }
    fn padded(&self, frac: f64) -> (f64, f64) {
        if !self.any {
            return (0.0, 1.0);
        }
        let span = self.hi - self.lo;
        fix_range((self.lo - frac * span, self.hi + frac * span))
    }
}

/// A usable range: finite, increasing, not empty.
fn fix_range((lo, hi): (f64, f64)) -> (f64, f64) {
    let (lo, hi) = match (lo.is_finite(), hi.is_finite()) {
        (true, true) => (lo.min(hi), lo.max(hi)),
        (true, false) => (lo, lo + 1.0),
        (false, true) => (hi - 1.0, hi),
        (false, false) => (0.0, 1.0),
    };
    if hi - lo > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - d, hi + d)
    }
}

/// Tick values and how to print them.
#[derive(Debug, Clone, PartialEq)]
pub struct Ticks {
    /// The tick positions, increasing.
    pub values: Vec<f64>,
    /// The spacing.
    pub step: f64,
    /// Decimals that print every tick exactly.
    pub decimals: usize,
}

impl Ticks {
    /// A tick's text, with a true minus sign.
    pub fn label(&self, v: f64) -> String {
        let v = if v.abs() < self.step * 1e-9 { 0.0 } else { v };
        let s = format!("{:.*}", self.decimals, v);
        match s.strip_prefix('-') {
            Some(rest) => format!("\u{2212}{rest}"),
            None => s,
        }
    }
}

/// About `target` ticks on [lo, hi] at a spacing of 1, 2, 2.5 or 5 times a power of ten.
pub fn ticks(lo: f64, hi: f64, target: f64) -> Ticks {
    let (lo, hi) = fix_range((lo, hi));
    let raw = (hi - lo) / target.max(1.0);
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let nice = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 2.5 {
        2.5
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    let step = nice * mag;
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    let values: Vec<f64> = (first..=last.max(first)).map(|i| i as f64 * step).collect();
    let decimals = (0..=9)
        .find(|&d| {
            let scaled = step * 10f64.powi(d as i32);
            (scaled - scaled.round()).abs() < 1e-6 * scaled.max(1.0)
        })
        .unwrap_or(9);
    Ticks {
        values,
        step,
        decimals,
    }
}

/// About `target` ticks on [lo, hi] at a whole step of 1, 2 or 5 times a power of ten
/// (counts: never 2.5, never less than 1).
fn whole_ticks(lo: f64, hi: f64, target: f64) -> Ticks {
    let (lo, hi) = fix_range((lo, hi));
    let raw = ((hi - lo) / target.max(1.0) * 0.75).max(1.0);
    let mut step = 1.0;
    for k in 0..300 {
        step = [1.0, 2.0, 5.0][k % 3] * 10f64.powi((k / 3) as i32);
        if step >= raw {
            break;
        }
    }
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    Ticks {
        values: (first..=last.max(first)).map(|i| i as f64 * step).collect(),
        step,
        decimals: 0,
    }
}

/// Approximate rendered width of a text, px: the advance widths of DejaVu Sans (the
/// font of the PNG copies, and wider than the Helvetica-like faces a browser picks
/// first), so that what fits at this width fits in every rendering.
fn text_width(s: &str, font_px: f64) -> f64 {
    s.chars()
        .map(|c| match c {
            ' ' | '.' | ',' | ':' | ';' | '\'' | '|' | '!' => 0.32,
            'i' | 'j' | 'l' | 'I' => 0.28,
            'f' | 't' | '(' | ')' | '[' | ']' | '-' => 0.39,
            'r' => 0.41,
            's' | 'z' | 'c' => 0.55,
            'm' => 0.98,
            'w' => 0.82,
            'W' => 0.99,
            'M' => 0.87,
            '\u{2013}' => 0.50,
            '\u{2192}' | '\u{2264}' | '\u{2265}' | '\u{2212}' | '\u{b1}' | '\u{d7}' => 0.84,
            c if c.is_ascii_digit() => 0.64,
            c if c.is_uppercase() => 0.76,
            _ => 0.62,
        })
        .sum::<f64>()
        * font_px
}

/// Escapes text for XML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        let t = ticks(-30.0, 30.0, 8.0);
        assert_eq!(t.step, 10.0);
        assert_eq!(t.values, vec![-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0]);
        assert_eq!(t.label(-20.0), "\u{2212}20");
        let t = ticks(0.0, 1.0, 4.0);
        assert_eq!(t.step, 0.25);
        assert_eq!(t.decimals, 2);
        assert_eq!(t.label(0.5), "0.50");
        let t = ticks(5.0, 5.0, 5.0);
        assert!(!t.values.is_empty());
    }

    #[test]
    fn cell_swatches_are_drawn_as_the_cells() {
        let svg = Figure::new("cells")
            .panel(
                Panel::new("x", "y")
                    .series(Series::cells("band", vec![(0.0, 0.0)], 1.0, 1.0, "#440154"))
                    .series(
                        Series::cells("dot", vec![(1.0, 0.0)], 0.3, 0.3, "#ffffff")
                            .outlined(palette::INK),
                    ),
            )
            .to_svg();
        // Cell and swatch: the fill opaque, edged by the fill's hairline or the outline.
        assert_eq!(
            svg.matches(r##"fill="#440154" stroke="#440154" stroke-width="0.40""##)
                .count(),
            2,
            "{svg}"
        );
        assert_eq!(
            svg.matches(r##"fill="#ffffff" stroke="#222831" stroke-width="0.80""##)
                .count(),
            2,
            "{svg}"
        );
        assert!(!svg.contains("fill-opacity=\"0.75\""), "{svg}");
    }

    #[test]
    fn whole_ticks_are_whole() {
        for (lo, hi) in [
            (-4.0, 4.0),
            (0.0, 3.0),
            (-5.0, 5.0),
            (-30.0, 120.0),
            (0.0, 1.0),
        ] {
            let t = whole_ticks(lo, hi, 3.6);
            assert!(t.step >= 1.0 && t.step.fract() == 0.0, "{lo}..{hi}: {t:?}");
            assert!(t
                .values
                .iter()
                .all(|v| v.fract() == 0.0 && *v >= lo && *v <= hi));
            assert!(t.values.len() >= 2, "{lo}..{hi}: {t:?}");
        }
        assert_eq!(whole_ticks(-4.0, 4.0, 3.6).step, 2.0);
    }

    #[test]
    fn text_is_escaped_and_bad_points_break_lines() {
        let svg = Figure::new("a < b & \"c\"")
            .panel(Panel::new("x", "y").series(Series::line(
                "s",
                vec![(0.0, 0.0), (1.0, f64::NAN), (2.0, 1.0), (3.0, 2.0)],
                palette::BLUE,
            )))
            .to_svg();
        assert!(svg.contains("a &lt; b &amp; &quot;c&quot;"));
        assert!(!svg.contains("NaN"));
        // One run of one point and one of two: two polylines.
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<svg").count(), 1);
        assert!(svg.trim_end().ends_with("</svg>"));
    }

    #[test]
    fn empty_and_degenerate_figures_render() {
        let svg = Figure::new("").to_svg();
        assert!(svg.starts_with("<svg"));
        let svg = Figure::new("flat")
            .panel(
                Panel::new("x", "y")
                    .series(Series::bars("h", vec![(1.0, 3.0), (2.0, 3.0)], 0.8, "red"))
                    .marker(Marker::new(f64::INFINITY, 0.0, "blue").label("gone", Side::Left)),
            )
            .to_svg();
        assert_eq!(svg.matches("fill-opacity=\"0.75\"").count(), 3); // 2 bars + legend
        assert!(!svg.contains("gone"));
    }
}
