//! `furgather bench`: figures measured on this machine in one run, side by side, so
//! ratios are meaningful on a shared, noisy machine. Not a test: nothing here asserts.

use std::fmt::Write;
use std::time::Instant;

use crate::accel::SceneAccel;
use crate::preset::Preset;
use crate::render::primary;
use crate::Error;

fn best_of<T>(repeat: u32, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..repeat {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    // repeat >= 1, so `last` holds a value; fall back to a second call otherwise.
    (best, last.unwrap_or_else(f))
}

/// The report of [`run`] as a markdown table: its first line as the caption, and
/// each `  label  value ms  note` line as a row, the note without its parenthesised
/// detail (other lines are kept as they are).
pub fn markdown(report: &str) -> String {
    // A note without its parenthesised groups, spaces collapsed.
    fn brief(note: &str) -> String {
        let mut depth = 0u32;
        let mut out = String::new();
        for c in note.chars() {
            match c {
                '(' => depth += 1,
                ')' => depth = depth.saturating_sub(1),
                _ if depth == 0 => out.push(c),
                _ => {}
            }
        }
        out.split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
            .replace(" ,", ",")
            .replace(" ;", ";")
    }
    let mut lines = report.lines();
    let mut out = String::new();
    if let Some(title) = lines.next() {
        let _ = writeln!(out, "{}\n", title.trim());
    }
    let _ = writeln!(out, "| measurement | time | what |\n|---|---|---|");
    for line in lines {
        let row = line
            .strip_prefix("  ")
            .and_then(|l| l.split_once(" ms"))
            .and_then(|(head, note)| {
                let head = head.trim_end();
                let at = head.rfind(' ')?;
                let (label, value) = head.split_at(at);
                value.trim().parse::<f64>().ok()?;
                Some(format!(
                    "| {} | {} ms | {} |",
                    label.trim(),
                    value.trim(),
                    brief(note).replace('|', "/")
                ))
            });
        match row {
            Some(r) => {
                let _ = writeln!(out, "{r}");
            }
            None if line.trim().is_empty() => {}
            None => {
                let _ = writeln!(out, "| {} | | |", line.trim().replace('|', "/"));
            }
        }
    }
    out
}

pub fn run(preset: &Preset, repeat: u32) -> Result<String, Error> {
    let mut out = String::new();
    let threads = rayon::current_num_threads();
    let skin = preset.skin()?;
    let (grow_secs, fur) = {
        let mut err = None;
        let (secs, fur) = best_of(repeat, || match preset.fur(skin.as_ref()) {
            Ok(f) => f,
            Err(e) => {
                err = Some(e);
                Default::default()
            }
        });
        if let Some(e) = err {
            return Err(e.into());
        }
        (secs, fur)
    };
    let scene = preset.scene()?;
    let settings = preset.render_settings();
    let spp = settings.samples_per_pixel;
    let (w, h) = (scene.camera.width, scene.camera.height);
    let _ = writeln!(
        out,
        "furgather bench: {} ({}x{}, {spp} spp, {threads} threads, best of {repeat})",
        preset.origin, w, h
    );
    let _ = writeln!(
        out,
        "  fur generation   {:>9.3} ms   {} strands x {} segments",
        grow_secs * 1e3,
        fur.strand_count(),
        fur.segment_count() / fur.strand_count().max(1)
    );
    let (hair_secs, _) = best_of(repeat, || SceneAccel::build(&scene.fur, None, true, false));
    let _ = writeln!(
        out,
        "  hair BVH build   {:>9.3} ms   {} segments",
        hair_secs * 1e3,
        scene.fur.segment_count()
    );
    if let Some(mesh) = &scene.skin {
        let (skin_secs, mut skin_accel) = best_of(repeat, || {
            SceneAccel::build(&scene.fur, Some(mesh), false, true)
        });
        let _ = writeln!(
            out,
            "  skin BVH build   {:>9.3} ms   {} triangles",
            skin_secs * 1e3,
            mesh.triangle_count()
        );
        let bounds_secs = skin_accel.build_skin_bounds(mesh).unwrap_or(0.0);
        // What the skin bounds can decide for gather rays: planes always, the inner
        // ball only on a closed skin.
        let ball = match skin_accel.skin_bounds_summary() {
            Some((inner, radius)) if inner > 0.0 => format!(
                "closed: inner ball {:.1}% of its bounding radius",
                100.0 * inner / radius
            ),
            Some(_) => "open or centre outside: no inner ball".to_string(),
            None => "none (no finite vertices)".to_string(),
        };
        let _ = writeln!(
            out,
            "  skin bounds      {:>9.3} ms   {ball}",
            bounds_secs * 1e3
        );
    }
    let accel = SceneAccel::build(&scene.fur, scene.skin.as_ref(), true, true);
    let settings_for_gather = settings.clone();
    let rays = (w as u64) * (h as u64) * spp as u64;
    let (all_secs, frame) = best_of(repeat, || {
        primary::trace(&scene, &accel, spp, settings.seed)
    });
    let hits = frame
        .fragments
        .iter()
        .filter(|f| f.kind != primary::FragmentKind::Background)
        .count();
    let _ = writeln!(
        out,
        "  primary          {:>9.3} ms   {:.2} M rays/s on {threads} threads ({} rays, {:.1}% hit)",
        all_secs * 1e3,
        rays as f64 / all_secs / 1e6,
        rays,
        100.0 * hits as f64 / rays as f64
    );
    // One pool for every 1-thread figure, built only when there is a comparison to make.
    let one_thread = if threads > 1 {
        Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .map_err(|e| Error::Usage(format!("cannot start a 1-thread pool: {e}")))?,
        )
    } else {
        None
    };
    if let Some(pool) = &one_thread {
        let (one_secs, _) = pool.install(|| {
            best_of(repeat, || {
                primary::trace(&scene, &accel, spp, settings.seed)
            })
        });
        let _ = writeln!(
            out,
            "  primary, 1 thr   {:>9.3} ms   {:.2} M rays/s; {threads}-thread speed-up x{:.2}",
            one_secs * 1e3,
            rays as f64 / one_secs / 1e6,
            one_secs / all_secs
        );
    }
    // Coverage: the rasteriser needs only the skin BVH.
    let skin_accel = SceneAccel::build(&scene.fur, scene.skin.as_ref(), false, true);
    for overlap in crate::render::coverage::Overlap::ALL {
        let (cov_secs, (frame, c)) = best_of(repeat, || {
            crate::render::coverage::rasterise(&scene, &skin_accel, overlap)
        });
        let _ = writeln!(
            out,
            "  coverage ({:<5})  {:>9.3} ms   {:.2} M hair fragments/s ({} segments on screen in front of the skin, {} candidate pixels, {} hair fragments, {} skin rays, {} skin triangle tests, {} fragments in all); x{:.1} the speed of {spp}-spp rays",
            overlap.name(),
            cov_secs * 1e3,
            c.hair_fragments as f64 / cov_secs / 1e6,
            c.segments,
            c.candidates,
            c.hair_fragments,
            c.rays,
            c.skin_triangle_tests,
            frame.fragments.len(),
            all_secs / cov_secs
        );
        if overlap == crate::render::coverage::Overlap::Masks {
            // As the viewer re-rasterises while the camera moves: each frame in the
            // last one's fragment memory.
            let mut spare = frame.fragments;
            // The stages of the fastest frame.
            let mut fastest: Option<crate::render::coverage::StageSecs> = None;
            let (warm_secs, _) = best_of(repeat, || {
                let (frame, _, stages) = crate::render::coverage::rasterise_timed(
                    &scene,
                    &skin_accel,
                    overlap,
                    std::mem::take(&mut spare),
                );
                spare = frame.fragments;
                if fastest.is_none_or(|f| stages.total() < f.total()) {
                    fastest = Some(stages);
                }
            });
            let _ = writeln!(
                out,
                "  coverage, reused {:>9.3} ms   re-rasterised into the last frame's fragment memory, as the viewer does when the camera moves",
                warm_secs * 1e3
            );
            if let Some(s) = fastest {
                let _ = writeln!(
                    out,
                    "  coverage stages  {:>9.3} ms   skin {:.1}, projection and segments {:.1}, binning {:.1}, bands {:.1}, fragments {:.1} ms (the fastest reused frame)",
                    s.total() * 1e3,
                    s.skin * 1e3,
                    s.projection * 1e3,
                    s.binning * 1e3,
                    s.bands * 1e3,
                    s.fragments * 1e3
                );
            }
        }
        if let (Some(pool), crate::render::coverage::Overlap::Masks) = (&one_thread, overlap) {
            let (one_secs, _) = pool.install(|| {
                best_of(repeat, || {
                    crate::render::coverage::rasterise(&scene, &skin_accel, overlap)
                })
            });
            let _ = writeln!(
                out,
                "  coverage, 1 thr  {:>9.3} ms   {threads}-thread speed-up x{:.2}",
                one_secs * 1e3,
                one_secs / cov_secs
            );
        }
    }
    // Gather: one progressive pass over the primary fragments per occlusion mode,
    // as the preset sets the rest, over one shared primary pass and cache layout.
    let mut renderer = crate::render::Renderer::new(scene, preset.look(), settings_for_gather);
    renderer.primary();
    // A first pass lays the cache out; each mode's pass below then regathers every
    // shading point once (a mode change resets both lobes).
    let t = Instant::now();
    renderer.run_pass();
    let _ = writeln!(
        out,
        "  first pass       {:>9.3} ms   cache layout, skin bounds and one pass, occlusion {}",
        t.elapsed().as_secs_f64() * 1e3,
        renderer.plan().occlusion
    );
    let pixels = (w as f64) * (h as f64);
    let modes = crate::shading::Occlusion::ALL.map(|o| (o, true));
    // The same combined pass without environment sampling, for its cost per ray.
    let (base_look, base_settings) = (renderer.look.clone(), renderer.settings.clone());
    for (occlusion, env_sampling) in modes
        .into_iter()
        .chain([(crate::shading::Occlusion::Combined, false)])
    {
        let mut look = base_look.clone();
        look.occlusion = occlusion;
        let mut settings = renderer.settings.clone();
        settings.env_sampling = env_sampling;
        renderer.update(look, settings);
        let before = renderer.stats().rays.clone();
        let t = Instant::now();
        renderer.run_pass();
        let gather_secs = t.elapsed().as_secs_f64();
        let after = renderer.stats().rays.clone();
        let g = after.gather() - before.gather();
        let _ = writeln!(
            out,
            "  gather pass      {:>9.3} ms   {:.2} M gather rays/s, occlusion {:<10}{} ({} rays: {} diffuse, {} specular, {} skin)",
            gather_secs * 1e3,
            g as f64 / gather_secs / 1e6,
            occlusion.name(),
            if renderer.plan().env_sampling { ", env MIS" } else { "" },
            g,
            after.diffuse - before.diffuse,
            after.specular - before.specular,
            after.skin - before.skin,
        );
    }
    // The preset's own look and settings on one thread, against the same pass on
    // all (the loop above left environment sampling off).
    if let Some(pool) = &one_thread {
        let mut look = base_look.clone();
        renderer.update(look.clone(), base_settings);
        let mut pass = |renderer: &mut crate::render::Renderer| {
            // Toggling ρ resets both lobes, so each timed pass regathers every point.
            look.density_rho += 1.0;
            renderer.update(look.clone(), renderer.settings.clone());
            look.density_rho -= 1.0;
            renderer.update(look.clone(), renderer.settings.clone());
            let t = Instant::now();
            renderer.run_pass();
            t.elapsed().as_secs_f64()
        };
        let all_secs = pass(&mut renderer);
        let one_secs = pool.install(|| pass(&mut renderer));
        let _ = writeln!(
            out,
            "  gather, 1 thr    {:>9.3} ms   occlusion {}{}: {threads}-thread speed-up x{:.2} ({:.3} ms on {threads})",
            one_secs * 1e3,
            renderer.plan().occlusion,
            if renderer.plan().env_sampling { ", env MIS" } else { "" },
            one_secs / all_secs,
            all_secs * 1e3
        );
    }
    let (resolve_secs, _) = best_of(repeat, || {
        renderer.forget_image();
        renderer.resolve().pixels.len()
    });
    let _ = writeln!(
        out,
        "  resolve          {:>9.3} ms   {:.1} ns per pixel ({} fragments; cache reads or direct sums, skin, background)",
        resolve_secs * 1e3,
        resolve_secs / pixels * 1e9,
        renderer.fragment_count()
    );
    Ok(out)
}

/// rRMSE of each ξ1 sampler at equal ray count (the preset's passes and rays) against
/// a reference of 16× the passes, over the pixels the object covers. Primary
/// visibility is the same in every image; only the gather rays are redrawn.
pub fn samplers(preset: &Preset) -> Result<String, Error> {
    use crate::render::{metrics, Renderer};
    use crate::shading::sampling::{Sampler, TALK_RAISE};
    let scene = preset.scene()?;
    let base = preset.render_settings();
    let mut out = String::new();
    let render = |sampler: Sampler, passes: u32, seed: u64| {
        let mut s = base.clone();
        s.sampler = sampler;
        s.passes = passes;
        s.gather_seed = seed;
        let mut r = Renderer::new(scene.clone(), preset.look(), s);
        let img = r.render().clone();
        (img, r.stats().rays.gather())
    };
    let coverage = Renderer::new(scene.clone(), preset.look(), base.clone()).coverage();
    let mask = |i: usize| coverage.pixels[i].x > 0.999;
    // The reference: the semicircle sampler at 16× the passes (every sampler is
    // unbiased, so any would do; its own noise is reported below).
    let ref_passes = base.passes * 16;
    let (reference, _) = render(Sampler::Semicircle, ref_passes, base.gather_seed ^ 0x5eed);
    let (reference2, _) = render(Sampler::Semicircle, ref_passes, base.gather_seed ^ 0xbeef);
    let _ = writeln!(
        out,
        "samplers at equal rays ({} passes x {} diffuse + {} specular rays per hair hit), rRMSE over covered pixels:",
        base.passes, base.diffuse_rays, base.specular_rays
    );
    let _ = writeln!(
        out,
        "  reference: semicircle, {ref_passes} passes; two independent references differ by {:.4}",
        metrics::relative_rmse(&reference2, &reference, mask)
    );
    for sampler in [
        Sampler::Uniform,
        Sampler::RaisedTriangle { raise: TALK_RAISE },
        Sampler::Semicircle,
    ] {
        let (img, rays) = render(sampler, base.passes, base.gather_seed);
        let _ = writeln!(
            out,
            "  {:<32} rRMSE {:.4}   ({} gather rays)",
            sampler.name(),
            metrics::relative_rmse(&img, &reference, mask),
            rays
        );
    }
    Ok(out)
}

#[cfg(test)]
mod markdown_tests {
    #[test]
    fn report_lines_become_table_rows() {
        let report = "furgather bench: paper (640x480, 4 spp, 2 threads, best of 3)\n  fur generation      12.500 ms   53000 strands x 8 segments\n  coverage (masks)  103.250 ms   1.2 M fragments/s | more\n  gather, none   (not run)\n";
        let md = super::markdown(report);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(
            lines[0],
            "furgather bench: paper (640x480, 4 spp, 2 threads, best of 3)"
        );
        assert!(
            md.contains("| fur generation | 12.500 ms | 53000 strands x 8 segments |"),
            "{md}"
        );
        assert!(
            md.contains("| coverage (masks) | 103.250 ms | 1.2 M fragments/s / more |"),
            "{md}"
        );
        assert!(md.contains("| gather, none   (not run) | | |"), "{md}");
    }
}
