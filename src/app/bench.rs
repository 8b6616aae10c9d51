//! `furgather bench --viewer`: the viewer's latency without a window, through the
//! same render worker the window drives.

use std::time::Instant;

use super::worker::{Params, Worker};
use super::{ViewerApp, PANE_MODES};
use crate::preset::Preset;

/// The viewer's responsiveness without a window: on one pane in the preset's mode,
/// the time from a β_s change to the first updated image, over
/// `trials` changes (each after the pane has refined for two passes).
pub fn bench_beta_change(preset: Preset, trials: u32) -> Result<String, String> {
    let mut report = bench_opening(&preset)?;
    let mut params = Params::default_for(&preset);
    params.max_passes = 2;
    let worker = Worker::start(preset.clone(), params.clone(), || {});
    let wait = |generation: u64, passes: u32| -> Result<f64, String> {
        let t = Instant::now();
        loop {
            let (g, done, error) = worker.progress();
            if let Some(e) = error {
                return Err(e);
            }
            if g == generation && done.is_some_and(|p| p >= passes) {
                return Ok(t.elapsed().as_secs_f64());
            }
            if t.elapsed().as_secs_f64() > 600.0 {
                return Err("the render worker stopped answering".into());
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    };
    let first = wait(worker.generation(), 2)?;
    let stat = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (1e3 * v[v.len() / 2], 1e3 * v[v.len() - 1])
    };
    let mut first_line = String::new();
    type Change = fn(&mut Params, u32);
    let changes: [(&str, Change); 3] = [
        ("beta_s", |p, k| {
            p.look.blur_specular_rad = (8.0 + 3.0 * (k % 5) as f32).to_radians()
        }),
        ("beta_d", |p, k| {
            p.look.blur_diffuse_rad = (68.0 + 3.0 * (k % 5) as f32).to_radians()
        }),
        // The groom's density: the fur regrows, and visibility and every sum with it.
        ("density", |p, k| {
            let step = 1.0 + 0.02 * (1 + k % 5) as f32;
            match (&mut p.groom.strands, &mut p.groom.density) {
                (_, Some(d)) => *d *= step,
                (Some(n), None) => *n = (*n as f32 * step).round() as u32,
                (None, None) => {}
            }
        }),
    ];
    for (name, change) in changes {
        let (mut preview, mut full) = (Vec::new(), Vec::new());
        for k in 0..trials.max(1) {
            change(&mut params, k);
            let t = Instant::now();
            worker.post(&params);
            wait(worker.generation(), 0)?;
            preview.push(t.elapsed().as_secs_f64());
            wait(worker.generation(), 1)?;
            full.push(t.elapsed().as_secs_f64());
            wait(worker.generation(), 2)?;
        }
        let snapshot = worker.snapshot();
        let pane = snapshot.panes.first().ok_or("no pane rendered")?;
        if first_line.is_empty() {
            first_line = format!(
                "viewer, {}x{} px, occlusion {}: two passes after {first:.3} s (BVHs, primary, two passes)\n",
                pane.width,
                pane.height,
                pane.mode.name(),
            );
        }
        let (p_med, p_max) = stat(preview);
        let (f_med, f_max) = stat(full);
        let inv = pane.invalidation;
        // A regrown groom previews a fresh frame, at a coarser resolution.
        let what = if inv.primary {
            format!(
                "one-ray preview at 1/{} resolution of one strand in {}, enlarged",
                super::worker::FRESH_PREVIEW_FACTOR,
                super::worker::FRESH_PREVIEW_STRAND_STRIDE
            )
        } else {
            "one-ray preview at full resolution".to_string()
        };
        report += &format!(
            "{name} change -> first updated image ({what}): median {p_med:.1} ms, max {p_max:.1} ms\n\
             {name} change -> first full pass: median {f_med:.1} ms, max {f_max:.1} ms, over {} changes \
             (invalidated: specular {}, diffuse {}, primary {})\n",
            trials.max(1),
            inv.specular,
            inv.diffuse,
            inv.primary,
        );
    }
    Ok(first_line + &report)
}

/// Opening the viewer as a user does: the three panes it starts with, from a cold
/// worker (scene, BVHs, primary) to a first image in every pane, and to the first
/// full pass in every pane.
fn bench_opening(preset: &Preset) -> Result<String, String> {
    let mut params = Params::default_for(preset);
    params.modes = PANE_MODES
        .iter()
        .zip(ViewerApp::DEFAULT_COMPARE)
        .filter(|(_, on)| *on)
        .map(|(m, _)| *m)
        .collect();
    params.max_passes = 1;
    let t = Instant::now();
    let worker = Worker::start(preset.clone(), params.clone(), || {});
    let (mut first, mut full) = (None, None);
    while full.is_none() {
        let s = worker.snapshot();
        if let Some(e) = s.error {
            return Err(e);
        }
        let all = s.panes.len() == params.modes.len();
        if all && first.is_none() {
            first = Some(t.elapsed().as_secs_f64());
        }
        if all && s.panes.iter().all(|p| p.passes >= 1) {
            full = Some(t.elapsed().as_secs_f64());
        }
        if t.elapsed().as_secs_f64() > 600.0 {
            return Err("the render worker stopped answering".into());
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    Ok(format!(
        "viewer opened on {} panes ({}): first image in every pane after {:.0} ms, first full pass in every pane after {:.0} ms\n",
        params.modes.len(),
        params.modes.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "),
        1e3 * first.unwrap_or(f64::NAN),
        1e3 * full.unwrap_or(f64::NAN),
    ))
}
