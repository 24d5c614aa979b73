//! Line plots as SVG text, in pure Rust (no system libraries, no dependencies).
//!
//! One [`Plot`] holds [`Series`] of `(x, y)` points; [`Plot::to_svg`] draws them on linear or
//! logarithmic axes with "nice" ticks (steps of 1, 2 or 5 times a power of ten; decades on log
//! axes, with 2 and 5 between them when the range spans less than three decades), a frame, axis
//! labels, a title and a legend. Used by `lamina collect` (l against Ca, phase diagrams,
//! continuation branches) and `lamina bench fmm` (time against error).
//!
//! Rules:
//! * A point with a non-finite coordinate (NaN, inf), or a coordinate <= 0 on a log axis, is not
//!   drawn and breaks the series' polyline there (the parts on either side are separate lines).
//! * Series with the same label share one colour and one legend entry (drawn in the style of the
//!   first of them), so one branch split into solid (stable) and dashed (unstable) pieces reads as
//!   one curve. A series with an empty label has no legend entry; one with a label and no points
//!   has only its legend entry (a key for a line style).
//! * The axis range is the finite points' range, padded by 4% (a single value gets a range around
//!   it); an empty plot draws its frame and "no data".
//! * Text is XML-escaped.

use std::fmt::Write as _;

/// One curve.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed line (e.g. an unstable branch).
    pub dashed: bool,
    /// A circle at every point.
    pub markers: bool,
}

/// A plot: axes, labels and series.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plot {
    pub title: String,
    pub xlabel: String,
    pub ylabel: String,
    pub series: Vec<Series>,
    pub log_x: bool,
    pub log_y: bool,
}

/// Colours, in order of first appearance of a label (matplotlib's "tab10").
const COLORS: &[&str] =
    &["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

/// One axis: the data range in plot coordinates (log10 for a log axis) and its ticks.
#[derive(Clone, Debug)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    /// (position in plot coordinates, label)
    ticks: Vec<(f64, String)>,
}

/// A step of 1, 2 or 5 times a power of ten, near `raw`.
fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let f = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    f * p
}

/// Linear ticks covering `[lo, hi]`: about 4 to 10 multiples of a nice step.
pub fn linear_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![];
    }
    let step = nice_step((hi - lo) / 6.0);
    let k0 = (lo / step - 1e-9).ceil() as i64;
    let k1 = (hi / step + 1e-9).floor() as i64;
    // k * step, rounded so that 0.1 * 3 prints as 0.3 (and 0 is exactly 0)
    (k0..=k1).map(|k| if k == 0 { 0.0 } else { round_sig(k as f64 * step, 12) }).collect()
}

fn round_sig(v: f64, digits: usize) -> f64 {
    format!("{:.*e}", digits.saturating_sub(1), v).parse().unwrap_or(v)
}

/// A tick label: enough decimals to resolve `step`; exponent form for very large or small values.
fn fmt_tick(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        let s = format!("{:e}", round_sig(v, 6));
        return s;
    }
    let dec = (-(step.abs().log10().floor())).max(0.0) as usize;
    format!("{:.*}", dec.min(12), v)
}

impl Axis {
    /// From the finite (and, on a log axis, positive) data values.
    fn new(values: impl Iterator<Item = f64>, log: bool) -> Axis {
        let vals: Vec<f64> = values.filter_map(|v| to_axis(v, log)).collect();
        let (mut lo, mut hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        } else if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            let d = if log {
                0.5
            } else if lo == 0.0 {
                1.0
            } else {
                0.1 * lo.abs()
            };
            lo -= d;
            hi += d;
        } else {
            let pad = 0.04 * (hi - lo);
            lo -= pad;
            hi += pad;
        }
        let mut ax = Axis { lo, hi, log, ticks: vec![] };
        ax.ticks = ax.make_ticks();
        ax
    }

    fn make_ticks(&self) -> Vec<(f64, String)> {
        if !self.log {
            let t = linear_ticks(self.lo, self.hi);
            let step = if t.len() >= 2 { t[1] - t[0] } else { self.hi - self.lo };
            return t.into_iter().map(|v| (v, fmt_tick(v, step))).collect();
        }
        let (d0, d1) = (self.lo.ceil() as i64, self.hi.floor() as i64);
        let span = self.hi - self.lo;
        let label = |e: i64, m: f64| -> String {
            if (-2..=4).contains(&e) {
                let v = m * 10f64.powi(e as i32);
                fmt_tick(v, 10f64.powi(e as i32))
            } else if m == 1.0 {
                format!("1e{e}")
            } else {
                format!("{m}e{e}")
            }
        };
        let mut out = vec![];
        if span < 3.0 {
            let (e0, e1) = (self.lo.floor() as i64, self.hi.ceil() as i64);
            for e in e0..=e1 {
                for m in [1.0f64, 2.0, 5.0] {
                    let p = m.log10() + e as f64;
                    if p >= self.lo - 1e-12 && p <= self.hi + 1e-12 {
                        out.push((p, label(e, m)));
                    }
                }
            }
            if out.len() < 2 {
                // less than a factor 2.5: linear ticks in value space
                let t = linear_ticks(10f64.powf(self.lo), 10f64.powf(self.hi));
                let step = if t.len() >= 2 { t[1] - t[0] } else { 1.0 };
                out = t.into_iter().filter(|v| *v > 0.0).map(|v| (v.log10(), fmt_tick(v, step))).collect();
            }
        } else {
            // every decade, thinned to at most 10 labels
            let n = (d1 - d0 + 1).max(1);
            let every = ((n + 9) / 10).max(1);
            for e in d0..=d1 {
                if (e - d0) % every == 0 {
                    out.push((e as f64, label(e, 1.0)));
                }
            }
        }
        out
    }

    /// Map a plot coordinate to `[0, 1]`.
    fn frac(&self, v: f64) -> f64 {
        (v - self.lo) / (self.hi - self.lo)
    }
}

/// A data value in plot coordinates, or None when it cannot be drawn.
fn to_axis(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        if v > 0.0 {
            Some(v.log10())
        } else {
            None
        }
    } else {
        Some(v)
    }
}

/// The plot area of an SVG: the axes, the document's height, the left and top margins and the
/// area's width and height (pixels).
struct Area {
    ax: Axis,
    ay: Axis,
    h: f64,
    ml: f64,
    mt: f64,
    pw: f64,
    ph: f64,
}

impl Area {
    /// The pixel column of the axis value `v`.
    fn px(&self, v: f64) -> f64 {
        self.ml + self.ax.frac(v) * self.pw
    }
    /// The pixel row of the axis value `v`.
    fn py(&self, v: f64) -> f64 {
        self.mt + (1.0 - self.ay.frac(v)) * self.ph
    }
}

impl Plot {
    /// A plot with a title and axis labels, no series, linear axes.
    pub fn new(title: impl Into<String>, xlabel: impl Into<String>, ylabel: impl Into<String>) -> Plot {
        Plot { title: title.into(), xlabel: xlabel.into(), ylabel: ylabel.into(), ..Default::default() }
    }

    /// The pieces of a series that can be drawn: runs of consecutive drawable points.
    fn pieces(&self, s: &Series) -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = vec![];
        let mut cur = vec![];
        for &(x, y) in &s.points {
            match (to_axis(x, self.log_x), to_axis(y, self.log_y)) {
                (Some(a), Some(b)) => cur.push((a, b)),
                _ => {
                    if !cur.is_empty() {
                        out.push(std::mem::take(&mut cur));
                    }
                }
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }

    /// The plot as an SVG document of `width` x `height` pixels: the frame (title, grid, ticks,
    /// axis labels), the series (clipped to the plot area) and the legend.
    pub fn to_svg(&self, width: u32, height: u32) -> String {
        let (w, h) = (width.max(200) as f64, height.max(150) as f64);
        let xs = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
        let (ml, mr, mt, mb) = (72.0, 16.0, if self.title.is_empty() { 16.0 } else { 34.0 }, 48.0);
        let area = Area {
            ax: Axis::new(xs, self.log_x),
            ay: Axis::new(ys, self.log_y),
            h,
            ml,
            mt,
            pw: w - ml - mr,
            ph: h - mt - mb,
        };
        let mut s = String::new();
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">"
        );
        let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
        self.frame_svg(&area, &mut s);
        // colours by label
        let mut labels: Vec<&str> = vec![];
        let mut color_idx: Vec<usize> = Vec::with_capacity(self.series.len());
        for se in &self.series {
            let i = match labels.iter().position(|l| *l == se.label.as_str()) {
                Some(i) => i,
                None => {
                    labels.push(se.label.as_str());
                    labels.len() - 1
                }
            };
            color_idx.push(i);
        }
        self.series_svg(&area, &color_idx, &mut s);
        self.legend_svg(&area, &labels, &mut s);
        s.push_str("</svg>\n");
        s
    }

    /// The title, the grid with its tick labels, the plot area's border and the axis labels.
    fn frame_svg(&self, a: &Area, s: &mut String) {
        let Area { ml, mt, pw, ph, h, .. } = *a;
        if !self.title.is_empty() {
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">{}</text>",
                ml + pw / 2.0,
                esc(&self.title)
            );
        }
        // grid and ticks
        for (v, label) in &a.ax.ticks {
            let x = a.px(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{x:.1}\" y1=\"{mt:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e0e0e0\"/><text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                mt + ph,
                mt + ph + 16.0,
                esc(label)
            );
        }
        for (v, label) in &a.ay.ticks {
            let y = a.py(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{ml:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#e0e0e0\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                ml + pw,
                ml - 5.0,
                y + 4.0,
                esc(label)
            );
        }
        let _ = writeln!(
            s,
            "<rect x=\"{ml:.1}\" y=\"{mt:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"black\"/>"
        );
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            ml + pw / 2.0,
            h - 10.0,
            esc(&self.xlabel)
        );
        let _ = writeln!(
            s,
            "<text x=\"16\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {:.1})\">{}</text>",
            mt + ph / 2.0,
            mt + ph / 2.0,
            esc(&self.ylabel)
        );
    }

    /// The series, clipped to the plot area, in the colours `color_idx` (or `no data`).
    fn series_svg(&self, a: &Area, color_idx: &[usize], s: &mut String) {
        let Area { ml, mt, pw, ph, .. } = *a;
        let mut any = false;
        let _ = writeln!(
            s,
            "<clipPath id=\"plotarea\"><rect x=\"{ml:.1}\" y=\"{mt:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\"/></clipPath><g clip-path=\"url(#plotarea)\">"
        );
        for (se, &ci) in self.series.iter().zip(color_idx) {
            let c = COLORS[ci % COLORS.len()];
            let dash = if se.dashed { " stroke-dasharray=\"6,4\"" } else { "" };
            for piece in self.pieces(se) {
                any = true;
                if piece.len() >= 2 {
                    let pts: Vec<String> =
                        piece.iter().map(|&(x, y)| format!("{:.2},{:.2}", a.px(x), a.py(y))).collect();
                    let _ = writeln!(
                        s,
                        "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"1.6\"{dash}/>",
                        pts.join(" ")
                    );
                }
                if se.markers || piece.len() == 1 {
                    for &(x, y) in &piece {
                        let _ =
                            writeln!(s, "<circle cx=\"{:.2}\" cy=\"{:.2}\" r=\"3\" fill=\"{c}\"/>", a.px(x), a.py(y));
                    }
                }
            }
        }
        let _ = writeln!(s, "</g>");
        if !any {
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" fill=\"#888\">no data</text>",
                ml + pw / 2.0,
                mt + ph / 2.0
            );
        }
    }

    /// The legend: one entry per non-empty label (colour `k` for `labels[k]`), in the style of
    /// its first series, in the corner of the plot area with the fewest drawn points under it.
    fn legend_svg(&self, a: &Area, labels: &[&str], s: &mut String) {
        let Area { ml, mt, pw, ph, .. } = *a;
        let entries: Vec<(usize, &Series)> = labels
            .iter()
            .enumerate()
            .filter(|(_, l)| !l.is_empty())
            .filter_map(|(i, l)| self.series.iter().find(|se| se.label == *l).map(|se| (i, se)))
            .collect();
        if entries.is_empty() {
            return;
        }
        let longest = entries.iter().map(|(_, se)| se.label.chars().count()).max().unwrap_or(0) as f64;
        let bw = (40.0 + 7.0 * longest).min(pw * 0.6);
        let bh = 8.0 + 18.0 * entries.len() as f64;
        // the corner with the fewest drawn points under the box (top right on a tie)
        let drawn: Vec<(f64, f64)> =
            self.series.iter().flat_map(|se| self.pieces(se)).flatten().map(|(x, y)| (a.px(x), a.py(y))).collect();
        let corners = [
            (ml + pw - bw - 8.0, mt + 8.0),
            (ml + 8.0, mt + 8.0),
            (ml + pw - bw - 8.0, mt + ph - bh - 8.0),
            (ml + 8.0, mt + ph - bh - 8.0),
        ];
        let under = |(bx, by): (f64, f64)| {
            drawn
                .iter()
                .filter(|(x, y)| *x >= bx - 4.0 && *x <= bx + bw + 4.0 && *y >= by - 4.0 && *y <= by + bh + 4.0)
                .count()
        };
        let (bx, by) = corners.iter().copied().min_by_key(|c| under(*c)).unwrap_or(corners[0]);
        let _ = writeln!(
            s,
            "<rect x=\"{bx:.1}\" y=\"{by:.1}\" width=\"{bw:.1}\" height=\"{bh:.1}\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#999\"/>"
        );
        for (k, (ci, se)) in entries.iter().enumerate() {
            let c = COLORS[ci % COLORS.len()];
            let y = by + 16.0 + 18.0 * k as f64;
            let dash = if se.dashed { " stroke-dasharray=\"6,4\"" } else { "" };
            let _ = write!(
                s,
                "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{c}\" stroke-width=\"1.6\"{dash}/>",
                bx + 6.0,
                y - 4.0,
                bx + 30.0,
                y - 4.0
            );
            if se.markers {
                let _ = write!(s, "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{c}\"/>", bx + 18.0, y - 4.0);
            }
            let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{y:.1}\">{}</text>", bx + 36.0, esc(&se.label));
        }
    }

    /// Write [`Plot::to_svg`] at 760 x 520 pixels.
    pub fn write_svg(&self, path: &std::path::Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_svg(760, 520))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(hay: &str, needle: &str) -> usize {
        hay.matches(needle).count()
    }

    #[test]
    fn linear_ticks_are_nice_and_cover_the_range() {
        let t = linear_ticks(0.295, 0.365);
        assert_eq!(t, vec![0.30, 0.31, 0.32, 0.33, 0.34, 0.35, 0.36]);
        let t = linear_ticks(-3.2, 17.0);
        assert_eq!(t, vec![-2.0, 0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0]);
        let t = linear_ticks(0.0, 1e-4);
        assert!(t.len() >= 4 && t.len() <= 11, "{t:?}");
        for w in t.windows(2) {
            assert!((w[1] - w[0] - 2e-5).abs() < 1e-18, "{t:?}");
        }
        assert!(linear_ticks(1.0, 1.0).is_empty());
        assert!(linear_ticks(f64::NAN, 1.0).is_empty());
        assert_eq!(fmt_tick(0.30000000000000004, 0.01), "0.30");
        assert_eq!(fmt_tick(20.0, 5.0), "20");
        assert_eq!(fmt_tick(2e-5, 1e-5), "2e-5");
    }

    #[test]
    fn log_axes_tick_decades_or_1_2_5() {
        let ax = Axis::new([1e-3, 1e5].into_iter(), true);
        let labels: Vec<&str> = ax.ticks.iter().map(|t| t.1.as_str()).collect();
        assert!(labels.contains(&"1e-3") && labels.contains(&"1000") && labels.contains(&"1e5"), "{labels:?}");
        let ax = Axis::new([1.0, 30.0].into_iter(), true);
        let labels: Vec<&str> = ax.ticks.iter().map(|t| t.1.as_str()).collect();
        assert_eq!(labels, vec!["1", "2", "5", "10", "20"]);
        // values <= 0 are ignored on a log axis
        let ax = Axis::new([-1.0, 0.0, 10.0, 100.0].into_iter(), true);
        assert!(ax.lo > 0.9 && ax.lo < 1.0 && ax.hi > 2.0 && ax.hi < 2.1, "{ax:?}");
    }

    #[test]
    fn non_finite_points_break_the_line_and_are_not_drawn() {
        let mut p = Plot::new("t", "x", "y");
        p.series.push(Series {
            label: "a".into(),
            points: vec![
                (0.0, 1.0),
                (1.0, 2.0),
                (2.0, f64::NAN),
                (3.0, 1.0),
                (4.0, f64::INFINITY),
                (5.0, 3.0),
                (6.0, 2.0),
            ],
            dashed: false,
            markers: false,
        });
        let svg = p.to_svg(600, 400);
        // pieces: [0,1], [3] (a lone point: a circle), [5,6]
        assert_eq!(count(&svg, "<polyline"), 2, "{svg}");
        assert_eq!(count(&svg, "<circle"), 1);
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
        // the y range comes from the finite values only (1..3): no tick beyond 3.1
        let ay = Axis::new(p.series[0].points.iter().map(|q| q.1), false);
        assert!(ay.hi < 3.1 && ay.lo > 0.9, "{ay:?}");
    }

    #[test]
    fn legend_dashes_markers_and_escaping() {
        let mut p = Plot::new("l <vs> Ca & more", "Ca", "l");
        p.series.push(Series {
            label: "up".into(),
            points: vec![(0.3, 4.0), (0.31, 4.2)],
            dashed: false,
            markers: true,
        });
        p.series.push(Series {
            label: "down".into(),
            points: vec![(0.3, 14.0), (0.31, 14.2)],
            dashed: true,
            markers: false,
        });
        // same label as the first: same colour, no second legend entry
        p.series.push(Series {
            label: "up".into(),
            points: vec![(0.32, 4.4), (0.33, 4.6)],
            dashed: true,
            markers: false,
        });
        p.series.push(Series {
            label: String::new(),
            points: vec![(0.3, 8.0), (0.33, 8.0)],
            dashed: false,
            markers: false,
        });
        let svg = p.to_svg(760, 520);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("l &lt;vs&gt; Ca &amp; more"), "{svg}");
        assert_eq!(count(&svg, ">up</text>"), 1);
        assert_eq!(count(&svg, ">down</text>"), 1);
        // 3 dashed lines: series 2 and 3, and the legend sample of "down"
        assert_eq!(count(&svg, "stroke-dasharray"), 3, "{svg}");
        // markers: the 2 points of the first "up" + its legend sample
        assert_eq!(count(&svg, "<circle"), 3);
        let c0 = COLORS[0];
        assert_eq!(count(&svg, &format!("stroke=\"{c0}\"")), 3, "both 'up' series and its legend entry share a colour");
    }

    #[test]
    fn the_legend_avoids_the_data() {
        // a rising curve fills the top right and the bottom left corners
        let mut p = Plot::new("", "x", "y");
        p.series.push(Series {
            label: "rising".into(),
            points: (0..=20).map(|i| (i as f64, i as f64)).collect(),
            dashed: false,
            markers: true,
        });
        let svg = p.to_svg(760, 520);
        let rect = svg.lines().find(|l| l.contains("fill-opacity")).unwrap();
        let x: f64 = rect.split("x=\"").nth(1).unwrap().split('"').next().unwrap().parse().unwrap();
        let y: f64 = rect.split("y=\"").nth(1).unwrap().split('"').next().unwrap().parse().unwrap();
        assert!(x < 200.0 && y < 100.0, "top left: {rect}");
    }

    #[test]
    fn degenerate_input_gives_a_valid_plot() {
        let p = Plot::new("", "x", "y");
        let svg = p.to_svg(10, 10);
        assert!(svg.contains("no data") && !svg.contains("NaN"));
        let mut p = Plot::new("one", "x", "y");
        p.series.push(Series { label: "p".into(), points: vec![(2.0, 5.0)], dashed: false, markers: true });
        p.log_x = true;
        let svg = p.to_svg(400, 300);
        assert!(!svg.contains("NaN") && count(&svg, "<circle") == 2, "{svg}");
        let dir = std::env::temp_dir().join(format!("lamina-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.svg");
        p.write_svg(&f).unwrap();
        assert_eq!(std::fs::read_to_string(&f).unwrap(), p.to_svg(760, 520));
        std::fs::remove_dir_all(&dir).ok();
    }
}
