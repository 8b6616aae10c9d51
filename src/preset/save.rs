//! Saving a preset where it was not loaded from.
//!
//! Paths inside a preset are relative to its file's folder, so a file written into
//! another folder must have them rebased: each path is resolved against the folder
//! it was read from and written relative to the new one (absolute where no relative
//! path exists, e.g. across Windows drives). The embedded default's assets have no
//! folder at all; they are written out beside the saved file.
//!
//! The text is written by editing the document the preset was loaded from
//! (toml_edit), so comments, key order and the keys left at their defaults survive a
//! load–edit–save; only the fields whose values changed are rewritten.

use std::path::{Component, Path, PathBuf};

use super::{Preset, PresetError, PresetFile};

/// What `Preset::save_as` wrote: the preset as it now reads from disk, and the
/// embedded assets it wrote beside it.
#[derive(Debug)]
pub struct Saved {
    pub preset: Preset,
    pub assets_written: Vec<PathBuf>,
}

impl Preset {
    /// Writes the preset to `path` atomically (temporary file, then rename), with
    /// its paths rebased onto `path`'s folder, and returns it as loaded from there.
    pub fn save_as(&self, path: &Path) -> Result<Saved, PresetError> {
        let io_error = |file: &Path, e: std::io::Error| PresetError::Io {
            file: file.display().to_string(),
            message: e.to_string(),
        };
        let new_base = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let new_base_abs = real_dir(&new_base).map_err(|e| io_error(&new_base, e))?;
        let mut file = self.file.clone();
        let mut assets_written = Vec::new();
        for rel in path_fields(&mut file) {
            let rebased = match self.embedded(rel) {
                Some(bytes) => {
                    let name = Path::new(rel.as_str())
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_else(|| "asset".into());
                    let (written, wrote) = write_asset(&new_base, &name, bytes)
                        .map_err(|e| io_error(&new_base.join(&name), e))?;
                    if wrote {
                        assets_written.push(new_base.join(&written));
                    }
                    written
                }
                None => rebase(&absolute(&self.resolve(rel)), Some(&new_base_abs)),
            };
            *rel = rebased;
        }
        let text = self.edited_text(&file)?;
        crate::io::write_atomically(path, text.as_bytes()).map_err(|e| io_error(path, e))?;
        Ok(Saved {
            preset: Preset {
                file,
                base_dir: Some(new_base),
                origin: path.display().to_string(),
                source: Some(text),
            },
            assets_written,
        })
    }

    /// The text of `file`: the loaded document with its changed values rewritten,
    /// or a fresh document where the preset was not loaded from text.
    fn edited_text(&self, file: &PresetFile) -> Result<String, PresetError> {
        let fail = |message: String| PresetError::Parse {
            file: self.origin.clone(),
            message,
        };
        let mut new_doc = toml_edit::ser::to_document(file).map_err(|e| fail(e.to_string()))?;
        tidy(new_doc.as_table_mut());
        let Some(source) = &self.source else {
            return Ok(new_doc.to_string());
        };
        let (Ok(mut doc), Ok(old_file)) = (
            source.parse::<toml_edit::DocumentMut>(),
            toml::from_str::<PresetFile>(source),
        ) else {
            return Ok(new_doc.to_string());
        };
        let (Ok(toml::Value::Table(old_v)), Ok(toml::Value::Table(new_v))) = (
            toml::Value::try_from(&old_file),
            toml::Value::try_from(file),
        ) else {
            return Ok(new_doc.to_string());
        };
        merge_table(doc.as_table_mut(), new_doc.as_table(), &old_v, &new_v);
        Ok(doc.to_string())
    }
}

/// Lays out a serialised preset as a person writes one: each section a table, each
/// list of sections an array of tables, and every number in its shortest form
/// (every number of a preset is an f32, which the serialiser widens to f64 digits).
fn tidy(doc: &mut toml_edit::Table) {
    let keys: Vec<String> = doc.iter().map(|(k, _)| k.to_string()).collect();
    for key in keys {
        let Some(item) = doc.get_mut(&key) else {
            continue;
        };
        let taken = std::mem::take(item);
        *item = match taken {
            toml_edit::Item::Value(toml_edit::Value::InlineTable(t)) => {
                let mut t = t.into_table();
                tidy_values(&mut t);
                toml_edit::Item::Table(t)
            }
            toml_edit::Item::Value(toml_edit::Value::Array(a))
                if !a.is_empty() && a.iter().all(|v| v.is_inline_table()) =>
            {
                let mut tables = toml_edit::ArrayOfTables::new();
                for v in a {
                    if let toml_edit::Value::InlineTable(t) = v {
                        let mut t = t.into_table();
                        tidy_values(&mut t);
                        tables.push(t);
                    }
                }
                toml_edit::Item::ArrayOfTables(tables)
            }
            mut other => {
                if let Some(v) = other.as_value_mut() {
                    shorten(v);
                }
                other
            }
        };
    }
}

fn tidy_values(t: &mut toml_edit::Table) {
    for (_, item) in t.iter_mut() {
        if let Some(v) = item.as_value_mut() {
            shorten(v);
        }
    }
}

/// A float written with the fewest digits that read back as the same f32.
fn shorten(v: &mut toml_edit::Value) {
    match v {
        toml_edit::Value::Float(f) => {
            let x = *f.value();
            if let Ok(short) = (x as f32).to_string().parse::<f64>() {
                *v = toml_edit::Value::from(short);
            }
        }
        toml_edit::Value::Array(a) => a.iter_mut().for_each(shorten),
        toml_edit::Value::InlineTable(t) => t.iter_mut().for_each(|(_, v)| shorten(v)),
        _ => {}
    }
}

impl Preset {
    /// How this preset refers to the file at `path`: relative to its folder where
    /// it has one, else absolute.
    pub fn path_for(&self, path: &Path) -> String {
        let base = self.base_dir.as_deref().and_then(|b| real_dir(b).ok());
        rebase(&absolute(path), base.as_deref())
    }

    /// The environment map's path as the preset gives it, and its file name;
    /// None where the environment is not a map file.
    fn map_file_name(&self) -> Option<(&str, String)> {
        let e = &self.file.environment;
        let rel = e
            .map
            .as_deref()
            .filter(|_| e.kind == super::EnvironmentKind::Map)?;
        let name = Path::new(rel)
            .file_name()
            .map_or("environment.exr".into(), |n| {
                n.to_string_lossy().into_owned()
            });
        Some((rel, name))
    }

    /// The environment map's path as a file written into `dir` should name it:
    /// relative to `dir` where it can be, the embedded default's map written
    /// beside it. None where the environment is not a map file.
    pub fn map_path_from(&self, dir: &Path) -> Result<Option<String>, PresetError> {
        let Some((rel, name)) = self.map_file_name() else {
            return Ok(None);
        };
        let io_error = |file: &Path, e: std::io::Error| PresetError::Io {
            file: file.display().to_string(),
            message: e.to_string(),
        };
        if let Some(bytes) = self.embedded(rel) {
            let (name, _) = write_asset(dir, &name, bytes).map_err(|e| io_error(dir, e))?;
            return Ok(Some(name));
        }
        let dir_abs = real_dir(dir).map_err(|e| io_error(dir, e))?;
        Ok(Some(rebase(&self.locate(rel), Some(&dir_abs))))
    }

    /// The environment map's file name and bytes (the embedded default's
    /// included), to carry inside a package. None where it is not a map file.
    pub fn map_file(&self) -> Result<Option<(String, Vec<u8>)>, PresetError> {
        let Some((rel, name)) = self.map_file_name() else {
            return Ok(None);
        };
        if let Some(bytes) = self.embedded(rel) {
            return Ok(Some((name, bytes.to_vec())));
        }
        let path = self.resolve(rel);
        let bytes = std::fs::read(&path).map_err(|e| PresetError::Io {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(Some((name, bytes)))
    }

    /// The file a path of this preset points to, absolute (links resolved where it
    /// exists): two spellings of one file compare equal.
    pub fn locate(&self, rel: &str) -> PathBuf {
        absolute(&self.resolve(rel))
    }
}

/// Every path-valued field of a preset file.
fn path_fields(file: &mut PresetFile) -> Vec<&mut String> {
    let mut out: Vec<&mut String> = Vec::new();
    out.extend(file.skin.mesh.as_mut());
    out.extend(file.fur.hair_file.as_mut());
    out.extend(file.fur.usd.as_mut());
    out.extend(file.environment.map.as_mut());
    out.extend(file.environment.usd.as_mut());
    out.extend(file.camera.usd.as_mut());
    for e in &mut file.emissive {
        out.extend(e.mesh.as_mut());
    }
    out
}

/// Rewrites `dst` so that it reads as `new_v`, where it read as `old_v`: a value
/// that did not change keeps its text (and its comments), a changed value keeps the
/// decoration around it, a key whose field is gone (an option set to none) goes, and
/// a new key takes `new`'s formatting.
fn merge_table(
    dst: &mut toml_edit::Table,
    new: &toml_edit::Table,
    old_v: &toml::Table,
    new_v: &toml::Table,
) {
    let gone: Vec<String> = dst
        .iter()
        .map(|(k, _)| k.to_string())
        .filter(|k| !new_v.contains_key(k))
        .collect();
    for k in gone {
        dst.remove(&k);
    }
    for (key, nv) in new_v {
        let ov = old_v.get(key);
        if ov == Some(nv) {
            continue;
        }
        let Some(new_item) = new.get(key) else {
            continue;
        };
        match (dst.get_mut(key), ov, nv, new_item) {
            (
                Some(toml_edit::Item::Table(t)),
                Some(toml::Value::Table(ot)),
                toml::Value::Table(nt),
                toml_edit::Item::Table(new_t),
            ) => merge_table(t, new_t, ot, nt),
            (
                Some(toml_edit::Item::ArrayOfTables(a)),
                Some(toml::Value::Array(oa)),
                toml::Value::Array(na),
                toml_edit::Item::ArrayOfTables(new_a),
            ) if a.len() == oa.len() && oa.len() == na.len() && na.len() == new_a.len() => {
                for (i, t) in a.iter_mut().enumerate() {
                    if let (
                        Some(toml::Value::Table(ot)),
                        Some(toml::Value::Table(nt)),
                        Some(new_t),
                    ) = (oa.get(i), na.get(i), new_a.get(i))
                    {
                        merge_table(t, new_t, ot, nt);
                    }
                }
            }
            (Some(toml_edit::Item::Value(v)), _, _, toml_edit::Item::Value(new_value)) => {
                let decor = v.decor().clone();
                *v = new_value.clone();
                *v.decor_mut() = decor;
            }
            _ => {
                dst.insert(key, new_item.clone());
            }
        }
    }
}

/// `dir` made absolute with its links resolved, so that relative paths computed
/// from it resolve as the operating system resolves them.
fn real_dir(dir: &Path) -> std::io::Result<PathBuf> {
    std::fs::canonicalize(dir)
}

/// `path` made absolute: links resolved where it exists, `.` and `..` removed
/// lexically where it does not.
fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path)
        .or_else(|_| std::path::absolute(path).map(|p| normalise(&p)))
        .unwrap_or_else(|_| path.to_path_buf())
}

/// The absolute `target` as a path relative to the absolute folder `base_abs`, or
/// absolute where there is no folder or the two share no root.
fn rebase(target: &Path, base_abs: Option<&Path>) -> String {
    base_abs
        .and_then(|base| relative_to(target, base))
        .unwrap_or_else(|| target.to_path_buf())
        .to_string_lossy()
        .replace('\\', "/")
}

/// `.` and `..` removed lexically (for a path that does not exist yet).
fn normalise(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// The relative path from the absolute folder `base` to the absolute path
/// `target`; None where they have different roots (drives, UNC shares).
fn relative_to(target: &Path, base: &Path) -> Option<PathBuf> {
    let t: Vec<Component> = target.components().collect();
    let b: Vec<Component> = base.components().collect();
    let is_root = |c: &&Component| matches!(c, Component::Prefix(_) | Component::RootDir);
    let roots_t = t.iter().take_while(is_root).count();
    let roots_b = b.iter().take_while(is_root).count();
    if roots_t == 0 || roots_t != roots_b || t[..roots_t] != b[..roots_b] {
        return None;
    }
    let common = t.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c);
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    Some(out)
}

/// Writes an embedded asset into `dir` as `name`, or under a numbered name where a
/// different file already has it (nothing on disk is overwritten). Returns the name
/// used and whether a file was written (false when an identical one was there).
fn write_asset(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<(String, bool)> {
    let (stem, ext) = match name.rsplit_once('.') {
        Some((s, e)) => (s.to_string(), format!(".{e}")),
        None => (name.to_string(), String::new()),
    };
    for n in 0..1000 {
        let candidate = if n == 0 {
            name.to_string()
        } else {
            format!("{stem}-{n}{ext}")
        };
        let path = dir.join(&candidate);
        match std::fs::read(&path) {
            Ok(existing) if existing == bytes => return Ok((candidate, false)),
            Ok(_) => continue,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                crate::io::write_atomically(&path, bytes)?;
                return Ok((candidate, true));
            }
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        format!("no free name for {name}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    const COMMENTED: &str = "# my look\nname = \"x\"\n\n[skin]\n# the ball\nshape = \"sphere\"  # round\nradius = 1.0\n\n[fur]\nstrands = 100\nlength = 0.2 # short\n\n[environment]\nkind = \"map\"\nmap = \"../assets/city.exr\"\n";

    #[test]
    fn relative_paths_walk_up_and_down() {
        let r = |t: &str, b: &str| relative_to(Path::new(t), Path::new(b)).unwrap();
        assert_eq!(r("/a/b/c.exr", "/a/d"), PathBuf::from("../b/c.exr"));
        assert_eq!(r("/a/b/c.exr", "/a/b"), PathBuf::from("c.exr"));
        assert_eq!(r("/x.exr", "/a/b"), PathBuf::from("../../x.exr"));
        assert_eq!(normalise(Path::new("/a/./b/../c")), PathBuf::from("/a/c"));
    }

    #[test]
    fn a_load_edit_save_keeps_comments_order_and_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let assets = dir.path().join("assets");
        let looks = dir.path().join("looks");
        let elsewhere = dir.path().join("elsewhere").join("deep");
        for d in [&assets, &looks, &elsewhere] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(assets.join("city.exr"), b"not read here").unwrap();
        let mut p = Preset::from_toml(COMMENTED, "x.toml", Some(looks.clone())).unwrap();
        p.source = Some(COMMENTED.into());
        p.file.fur.length = 0.3;
        p.file.fur.bend = 0.5;
        let saved = p.save_as(&elsewhere.join("y.toml")).unwrap();
        let text = std::fs::read_to_string(elsewhere.join("y.toml")).unwrap();
        for kept in [
            "# my look",
            "# the ball",
            "shape = \"sphere\"  # round",
            "# short",
        ] {
            assert!(text.contains(kept), "{kept:?} lost:\n{text}");
        }
        assert!(text.contains("length = 0.3"), "{text}");
        assert!(text.contains("bend = 0.5"), "{text}");
        // Fields left at their defaults stay unwritten.
        assert!(!text.contains("segments"), "{text}");
        assert!(text.find("[skin]") < text.find("[fur]"));
        assert!(text.contains("map = \"../../assets/city.exr\""), "{text}");
        let back = Preset::load(&elsewhere.join("y.toml")).unwrap();
        assert_eq!(back.file, saved.preset.file);
        assert_eq!(
            std::fs::canonicalize(back.resolve(back.file.environment.map.as_deref().unwrap()))
                .unwrap(),
            std::fs::canonicalize(assets.join("city.exr")).unwrap()
        );
        assert!(saved.assets_written.is_empty());
    }

    #[test]
    fn an_option_set_to_none_leaves_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let text = "[fur]\nstrands = 100 # count\nsegments = 4\n";
        let mut p = Preset::from_toml(text, "x.toml", Some(dir.path().into())).unwrap();
        p.source = Some(text.into());
        p.file.fur.strands = None;
        p.file.fur.density = Some(50.0);
        p.save_as(&dir.path().join("x.toml")).unwrap();
        let out = std::fs::read_to_string(dir.path().join("x.toml")).unwrap();
        assert!(!out.contains("strands"), "{out}");
        assert!(out.contains("density = 50"), "{out}");
        assert!(out.contains("segments = 4"), "{out}");
    }

    #[test]
    fn the_embedded_default_writes_its_map_beside_the_file_without_overwriting() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("city.exr"), b"someone else's file").unwrap();
        let p = Preset::embedded_default().unwrap();
        let saved = p.save_as(&dir.path().join("look.toml")).unwrap();
        assert_eq!(
            std::fs::read(dir.path().join("city.exr")).unwrap(),
            b"someone else's file"
        );
        assert_eq!(
            saved.preset.file.environment.map.as_deref(),
            Some("city-1.exr")
        );
        assert_eq!(saved.assets_written, vec![dir.path().join("city-1.exr")]);
        let text = std::fs::read_to_string(dir.path().join("look.toml")).unwrap();
        assert!(text.starts_with("# The embedded default look"), "{text}");
        let back = Preset::load(&dir.path().join("look.toml")).unwrap();
        back.environment().unwrap();
        // Saving again reuses the identical copy.
        let again = back.save_as(&dir.path().join("look2.toml")).unwrap();
        assert!(again.assets_written.is_empty());
        assert_eq!(
            again.preset.file.environment.map.as_deref(),
            Some("city-1.exr")
        );
    }
}
