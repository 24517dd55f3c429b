//! Tristability over a grid of two design parameters (`dttm map`).
//!
//! Every cell is the nominal design with the two parameters set to the cell's values,
//! analysed on its own ([`analyse_on_grid`](crate::analysis::analyse_on_grid) at
//! [`COARSE_GRID_STEP_UM`] unless told otherwise, over its default range widened to whole
//! grid steps). Cells whose lower part is the same bit for bit share that part's loading
//! walk, solved once over the widest of their ranges: a walk goes out from rest point
//! after point, so a cell whose grid is that walk's first points on each side of 0 (bit
//! for bit, as whole steps of 0.25 um make them) takes the same states from it that it
//! would solve; any other cell solves its own. A cell is tristable, or not (with its
//! stable positions and the reason), or the solver failed there (with the solver's
//! message): nothing is dropped.
//!
//! Promise: [`map_design`] either refuses the whole grid before solving anything (an axis
//! that does not apply, or a cell whose geometry is invalid: the error names the key and
//! the cell), or returns exactly `x.n * y.n` cells in row-major order (`iy * x.n + ix`).

use super::par_map;
use super::params::{Param, Parts};
use crate::analysis::{
    analyse_on_grid_by, analysis_grid, analysis_step, default_range_um, Analysis, Stability,
    COARSE_GRID_STEP_UM,
};
use crate::design::Design;
use crate::force_model::Model;
use crate::model::SolveError;
use crate::plot::{palette, ticks, Figure, LegendPlace, Marker, Panel, Series, Side};
use std::io::{self, Write};

/// Most points on one axis of a map.
pub const MAX_AXIS_POINTS: usize = 2000;

/// One axis of a map: a parameter swept over `n` evenly spaced values, `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// The parameter.
    pub param: Param,
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of values (at least 1).
    pub n: usize,
}

impl Axis {
    /// Parses `NAME:FROM:TO:N` (`upper.theta1o_deg:2:6:100`).
    pub fn parse(spec: &str) -> Result<Axis, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        let [name, from, to, n] = parts[..] else {
            return Err(format!(
                "axis `{spec}` is not NAME:FROM:TO:N (e.g. upper.theta1o_deg:2:6:100)"
            ));
        };
        let param = Param::parse(name)?;
        let num = |s: &str, what: &str| -> Result<f64, String> {
            match s.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!(
                    "axis `{spec}`: {what} `{s}` is not a finite number"
                )),
            }
        };
        let from = num(from, "FROM")?;
        let to = num(to, "TO")?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("axis `{spec}`: N `{n}` is not a whole number"))?;
        if n == 0 || n > MAX_AXIS_POINTS {
            return Err(format!(
                "axis `{spec}`: N must be between 1 and {MAX_AXIS_POINTS}, found {n}"
            ));
        }
        if n > 1 && from == to {
            return Err(format!(
                "axis `{spec}`: FROM and TO are equal; use N = 1 for a single value"
            ));
        }
        Ok(Axis { param, from, to, n })
    }

    /// The values, from `from` to `to` inclusive.
    pub fn values(&self) -> Vec<f64> {
        crate::model::linspace(self.from, self.to, self.n)
    }

    /// The spacing between values (1 for a single value).
    pub fn step(&self) -> f64 {
        if self.n > 1 {
            (self.to - self.from) / (self.n - 1) as f64
        } else {
            1.0
        }
    }

    /// Axis label with unit: `upper.theta1o_deg (deg)`.
    pub fn label(&self) -> String {
        match self.param.unit() {
            "" => self.param.to_string(),
            u => format!("{} ({u})", self.param),
        }
    }
}

/// Why a map was refused before anything was solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", keyed(.key, .reason))]
pub struct MapError {
    /// The key at fault (dotted), or empty.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// `key `KEY`: REASON`, or the reason alone without a key.
fn keyed(key: &str, reason: &str) -> String {
    if key.is_empty() {
        reason.to_string()
    } else {
        format!("key `{key}`: {reason}")
    }
}

/// What a cell of the map is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CellStatus {
    /// Three stable positions separated by two unstable ones.
    Tristable,
    /// Tristable, and a part snaps on the loading or the return path (its branch of
    /// minima ends at a fold): the two paths differ.
    TristableSnaps,
    /// One stable position.
    Monostable,
    /// Two stable positions.
    Bistable,
    /// Some other pattern of equilibria.
    Other,
    /// The solver found no converged minimum somewhere.
    SolverError,
}

impl CellStatus {
    /// All, in legend order.
    pub const ALL: [CellStatus; 6] = [
        CellStatus::Tristable,
        CellStatus::TristableSnaps,
        CellStatus::Bistable,
        CellStatus::Monostable,
        CellStatus::Other,
        CellStatus::SolverError,
    ];

    /// The word in the CSV.
    pub fn as_str(self) -> &'static str {
        match self {
            CellStatus::Tristable => "tristable",
            CellStatus::TristableSnaps => "tristable_part_snaps",
            CellStatus::Monostable => "monostable",
            CellStatus::Bistable => "bistable",
            CellStatus::Other => "other",
            CellStatus::SolverError => "solver_error",
        }
    }

    /// The class in words: `tristable, part snaps`, `solver error`, ...
    pub fn label(self) -> &'static str {
        match self {
            CellStatus::TristableSnaps => "tristable, part snaps",
            CellStatus::SolverError => "solver error",
            s => s.as_str(),
        }
    }

    /// Whether the device is tristable (whether or not a part snaps).
    pub fn is_tristable(self) -> bool {
        matches!(self, CellStatus::Tristable | CellStatus::TristableSnaps)
    }

    /// The status of an analysed device.
    pub fn of(outcome: &Result<Analysis, SolveError>) -> CellStatus {
        match outcome {
            Err(_) => CellStatus::SolverError,
            Ok(a) if a.tristable.is_some() && !a.snaps.is_empty() => CellStatus::TristableSnaps,
            Ok(a) if a.tristable.is_some() => CellStatus::Tristable,
            Ok(a) => match stable_positions(a).len() {
                1 => CellStatus::Monostable,
                2 => CellStatus::Bistable,
                _ => CellStatus::Other,
            },
        }
    }
}

/// The stable positions of an analysis, um, increasing.
pub fn stable_positions(a: &Analysis) -> Vec<f64> {
    a.equilibria
        .iter()
        .filter(|e| e.kind == Stability::Stable)
        .map(|e| e.x_um)
        .collect()
}

/// The unstable positions of an analysis, um, increasing.
pub fn unstable_positions(a: &Analysis) -> Vec<f64> {
    a.equilibria
        .iter()
        .filter(|e| e.kind == Stability::Unstable)
        .map(|e| e.x_um)
        .collect()
}

/// The narrower of the two return windows (up -> center, down -> center) of a tristable
/// analysis, uN (negative when one is empty).
pub fn narrower_return_window_un(a: &Analysis) -> Option<f64> {
    let t = a.tristable?;
    let ts = t.transitions();
    Some(ts[2].width_un().min(ts[3].width_un()))
}

/// One cell: the two parameter values and what the analysis found.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Value of the x parameter.
    pub x: f64,
    /// Value of the y parameter.
    pub y: f64,
    /// The analysis, or the solver's failure.
    pub outcome: Result<Analysis, SolveError>,
}

impl Cell {
    /// Tristable, monostable, ... or solver error.
    pub fn status(&self) -> CellStatus {
        CellStatus::of(&self.outcome)
    }
}

/// A computed map.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignMap {
    /// The nominal design every cell starts from.
    pub design: Design,
    /// The horizontal axis.
    pub x: Axis,
    /// The vertical axis.
    pub y: Axis,
    /// `x.n * y.n` cells, row-major (`iy * x.n + ix`).
    pub cells: Vec<Cell>,
    /// The grid step of the root search, um.
    pub grid_step_um: f64,
}

/// The design of one cell, validated.
fn cell_design(design: &Design, x: &Axis, xv: f64, y: &Axis, yv: f64) -> Result<Design, MapError> {
    let mut d = design.clone();
    x.param.set(&mut d, xv);
    y.param.set(&mut d, yv);
    d.validate().map_err(|(key, reason)| MapError {
        key,
        reason: format!("{reason} (at {} = {xv}, {} = {yv})", x.param, y.param),
    })?;
    Ok(d)
}

fn overlaps(a: Param, b: Param) -> bool {
    match (a, b) {
        (Param::Scalar(s), Param::Scalar(t)) => s == t,
        (Param::Part { parts: p, key: k }, Param::Part { parts: q, key: l }) => {
            k == l && (p == q || p == Parts::Both || q == Parts::Both)
        }
        _ => false,
    }
}

/// Analyses every cell of the grid `x` by `y` around `design`; `progress` is called once
/// per cell. `grid_step_um` is the root search's grid ([`COARSE_GRID_STEP_UM`] is the
/// explorer's default; [`crate::analysis::GRID_STEP_UM`] is that of `dttm check`).
pub fn map_design(
    design: &Design,
    x: &Axis,
    y: &Axis,
    grid_step_um: f64,
    progress: &(dyn Fn() + Sync),
) -> Result<DesignMap, MapError> {
    for a in [x, y] {
        a.param.applies_to(design).map_err(|reason| MapError {
            key: a.param.dotted(),
            reason,
        })?;
    }
    if overlaps(x.param, y.param) {
        return Err(MapError {
            key: String::new(),
            reason: format!(
                "the two axes move the same parameter ({} and {})",
                x.param, y.param
            ),
        });
    }
    let (xs, ys) = (x.values(), y.values());
    // Made and checked on every core (tens of ms for 10 000 cells); the first bad cell
    // in row-major order is the one named, as when made one after another.
    let at: Vec<(f64, f64)> = ys
        .iter()
        .flat_map(|&yv| xs.iter().map(move |&xv| (xv, yv)))
        .collect();
    let designs = par_map(
        &at,
        |&(xv, yv)| cell_design(design, x, xv, y, yv).map(|d| (xv, yv, d)),
        &|| {},
    )
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    let cells = analyse_cells(&designs, grid_step_um, progress);
    Ok(DesignMap {
        design: design.clone(),
        x: *x,
        y: *y,
        cells,
        grid_step_um,
    })
}

/// A cell's device, ready to analyse: its model and range, and which shared lower-part
/// walk it takes (an index into the walks of [`analyse_cells`]).
struct Prepared {
    x: f64,
    y: f64,
    device: Model,
    range: (f64, f64),
    shared: Option<usize>,
}

/// Every cell analysed, in order. Cells whose devices have the same lower part (bit for
/// bit) take that part's loading walk from one walk over the widest of their ranges,
/// solved once (with an axis that moves only the upper part, once per row instead of
/// once per cell), where their grid is its first points on each side of 0; the results
/// are the same either way.
fn analyse_cells(
    designs: &[(f64, f64, Design)],
    grid_step_um: f64,
    progress: &(dyn Fn() + Sync),
) -> Vec<Cell> {
    use std::collections::HashMap;
    let mut cells: Vec<Prepared> = par_map(
        designs,
        |(x, y, d)| {
            let device = Model::new(d); // the model the design names (`--model` sets it)
            let range = whole_steps(default_range_um(&device), grid_step_um);
            Prepared {
                x: *x,
                y: *y,
                device,
                range,
                shared: None,
            }
        },
        &|| {},
    );
    // Group by lower part: each group's lower walk is solved once, over the widest range
    // of its cells (the ranges are whole grid steps, so each cell's grid is, on each side
    // of 0, the first points of that walk's: a cell whose grid is not takes its own).
    let mut groups: HashMap<[u64; 11], Vec<usize>> = HashMap::new();
    for (i, c) in cells.iter().enumerate() {
        if let Some(key) = c.device.lower_key() {
            groups.entry(key).or_default().push(i);
        }
    }
    let mut firsts: Vec<&Vec<usize>> = groups.values().filter(|v| v.len() > 1).collect();
    firsts.sort_by_key(|v| v[0]);
    for (k, members) in firsts.iter().enumerate() {
        for &i in members.iter() {
            cells[i].shared = Some(k);
        }
    }
    let walks = par_map(
        &firsts,
        |members| {
            let widest = members.iter().fold((0.0f64, 0.0f64), |(lo, hi), &i| {
                (lo.min(cells[i].range.0), hi.max(cells[i].range.1))
            });
            cells[members[0]]
                .device
                .lower_loading(&analysis_grid(widest, grid_step_um))
        },
        &|| {},
    );
    par_map(
        &cells,
        |c| {
            let shared = c.shared.and_then(|k| walks[k].as_ref());
            Cell {
                x: c.x,
                y: c.y,
                outcome: analyse_on_grid_by(&c.device, c.range, grid_step_um, |xs| {
                    c.device.loading_path_sharing(xs, shared)
                }),
            }
        },
        progress,
    )
}

/// `(lo, hi)` widened to whole steps of the search grid at `step_um`: with a step of a
/// power of two (the explorer's 0.25 um), the grids of two such ranges have the same
/// points on each side of 0 as far as the shorter reaches, bit for bit.
fn whole_steps((lo, hi): (f64, f64), step_um: f64) -> (f64, f64) {
    let s = analysis_step(step_um);
    ((lo / s).floor() * s, (hi / s).ceil() * s)
}

/// [`map_design`] at the explorer's grid, without progress.
pub fn map_default(design: &Design, x: &Axis, y: &Axis) -> Result<DesignMap, MapError> {
    map_design(design, x, y, COARSE_GRID_STEP_UM, &|| {})
}

/// The CSV header of [`DesignMap::write_csv`] after the two parameter columns.
pub const CSV_COLUMNS: &str = "status,n_stable,stable_um,unstable_um,down_um,unstable_low_um,up_um,unstable_high_um,\
threshold_center_up_uN,threshold_center_down_uN,up_center_min_uN,up_center_max_uN,up_center_window_uN,\
down_center_min_uN,down_center_max_uN,down_center_window_uN,narrower_return_window_uN,message";

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.6}")).unwrap_or_default()
}

fn csv_text(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

/// One CSV row (the columns of [`CSV_COLUMNS`]) for an analysed device.
pub fn csv_fields(outcome: &Result<Analysis, SolveError>) -> String {
    let status = CellStatus::of(outcome);
    match outcome {
        Err(e) => format!(
            "{},,,,,,,,,,,,,,,,,{}",
            status.as_str(),
            csv_text(&e.to_string())
        ),
        Ok(a) => {
            let join = |v: Vec<f64>| {
                v.iter()
                    .map(|x| format!("{x:.6}"))
                    .collect::<Vec<_>>()
                    .join(";")
            };
            let stable = stable_positions(a);
            let n_stable = stable.len();
            let (stable, unstable) = (join(stable), join(unstable_positions(a)));
            match a.tristable {
                Some(t) => {
                    let ts = t.transitions();
                    let (uc, dc) = (&ts[2], &ts[3]);
                    format!(
                        "{},{n_stable},{stable},{unstable},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{:.6},{},{},{:.6},{:.6},",
                        status.as_str(),
                        t.down_um,
                        t.unstable_low_um,
                        t.up_um,
                        t.unstable_high_um,
                        t.max_center_high.force_un,
                        t.min_low_center.force_un,
                        opt(uc.force_min_un()),
                        opt(uc.force_max_un()),
                        uc.width_un(),
                        opt(dc.force_min_un()),
                        opt(dc.force_max_un()),
                        dc.width_un(),
                        uc.width_un().min(dc.width_un()),
                    )
                }
                None => format!(
                    "{},{n_stable},{stable},{unstable},,,,,,,,,,,,,,{}",
                    status.as_str(),
                    csv_text(a.not_tristable_because.as_deref().unwrap_or(""))
                ),
            }
        }
    }
}

/// How a cell is coloured.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourScale {
    /// Upper edges of the window-width bands, uN, increasing; a tristable cell whose
    /// narrower return window is at most `edges[i]` (and above `edges[i-1]`) gets
    /// `colours[i]`.
    pub edges: Vec<f64>,
    /// One colour per band.
    pub colours: Vec<&'static str>,
}

/// Sequential colours from narrow (dark) to wide (light) windows (viridis).
const BANDS: [&str; 6] = [
    "#440154", "#414487", "#2a788e", "#22a884", "#7ad151", "#fde725",
];
/// A tristable device whose return windows are not both open.
const EMPTY_WINDOW: &str = "#f0b27a";
/// The dot on a cell whose parts snap: white, edged in ink, so that it shows on every
/// cell colour and, in the legend, on the white canvas.
const SNAP_DOT: &str = "#ffffff";

/// Colour of a non-tristable status.
pub fn status_colour(s: CellStatus) -> &'static str {
    match s {
        CellStatus::Tristable | CellStatus::TristableSnaps => EMPTY_WINDOW,
        CellStatus::Bistable => "#9aa1ab",
        CellStatus::Monostable => "#d5d8dc",
        CellStatus::Other => "#5d6470",
        CellStatus::SolverError => palette::RED,
    }
}

impl DesignMap {
    /// The cell at (ix, iy).
    pub fn cell(&self, ix: usize, iy: usize) -> &Cell {
        &self.cells[iy * self.x.n + ix]
    }

    /// Number of cells of each status, in [`CellStatus::ALL`] order.
    pub fn counts(&self) -> Vec<(CellStatus, usize)> {
        CellStatus::ALL
            .iter()
            .map(|&s| (s, self.cells.iter().filter(|c| c.status() == s).count()))
            .collect()
    }

    /// Writes the map as CSV: `ix,iy,<x name>,<y name>,` then [`CSV_COLUMNS`]. Forces are
    /// whole-device, uN, positive upwards.
    pub fn write_csv(&self, w: &mut dyn Write) -> io::Result<()> {
        writeln!(w, "ix,iy,{},{},{CSV_COLUMNS}", self.x.param, self.y.param)?;
        for (i, c) in self.cells.iter().enumerate() {
            let (ix, iy) = (i % self.x.n, i / self.x.n);
            writeln!(
                w,
                "{ix},{iy},{:.9},{:.9},{}",
                c.x,
                c.y,
                csv_fields(&c.outcome)
            )?;
        }
        Ok(())
    }

    /// Bands of the narrower return window over the map's tristable cells.
    pub fn colour_scale(&self) -> ColourScale {
        let widest = self
            .cells
            .iter()
            .filter_map(|c| c.outcome.as_ref().ok().and_then(narrower_return_window_un))
            .fold(0.0f64, f64::max);
        let top = if widest > 0.0 { widest } else { 1.0 };
        let t = ticks(0.0, top, BANDS.len() as f64);
        let mut edges: Vec<f64> = t.values.iter().copied().filter(|&v| v > 0.0).collect();
        if edges.last().is_none_or(|&e| e < top) {
            edges.push(edges.last().copied().unwrap_or(0.0) + t.step);
        }
        edges.truncate(BANDS.len());
        if let Some(last) = edges.last_mut() {
            *last = last.max(top);
        }
        ColourScale {
            colours: BANDS[..edges.len()].to_vec(),
            edges,
        }
    }

    /// The colour of a cell on a scale.
    pub fn colour_of(&self, c: &Cell, scale: &ColourScale) -> &'static str {
        match c.outcome.as_ref().ok().and_then(narrower_return_window_un) {
            Some(w) if w > 0.0 => {
                let i = scale
                    .edges
                    .iter()
                    .position(|&e| w <= e)
                    .unwrap_or(scale.edges.len() - 1);
                scale.colours[i]
            }
            _ => status_colour(c.status()),
        }
    }

    /// The heat map: one coloured cell per grid point, the nominal design marked.
    pub fn figure(&self) -> Figure {
        let scale = self.colour_scale();
        let (w, h) = (self.x.step().abs(), self.y.step().abs());
        let span =
            |a: &Axis, half: f64| (a.from.min(a.to) - half / 2.0, a.from.max(a.to) + half / 2.0);
        let ((x0, x1), (y0, y1)) = (span(&self.x, w), span(&self.y, h));
        let mut panel = Panel::new(self.x.label(), self.y.label())
            .legend(LegendPlace::Above)
            .x_range(x0, x1)
            .y_range(y0, y1);
        panel.x_axis.zero_line = false;
        panel.y_axis.zero_line = false;
        let mut lo = 0.0;
        for (i, (&edge, &colour)) in scale.edges.iter().zip(&scale.colours).enumerate() {
            let pts: Vec<(f64, f64)> = self
                .cells
                .iter()
                .filter(|c| self.colour_of(c, &scale) == colour)
                .map(|c| (c.x, c.y))
                .collect();
            let label = if i == 0 {
                format!("window \u{2264}{} \u{b5}N", short(edge))
            } else {
                format!("{}\u{2013}{}", short(lo), short(edge))
            };
            lo = edge;
            panel = panel.series(Series::cells(label, pts, w, h, colour));
        }
        let mut counts = Vec::new();
        for (s, n) in self.counts() {
            let pts: Vec<(f64, f64)> = self
                .cells
                .iter()
                .filter(|c| {
                    same_colour_group(c.status(), s)
                        && scale
                            .colours
                            .iter()
                            .all(|k| *k != self.colour_of(c, &scale))
                })
                .map(|c| (c.x, c.y))
                .collect();
            if n > 0 {
                counts.push(format!("{} {n}", s.label()));
            }
            if pts.is_empty() || s == CellStatus::TristableSnaps {
                continue;
            }
            let label = match s {
                CellStatus::Tristable | CellStatus::TristableSnaps => "window shut".to_string(),
                CellStatus::SolverError => "failed".to_string(),
                s => s.label().to_string(),
            };
            panel = panel.series(Series::cells(label, pts, w, h, status_colour(s)));
        }
        // Cells whose parts snap: their window colour, and an edged dot on top.
        let snapping: Vec<(f64, f64)> = self
            .cells
            .iter()
            .filter(|c| c.status() == CellStatus::TristableSnaps)
            .map(|c| (c.x, c.y))
            .collect();
        if !snapping.is_empty() {
            panel = panel.series(
                Series::cells(
                    "tristable, part snaps (dot)",
                    snapping,
                    w * 0.3,
                    h * 0.3,
                    SNAP_DOT,
                )
                .outlined(palette::INK),
            );
        }
        let (nx, ny) = (
            self.x.param.get(&self.design),
            self.y.param.get(&self.design),
        );
        let inside = |v: f64, a: &Axis| {
            let (lo, hi) = (a.from.min(a.to), a.from.max(a.to));
            v >= lo - a.step().abs() / 2.0 && v <= hi + a.step().abs() / 2.0
        };
        if inside(nx, &self.x) && inside(ny, &self.y) {
            panel = panel.marker(
                Marker::new(nx, ny, palette::INK)
                    .open()
                    .size(6.0)
                    .label(format!("{} (nominal)", self.design.name), Side::Right),
            );
        }
        Figure::new(format!(
            "Tristability of \"{}\": {} against {}",
            self.design.name, self.y.param, self.x.param
        ))
        .subtitle(format!(
            "Colour: the narrower return window (up \u{2192} center, down \u{2192} center), whole-device force in \u{b5}N; \
             grey: not tristable.\n{} x {} cells: {}.",
            self.x.n,
            self.y.n,
            counts.join(", ")
        ))
        .footer(format!(
            "dttm map, root search grid {} \u{b5}m, every root and extreme refined",
            self.grid_step_um
        ))
        .size(960.0, 620.0)
        .panel(panel)
    }
}

/// Whether a cell of status `c` takes the colour of status `s` (a tristable cell whose
/// part snaps is coloured as a tristable one, and dotted).
fn same_colour_group(c: CellStatus, s: CellStatus) -> bool {
    c == s || (s == CellStatus::Tristable && c == CellStatus::TristableSnaps)
}

/// A short number for a legend.
fn short(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_specs() {
        let a = Axis::parse("upper.theta1o_deg:2:6:5").unwrap();
        assert_eq!(a.values(), vec![2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(a.label(), "upper.theta1o_deg (deg)");
        assert!(Axis::parse("a_um:1:2").is_err());
        assert!(Axis::parse("a_um:1:x:3").is_err());
        assert!(Axis::parse("a_um:1:2:0").is_err());
        assert!(Axis::parse("a_um:2:2:3").is_err());
        assert!(Axis::parse("zz_um:1:2:3").unwrap_err().contains("zz_um"));
        assert_eq!(Axis::parse("ln_um:-2:2:1").unwrap().n, 1);
    }

    /// The map of `tests/data/map-theta1o-a-10x10.csv` (every class: tristable, snapping,
    /// bistable, monostable), as the solver answered it on 2026-12-17 before the map was
    /// made faster: the same classes and messages, every number within the last digit
    /// printed (a converged minimum moves by rounding when Newton starts elsewhere).
    #[test]
    fn a_map_answers_as_it_did() {
        let reference = include_str!("../../tests/data/map-theta1o-a-10x10.csv");
        let x = Axis::parse("upper.theta1o_deg:2:6:10").unwrap();
        let y = Axis::parse("a_um:2:20:10").unwrap();
        let m = map_default(&Design::paper_2009(), &x, &y).unwrap();
        let mut out = Vec::new();
        m.write_csv(&mut out).unwrap();
        let out = String::from_utf8(out).unwrap();
        let (new, old): (Vec<&str>, Vec<&str>) =
            (out.lines().collect(), reference.lines().collect());
        assert_eq!(new.len(), old.len());
        for (n, o) in new.iter().zip(&old) {
            let (nf, of): (Vec<&str>, Vec<&str>) = (n.split(',').collect(), o.split(',').collect());
            assert_eq!(nf.len(), of.len(), "{n}\n{o}");
            for (a, b) in nf.iter().zip(&of) {
                let nums = |s: &str| -> Option<Vec<f64>> {
                    s.split(';').map(|v| v.parse::<f64>().ok()).collect()
                };
                match (nums(a), nums(b)) {
                    (Some(p), Some(q)) if !a.is_empty() => {
                        assert_eq!(p.len(), q.len(), "{a} against {b}");
                        for (p, q) in p.iter().zip(&q) {
                            assert!((p - q).abs() <= 1.5e-6, "{a} against {b} in\n{n}\n{o}");
                        }
                    }
                    _ => assert_eq!(a, b, "in\n{n}\n{o}"),
                }
            }
        }
    }

    #[test]
    fn overlapping_axes_are_refused() {
        let d = Design::paper_2009();
        let x = Axis::parse("a_um:4:6:2").unwrap();
        let y = Axis::parse("upper.a_um:4:6:2").unwrap();
        assert!(map_default(&d, &x, &y).is_err());
    }
}
