//! What a render did: the plan, time per stage and rays by kind. Written as JSON by
//! `--stats`, read by tests and later by the report.

use serde::Serialize;

use super::plan::Plan;

#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct RayCounts {
    pub primary: u64,
    pub ao: u64,
    /// Cone-shell gather rays of the hair's diffuse and specular lobes.
    pub diffuse: u64,
    pub specular: u64,
    /// Cosine-weighted gather rays of skin shading.
    pub skin: u64,
}

impl RayCounts {
    pub fn gather(&self) -> u64 {
        self.diffuse + self.specular + self.skin
    }

    pub fn total(&self) -> u64 {
        self.primary + self.ao + self.gather()
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Stats {
    pub plan: Plan,
    /// (stage, seconds), in the order the stages ran.
    pub timings_secs: Vec<(String, f64)>,
    pub rays: RayCounts,
    pub passes: u32,
    /// What the coverage rasteriser did (primary = coverage).
    pub coverage: Option<super::coverage::CoverageStats>,
    /// The process's peak resident memory so far (Linux; None elsewhere), filled in
    /// when the stats are written.
    pub peak_memory_bytes: Option<u64>,
    /// Per-pixel rRMSE of the image estimated from the spread of its passes
    /// (covered pixels), where the caller tracked it.
    pub estimated_error: Option<f64>,
}

/// Peak resident set size of this process (VmHWM), where the OS tells it.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

impl Stats {
    /// Adds `secs` to a stage (passes that repeat accumulate into one entry).
    pub fn time(&mut self, stage: &str, secs: f64) {
        match self.timings_secs.iter_mut().find(|(s, _)| s == stage) {
            Some((_, t)) => *t += secs,
            None => self.timings_secs.push((stage.to_string(), secs)),
        }
    }

    pub fn secs(&self, stage: &str) -> Option<f64> {
        self.timings_secs
            .iter()
            .find(|(s, _)| s == stage)
            .map(|(_, t)| *t)
    }

    pub fn to_json(&self) -> String {
        let with_memory = Stats {
            peak_memory_bytes: peak_memory_bytes(),
            ..self.clone()
        };
        serde_json::to_string_pretty(&with_memory)
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    pub fn summary(&self) -> String {
        let mut s = String::from("timings:\n");
        for (stage, t) in &self.timings_secs {
            s += &format!("  {stage:<12} {:>9.3} s\n", t);
        }
        let r = &self.rays;
        s += &format!(
            "rays: {} primary, {} ao, {} diffuse, {} specular, {} skin ({} passes)\n",
            r.primary, r.ao, r.diffuse, r.specular, r.skin, self.passes
        );
        if let Some(b) = peak_memory_bytes() {
            s += &format!("peak memory: {:.0} MiB\n", b as f64 / (1 << 20) as f64);
        }
        s
    }
}
