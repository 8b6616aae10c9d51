//! What the study's curves say: the time each configuration needs to reach an
//! error, each approximation's bias floor, and the CSV and markdown they are
//! written as.

use std::fmt::Write;

use super::study::Run;

/// The error levels the report times.
pub const TARGETS: [f64; 3] = [0.05, 0.02, 0.01];

/// When a curve reaches a target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reach {
    /// Between two measured points (log-log interpolation), or at one.
    Measured(f64),
    /// Past the last point, by the model the note names.
    Extrapolated(f64),
    /// The bias floor is at or above the target.
    Never,
}

impl Reach {
    pub fn secs(self) -> Option<f64> {
        match self {
            Reach::Measured(s) | Reach::Extrapolated(s) => Some(s),
            Reach::Never => None,
        }
    }

    pub fn cell(self) -> String {
        match self {
            Reach::Measured(s) => format_secs(s),
            Reach::Extrapolated(s) => format!("~{} (extrap.)", format_secs(s)),
            Reach::Never => "never".into(),
        }
    }
}

pub fn format_secs(s: f64) -> String {
    if s < 10.0 {
        format!("{s:.2} s")
    } else if s < 600.0 {
        format!("{s:.0} s")
    } else {
        format!("{:.0} min", s / 60.0)
    }
}

/// First time the curve (time, error) reaches `target`, interpolating log-log
/// between measured points. Past the last point the error is taken to be
/// sqrt(floor² + n²·t_last/t), noise falling as 1/√time above a floor that never
/// moves, with n the last point's noise.
pub fn reach(curve: &[(f64, f64)], target: f64, floor: f64, last_noise: f64) -> Reach {
    let mut prev: Option<(f64, f64)> = None;
    for &(t, e) in curve {
        if e <= target {
            return match prev {
                Some((t0, e0)) if e0 > target && t0 > 0.0 && t > t0 && e > 0.0 => {
                    let f = (target.ln() - e0.ln()) / (e.ln() - e0.ln());
                    Reach::Measured((t0.ln() + f * (t.ln() - t0.ln())).exp())
                }
                _ => Reach::Measured(t),
            };
        }
        prev = Some((t, e));
    }
    let Some(&(t_last, _)) = curve.last() else {
        return Reach::Never;
    };
    let room = target * target - floor * floor;
    if room <= 0.0 || last_noise <= 0.0 || !last_noise.is_finite() {
        return Reach::Never;
    }
    Reach::Extrapolated(t_last * last_noise * last_noise / room)
}

/// What one configuration's run comes to.
pub struct Summary {
    /// √(E² − n² − r²) of the converged image against the reference: the error
    /// left when its noise (n, from the top ladder point scaled to the converged
    /// budget) and the reference's (r) are taken out.
    pub bias_floor: f64,
    pub against_reference: [Reach; 3],
    pub against_own: [Reach; 3],
}

pub fn summarise(run: &Run, reference_noise: f64) -> Summary {
    let top_noise = run
        .points
        .iter()
        .rev()
        .find_map(|p| p.rrmse_own.map(|n| (p.budget, n)));
    let converged_noise = top_noise.map_or(0.0, |(b, n)| {
        n * (b as f64 / run.converged_budget.max(1) as f64).sqrt()
    });
    let floor2 = run.converged_rrmse.powi(2) - converged_noise.powi(2) - reference_noise.powi(2);
    let bias_floor = floor2.max(0.0).sqrt();
    let to_ref: Vec<(f64, f64)> = run.points.iter().map(|p| (p.wall_secs, p.rrmse)).collect();
    let own: Vec<(f64, f64)> = run
        .points
        .iter()
        .filter_map(|p| p.rrmse_own.map(|e| (p.wall_secs, e)))
        .collect();
    // The noise at the last point against the reference: what is left of its error
    // once the floor is taken out.
    let last_ref_noise = run.points.last().map_or(0.0, |p| {
        (p.rrmse.powi(2) - bias_floor.powi(2)).max(0.0).sqrt()
    });
    let last_own = own.last().map_or(0.0, |p| p.1);
    Summary {
        bias_floor,
        against_reference: TARGETS.map(|t| reach(&to_ref, t, bias_floor, last_ref_noise)),
        against_own: TARGETS.map(|t| reach(&own, t, 0.0, last_own)),
    }
}

pub const CSV_HEADER: &str = "configuration,primary,cache,occlusion,sampler,budget,wall_secs,rays,rrmse,relmse,rrmse_own,estimated_rrmse,reference_noise";

pub fn csv(runs: &[Run], reference_noise: f64) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for run in runs {
        let c = &run.configuration;
        for p in &run.points {
            let _ = writeln!(
                out,
                "{},{},{},{:.4},{},{:.6},{:.6},{},{},{:.6}",
                c.slug(),
                c.names().join(","),
                p.budget,
                p.wall_secs,
                p.rays,
                p.rrmse,
                p.relmse,
                opt(p.rrmse_own),
                opt(p.estimated_rrmse),
                reference_noise
            );
        }
    }
    out
}

/// The report's table: one row a configuration.
pub fn table(runs: &[Run], reference_noise: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| configuration | converged at | its rRMSE | bias floor | 5% | 2% | 1% | own 5% | own 2% | own 1% |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for run in runs {
        let s = summarise(run, reference_noise);
        let _ = writeln!(
            out,
            "| {} | {} ({}) | {:.2}% | {:.2}% | {} | {} | {} | {} | {} | {} |",
            run.configuration.label(),
            run.converged_budget,
            format_secs(run.converged_secs),
            100.0 * run.converged_rrmse,
            100.0 * s.bias_floor,
            s.against_reference[0].cell(),
            s.against_reference[1].cell(),
            s.against_reference[2].cell(),
            s.against_own[0].cell(),
            s.against_own[1].cell(),
            s.against_own[2].cell(),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crossing_between_points_interpolates_log_log() {
        // e = 0.1·t^(-1/2): 0.05 is reached at t = 4, exactly on the line.
        let curve = [(1.0, 0.1), (16.0, 0.025)];
        match reach(&curve, 0.05, 0.0, 0.025) {
            Reach::Measured(t) => assert!((t - 4.0).abs() < 1e-9, "{t}"),
            r => panic!("{r:?}"),
        }
        assert_eq!(reach(&curve, 0.2, 0.0, 0.025), Reach::Measured(1.0));
    }

    #[test]
    fn past_the_last_point_noise_falls_as_one_over_root_time() {
        let curve = [(1.0, 0.1), (4.0, 0.05)];
        match reach(&curve, 0.01, 0.0, 0.05) {
            Reach::Extrapolated(t) => assert!((t - 100.0).abs() < 1e-9, "{t}"),
            r => panic!("{r:?}"),
        }
        // A floor at the target is never crossed; one under it takes longer.
        assert_eq!(reach(&curve, 0.01, 0.01, 0.05), Reach::Never);
        match reach(&curve, 0.02, 0.01, 0.05) {
            Reach::Extrapolated(t) => assert!((t - 4.0 * 0.0025 / 0.0003).abs() < 1e-6),
            r => panic!("{r:?}"),
        }
        assert_eq!(reach(&[], 0.05, 0.0, 0.0), Reach::Never);
    }
}
