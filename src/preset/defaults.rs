//! The settings a preset leaves to the defaults where the default is a measured
//! choice, so `info` can say what a render uses that nobody asked for, and why.

use super::Preset;

/// One setting the preset does not set, the value it gets, and the measurement
/// that chose it.
#[derive(Clone, Debug, PartialEq)]
pub struct DefaultInUse {
    /// `section.key`, as a preset would set it.
    pub key: String,
    /// The value in TOML syntax.
    pub value: String,
    pub why: &'static str,
}

/// Section, key, and the measurement behind its default.
const MEASURED: &[(&str, &str, &str)] = &[
    (
        "render",
        "primary",
        "analytic strand coverage: antialiased without sub-pixel noise and no hair BVH; to 5% in about half the time of 4-spp rays (`bench --noise --primary rays|coverage`)",
    ),
    (
        "look",
        "occlusion",
        "the mode closest to true hair at equal time on every shipped preset (`bench --fidelity`)",
    ),
    (
        "render",
        "env_sampling",
        "half the rays drawn from the environment's table (MIS): less noise under every map and sun measured (`bench --noise --ablation`)",
    ),
    (
        "render",
        "sampler",
        "the talk's raised triangle: the lowest rRMSE at equal rays (`bench --samplers`)",
    ),
    (
        "cache",
        "enabled",
        "the reflection cache: the fastest to a given error on every shipped preset (`report`)",
    ),
    (
        "cache",
        "lattice",
        "nested lattices: nodes stay put as strands change length on screen, so nothing pops (`render --flicker`)",
    ),
];

impl Preset {
    /// The measured defaults this preset relies on: each key of `MEASURED` its
    /// text does not set. A preset built in code (no text) sets everything it
    /// means to, so it relies on none.
    pub fn defaults_in_use(&self) -> Vec<DefaultInUse> {
        let Some(source) = &self.source else {
            return Vec::new();
        };
        let Ok(written) = source.parse::<toml::Table>() else {
            return Vec::new();
        };
        let Ok(resolved) = toml::Table::try_from(&self.file) else {
            return Vec::new();
        };
        let get = |t: &toml::Table, section: &str, key: &str| {
            t.get(section)
                .and_then(|s| s.as_table())
                .and_then(|s| s.get(key))
                .cloned()
        };
        MEASURED
            .iter()
            .filter(|(section, key, _)| get(&written, section, key).is_none())
            .filter_map(|&(section, key, why)| {
                let value = get(&resolved, section, key)?;
                Some(DefaultInUse {
                    key: format!("{section}.{key}"),
                    value: value.to_string(),
                    why,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preset_that_sets_nothing_relies_on_every_measured_default() {
        let p =
            Preset::from_toml("name = \"bare\"\n[fur]\nstrands = 10\n", "bare.toml", None).unwrap();
        let used = p.defaults_in_use();
        let keys: Vec<&str> = used.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(keys.len(), MEASURED.len(), "{keys:?}");
        let primary = used.iter().find(|d| d.key == "render.primary");
        assert_eq!(primary.map(|d| d.value.as_str()), Some("\"coverage\""));
        let occlusion = used.iter().find(|d| d.key == "look.occlusion");
        assert_eq!(
            occlusion.map(|d| d.value.as_str()),
            Some("\"density-field\"")
        );
    }

    #[test]
    fn a_key_the_preset_sets_is_not_reported() {
        let text = "name = \"set\"\n[fur]\nstrands = 10\n[render]\nprimary = \"rays\"\n[look]\nocclusion = \"combined\"\n";
        let p = Preset::from_toml(text, "set.toml", None).unwrap();
        let keys: Vec<String> = p.defaults_in_use().into_iter().map(|d| d.key).collect();
        assert!(!keys
            .iter()
            .any(|k| k == "render.primary" || k == "look.occlusion"));
        assert!(keys.iter().any(|k| k == "render.env_sampling"), "{keys:?}");
    }
}
