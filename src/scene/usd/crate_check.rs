//! Bounds on a crate layer's sizes, checked before the USD reader sees it.
//!
//! openusd 0.6 reserves what a crate file's counts and sizes claim before it
//! reads the data they describe (`vec![0; n]` with `n` from the file), so a
//! damaged or hostile file of a few kilobytes can ask for terabytes; the
//! allocation then fails and the process aborts, which no `catch_unwind`
//! catches. Every count the structural sections carry is checked here against
//! the bytes that could hold it: a block's size against its section, an
//! element count against the bytes after it (compressed data can expand at
//! most 255× under LZ4, and an integer takes at least two bits of its coded
//! form, so a count is at most 1024 × its bytes), and each value rep's array
//! or vector count against the file. A file that passes reserves at most a
//! fixed multiple of its own size at open; anything else is refused with a
//! one-line message.
//!
//! What is not bounded: counts nested inside time samples and list ops past
//! their first list (the reader reaches them only when it reads those values).

use std::io::Cursor;

use openusd::usdc::CrateFile;

const MAGIC: &[u8; 8] = b"PXR-USDC";
const TOC_ENTRY_BYTES: u64 = 32;
/// The largest expansion of a coded, compressed run of integers (module doc).
const MAX_EXPANSION: u64 = 1024;

fn u64_at(bytes: &[u8], at: u64) -> Result<u64, String> {
    let at = usize::try_from(at).map_err(|_| "an offset out of range".to_owned())?;
    bytes
        .get(at..at.saturating_add(8))
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
        .ok_or_else(|| format!("crate layer truncated at byte {at}"))
}

/// Reads the sections' counts and blocks in order, within `[start, end)`.
struct Section<'a> {
    bytes: &'a [u8],
    name: &'a str,
    at: u64,
    end: u64,
}

impl Section<'_> {
    fn u64(&mut self) -> Result<u64, String> {
        if self.at + 8 > self.end {
            return Err(format!("the {} section is truncated", self.name));
        }
        let v = u64_at(self.bytes, self.at)?;
        self.at += 8;
        Ok(v)
    }

    /// A count of items whose coded form follows within the section.
    fn count(&mut self) -> Result<u64, String> {
        let n = self.u64()?;
        let room = self.end - self.at;
        if n > MAX_EXPANSION * room + 64 {
            return Err(format!(
                "the {} section claims {n} entries in {room} bytes",
                self.name
            ));
        }
        Ok(n)
    }

    /// A compressed block: its byte count, then its bytes.
    fn block(&mut self) -> Result<u64, String> {
        let n = self.u64()?;
        if n > self.end - self.at {
            return Err(format!(
                "the {} section's block of {n} bytes runs past its end",
                self.name
            ));
        }
        self.at += n;
        Ok(n)
    }
}

/// Checks `bytes` (a crate layer) as the module doc says.
pub(super) fn check(bytes: &[u8]) -> Result<(), String> {
    let len = bytes.len() as u64;
    if len < 88 || &bytes[..8] != MAGIC {
        return Err("is not a crate layer (no PXR-USDC header)".into());
    }
    let (major, minor) = (bytes[8], bytes[9]);
    if (major, minor) < (0, 4) {
        return Err(format!(
            "is a crate layer of version {major}.{minor}, older than this reader reads (0.4)"
        ));
    }
    let toc = u64_at(bytes, 16)?;
    let sections = u64_at(bytes, toc)?;
    if sections == 0 || sections >= 64 || toc + 8 + sections * TOC_ENTRY_BYTES > len {
        return Err(format!("its table of contents at byte {toc} is damaged"));
    }
    for i in 0..sections {
        let entry = (toc + 8 + i * TOC_ENTRY_BYTES) as usize;
        let raw = &bytes[entry..entry + 16];
        let name_len = raw.iter().position(|&b| b == 0).unwrap_or(16);
        let name = std::str::from_utf8(&raw[..name_len]).unwrap_or("?");
        let start = u64_at(bytes, entry as u64 + 16)?;
        let size = u64_at(bytes, entry as u64 + 24)?;
        let end = start
            .checked_add(size)
            .filter(|&e| e <= len)
            .ok_or_else(|| format!("its {name} section runs past the end of the file"))?;
        let mut s = Section {
            bytes,
            name,
            at: start,
            end,
        };
        match name {
            "TOKENS" => {
                s.count()?;
                let uncompressed = s.u64()?;
                let packed = s.block()?;
                if uncompressed > 255 * packed + 64 {
                    return Err(format!(
                        "its TOKENS section claims {uncompressed} bytes from {packed}"
                    ));
                }
            }
            "STRINGS" => {
                let n = s.u64()?;
                if n.saturating_mul(4) > end - s.at {
                    return Err(format!("its STRINGS section claims {n} strings"));
                }
            }
            "FIELDS" => {
                let n = s.count()?;
                s.block()?;
                let reps = s.block()?;
                if n > 255 * reps / 8 + 64 {
                    return Err(format!("its FIELDS section claims {n} fields"));
                }
            }
            "FIELDSETS" => {
                s.count()?;
                s.block()?;
            }
            "PATHS" => {
                s.count()?;
                s.count()?;
                for _ in 0..3 {
                    s.block()?;
                }
            }
            "SPECS" => {
                s.count()?;
                for _ in 0..3 {
                    s.block()?;
                }
            }
            _ => {}
        }
    }
    check_values(bytes, (major, minor))
}

/// Whether `name` is a USD identifier (a prim's name must be one): a letter
/// or `_`, then letters, digits or `_`; letters beyond ASCII count, as USD's
/// UTF-8 identifiers allow them.
fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c == '_' || c.is_alphabetic())
        && chars.all(|c| c == '_' || c.is_alphanumeric())
}

/// The prim names of a path (`/A/B{set=sel}/C.attr` → A, B, C) are
/// identifiers. openusd 0.6 recurses without end on some paths whose names
/// are not (a `}` inside a name), so they are refused, as Pixar's USD
/// refuses them.
fn check_prim_names(path: &str) -> Result<(), String> {
    let prims = path.split('.').next().unwrap_or_default();
    for part in prims.split('/').filter(|p| !p.is_empty()) {
        let name = part.split('{').next().unwrap_or_default();
        let selections_ok = part[name.len()..]
            .split_inclusive('}')
            .all(|v| v.starts_with('{') && v.ends_with('}') && v.matches('{').count() == 1);
        if !is_identifier(name) || !selections_ok {
            return Err(format!(
                "has a prim named {part:?}, which is not a USD identifier"
            ));
        }
    }
    Ok(())
}

/// A text layer: the names of the prims it defines (`def`, `over`, `class`
/// at a line's start, the name the last quoted string before `(` or `{`)
/// are identifiers (`check_prim_names`).
pub(super) fn check_text(bytes: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(bytes);
    for line in text.lines() {
        let line = line.trim_start();
        if !(line.starts_with("def ") || line.starts_with("over ") || line.starts_with("class ")) {
            continue;
        }
        let head = line.split(['(', '{']).next().unwrap_or_default().trim_end();
        if let Some(quoted) = head.strip_suffix('"') {
            if let Some(open) = quoted.rfind('"') {
                check_prim_names(&quoted[open + 1..])?;
            }
        }
    }
    Ok(())
}

/// Each field's value: an array's element count, or a vector's, against the
/// bytes after it.
fn check_values(bytes: &[u8], version: (u8, u8)) -> Result<(), String> {
    let len = bytes.len() as u64;
    let file = CrateFile::open(Cursor::new(bytes)).map_err(|e| format!("{e:#}"))?;
    for p in &file.paths {
        check_prim_names(p.as_str())?;
    }
    for f in &file.fields {
        let rep = f.value_rep.0;
        let (array, inlined, compressed) =
            (rep >> 63 & 1 == 1, rep >> 62 & 1 == 1, rep >> 61 & 1 == 1);
        let ty = (rep >> 48) & 0xFF;
        let offset = rep & ((1 << 48) - 1);
        if inlined || offset == 0 {
            continue;
        }
        let name = file.tokens.get(f.token_index).map_or("?", String::as_str);
        let at = if array && version < (0, 5) {
            offset + 4
        } else {
            offset
        };
        let count = if array && version < (0, 7) {
            u64::from(u32::from_le_bytes(
                bytes
                    .get(at as usize..at as usize + 4)
                    .and_then(|b| b.try_into().ok())
                    .ok_or_else(|| format!("the value of {name} lies past the end of the file"))?,
            ))
        } else if array || matches!(ty, 31 | 40 | 41 | 45 | 48 | 49 | 50 | 58) {
            u64_at(bytes, at)
                .map_err(|_| format!("the value of {name} lies past the end of the file"))?
        } else if (32..=39).contains(&ty) || ty == 54 || ty == 55 {
            // A list op: a header byte, then its first list's count.
            u64_at(bytes, at + 1).unwrap_or(0)
        } else {
            continue;
        };
        let room = len.saturating_sub(at);
        let limit = if compressed {
            MAX_EXPANSION * room + 64
        } else {
            room
        };
        if count > limit {
            return Err(format!(
                "the value of {name} claims {count} elements in the {room} bytes after it"
            ));
        }
        // A compressed array (of at least 4 elements) is its count, then a
        // block: the block's byte count must fit in the file too.
        if array && compressed && count >= 4 {
            let size_at = if version < (0, 7) { at + 4 } else { at + 8 };
            let packed = u64_at(bytes, size_at)
                .map_err(|_| format!("the value of {name} lies past the end of the file"))?;
            if packed > len.saturating_sub(size_at + 8) {
                return Err(format!(
                    "the value of {name} claims a block of {packed} bytes past the end of the file"
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fuzzer's first USD finding: a crate layer whose FIELDS block claims
    /// 10 TB; the reader aborted reserving it.
    #[test]
    fn a_block_larger_than_its_file_is_refused() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let bytes =
            std::fs::read(root.join("fuzz/corpus/usd/found-huge-fields-block.usdc")).unwrap();
        let e = check(&bytes).unwrap_err();
        assert!(e.contains("FIELDS"), "{e}");
    }

    #[test]
    fn prim_names_are_identifiers_in_any_script() {
        assert!(check_prim_names("/Shot/Fur_2/Strands.primvars:displayColor").is_ok());
        assert!(check_prim_names("/Groom{density=dense}/Hair").is_ok());
        assert!(check_prim_names("/Fell/Ärmel/毛").is_ok());
        assert!(check_prim_names("/Groom/Cat}ullRom").is_err());
        assert!(check_prim_names("/Groom/2Hair").is_err());
    }

    /// Layers the project and Pixar's library write pass.
    #[test]
    fn written_layers_pass() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        for f in [
            "tests/usd_fixtures/linear.usdc",
            "fuzz/corpus/usd/tiny.usdc",
        ] {
            check(&std::fs::read(root.join(f)).unwrap()).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
    }
}
