//! The error-against-time figure: log-log axes, one line per configuration,
//! drawn into an `Image` with the contact sheets' bitmap font (no plotting crate).

use glam::Vec3;

use super::sheet;
use crate::render::Image;

pub struct Line {
    pub label: String,
    /// (seconds, error), both > 0 to be drawn.
    pub points: Vec<(f64, f64)>,
    /// Dashed lines for ray-traced primary visibility, solid for coverage.
    pub dashed: bool,
}

const WIDTH: u32 = 1280;
const PLOT_W: u32 = 760;
const MARGIN_L: u32 = 70;
const MARGIN_T: u32 = 40;
const PLOT_H: u32 = 600;
const BACKGROUND: Vec3 = Vec3::splat(0.012);
const GRID: Vec3 = Vec3::splat(0.06);
const INK: Vec3 = Vec3::splat(0.8);

/// A distinct colour per line: hues around the wheel, alternating lightness.
fn colour(i: usize, n: usize) -> Vec3 {
    let h = (i as f32 + 0.5) / n.max(1) as f32 * 6.0;
    let x = 1.0 - ((h % 2.0) - 1.0).abs();
    let rgb = match h as u32 {
        0 => Vec3::new(1.0, x, 0.0),
        1 => Vec3::new(x, 1.0, 0.0),
        2 => Vec3::new(0.0, 1.0, x),
        3 => Vec3::new(0.0, x, 1.0),
        4 => Vec3::new(x, 0.0, 1.0),
        _ => Vec3::new(1.0, 0.0, x),
    };
    let lift = if i.is_multiple_of(2) { 0.15 } else { 0.45 };
    (rgb * (1.0 - lift) + Vec3::splat(lift)).powf(2.2)
}

fn decade_bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v.log10());
        hi = hi.max(v.log10());
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let (lo, hi) = (lo.floor(), hi.ceil());
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

fn plot_pixel(img: &mut Image, x: i64, y: i64, c: Vec3) {
    let inside = x >= MARGIN_L as i64
        && x < (MARGIN_L + PLOT_W) as i64
        && y >= MARGIN_T as i64
        && y < (MARGIN_T + PLOT_H) as i64;
    if inside {
        img.pixels[(y as u32 * img.width + x as u32) as usize] = c;
    }
}

fn segment(img: &mut Image, a: (f64, f64), b: (f64, f64), c: Vec3, dashed: bool) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for s in 0..=steps {
        if dashed && (s / 6) % 2 == 1 {
            continue;
        }
        let f = s as f64 / steps as f64;
        let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            plot_pixel(img, x as i64 + dx, y as i64 + dy, c);
        }
    }
}

pub fn error_vs_time(lines: &[Line], title: &str, targets: &[f64]) -> Image {
    let rows = lines.len() as u32;
    let height = (MARGIN_T + PLOT_H + 60).max(MARGIN_T + 14 * rows + 20);
    let mut img = Image::new(WIDTH, height);
    img.pixels.fill(BACKGROUND);
    let all = || lines.iter().flat_map(|l| l.points.iter());
    let (x0, x1) = decade_bounds(all().map(|p| p.0));
    let (y0, y1) = decade_bounds(all().map(|p| p.1).chain(targets.iter().copied()));
    let to_px = |t: f64, e: f64| {
        (
            MARGIN_L as f64 + (t.log10() - x0) / (x1 - x0) * PLOT_W as f64,
            (MARGIN_T + PLOT_H) as f64 - (e.log10() - y0) / (y1 - y0) * PLOT_H as f64,
        )
    };
    // Decade grid with 2 and 5 between, and a label at each decade.
    for d in x0 as i32..=x1 as i32 {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(d);
            let (x, _) = to_px(t, 1.0);
            if t.log10() > x1 + 1e-9 {
                continue;
            }
            let c = if m == 1.0 { GRID * 2.0 } else { GRID };
            segment(
                &mut img,
                (x, MARGIN_T as f64),
                (x, (MARGIN_T + PLOT_H) as f64),
                c,
                false,
            );
            if m == 1.0 {
                let text = format!("{} s", trim(t));
                sheet::text(
                    &mut img,
                    (x as u32).saturating_sub(10),
                    MARGIN_T + PLOT_H + 8,
                    &text,
                    1,
                    INK,
                );
            }
        }
    }
    for d in y0 as i32..=y1 as i32 {
        for m in [1.0, 2.0, 5.0] {
            let e = m * 10f64.powi(d);
            if e.log10() > y1 + 1e-9 {
                continue;
            }
            let (_, y) = to_px(1.0, e);
            let c = if m == 1.0 { GRID * 2.0 } else { GRID };
            segment(
                &mut img,
                (MARGIN_L as f64, y),
                ((MARGIN_L + PLOT_W) as f64, y),
                c,
                false,
            );
            if m == 1.0 {
                let text = format!("{}%", trim(100.0 * e));
                sheet::text(&mut img, 8, (y as u32).saturating_sub(3), &text, 1, INK);
            }
        }
    }
    for &e in targets {
        let (_, y) = to_px(1.0, e);
        segment(
            &mut img,
            (MARGIN_L as f64, y),
            ((MARGIN_L + PLOT_W) as f64, y),
            INK * 0.5,
            true,
        );
        let text = format!("{}%", trim(100.0 * e));
        sheet::text(
            &mut img,
            MARGIN_L + PLOT_W - 30,
            (y as u32).saturating_sub(10),
            &text,
            1,
            INK,
        );
    }
    for (i, line) in lines.iter().enumerate() {
        let c = colour(i, lines.len());
        let pts: Vec<(f64, f64)> = line
            .points
            .iter()
            .filter(|p| p.0 > 0.0 && p.1 > 0.0 && p.0.is_finite() && p.1.is_finite())
            .map(|p| to_px(p.0, p.1))
            .collect();
        for w in pts.windows(2) {
            segment(&mut img, w[0], w[1], c, line.dashed);
        }
        for p in &pts {
            for dy in -2..=2 {
                for dx in -2..=2 {
                    plot_pixel(&mut img, p.0 as i64 + dx, p.1 as i64 + dy, c);
                }
            }
        }
        // Legend: a swatch and the label, one row per line.
        let y = MARGIN_T + 14 * i as u32;
        let lx = MARGIN_L + PLOT_W + 20;
        for yy in y + 2..y + 8 {
            for xx in lx..lx + 18 {
                if !(line.dashed && (xx - lx) / 6 == 1) {
                    img.pixels[(yy * img.width + xx) as usize] = c;
                }
            }
        }
        sheet::text(&mut img, lx + 24, y, &line.label, 1, INK);
    }
    sheet::text(&mut img, MARGIN_L, 12, title, 2, INK);
    img
}

/// A tick value without trailing zeros (0.1, 1, 10, 100).
fn trim(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_land_in_their_own_colour() {
        let lines = vec![
            Line {
                label: "a".into(),
                points: vec![(0.1, 0.5), (10.0, 0.005)],
                dashed: false,
            },
            Line {
                label: "b".into(),
                points: vec![(0.1, 0.005), (10.0, 0.5)],
                dashed: true,
            },
        ];
        let img = error_vs_time(&lines, "test", &[0.05]);
        let (a, b) = (colour(0, 2), colour(1, 2));
        assert_ne!(a, b);
        let count = |c: Vec3| img.pixels.iter().filter(|p| **p == c).count();
        // Each line crosses most of the plot's width (dashes leave half of b).
        assert!(count(a) > PLOT_W as usize, "{}", count(a));
        assert!(count(b) > PLOT_W as usize / 2, "{}", count(b));
        assert!(img.pixels.iter().all(|p| p.is_finite()));
    }

    #[test]
    fn no_points_still_draws_axes() {
        let img = error_vs_time(&[], "empty", &[]);
        assert!(img.pixels.iter().any(|p| *p != BACKGROUND));
    }
}
