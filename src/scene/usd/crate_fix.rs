//! A crate layer as Pixar's USD reads it: openusd 0.6 writes every token list
//! as `token[]` (a `VtArray<TfToken>`), but the children and ordering fields of
//! a spec (`primChildren`, `properties`, …) are `TfTokenVector`s in Sdf's
//! schema, and Pixar's reader rejects a layer whose `primChildren` is anything
//! else ("Invalid children found in primChildren field").
//!
//! The two encodings share their payload (a 64-bit count, then 32-bit token
//! indices) and differ only in the value rep's type code and array bit, so the
//! fix rewrites the reps of those fields in the FIELDS section and nothing
//! else. That section is self-contained (the reps point at the value heap,
//! which lies before every section and does not move), so the file is the
//! bytes before it, the new section, the sections after it shifted by the
//! change in length, and a table of contents that says so. openusd 0.8 writes
//! these fields correctly, but it needs a newer Rust than the project's.

use std::io::Cursor;

use openusd::usdc::CrateFile;

/// Crate type code of `TfToken` (arrays of it have the array bit set).
const TYPE_TOKEN: u64 = 11;
/// Crate type code of `TfTokenVector`.
const TYPE_TOKEN_VECTOR: u64 = 41;
const TYPE_SHIFT: u32 = 48;
const TYPE_MASK: u64 = 0xFF << TYPE_SHIFT;
const ARRAY_BIT: u64 = 1 << 63;
const INLINED_BIT: u64 = 1 << 62;

/// Fields Sdf's schema types as `TfTokenVector` (`properties` is how a crate
/// file spells `propertyChildren`).
const VECTOR_FIELDS: [&str; 6] = [
    "primChildren",
    "properties",
    "variantChildren",
    "variantSetChildren",
    "primOrder",
    "propertyOrder",
];

/// Bootstrap header: magic (8), version (8), then the table of contents' offset.
const TOC_OFFSET_AT: usize = 16;
/// One table-of-contents entry: a 16-byte name, its start and its size.
const TOC_ENTRY_BYTES: usize = 32;

fn read_u64(bytes: &[u8], at: usize) -> Result<u64, String> {
    bytes
        .get(at..at + 8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
        .ok_or_else(|| format!("crate layer truncated at byte {at}"))
}

fn to_usize(v: u64) -> Result<usize, String> {
    usize::try_from(v).map_err(|_| format!("crate offset {v} out of range"))
}

/// The rep a field of this name should carry.
fn vector_rep(name: &str, rep: u64) -> u64 {
    let is_token_array = (rep & TYPE_MASK) >> TYPE_SHIFT == TYPE_TOKEN
        && rep & ARRAY_BIT != 0
        && rep & INLINED_BIT == 0;
    if VECTOR_FIELDS.contains(&name) && is_token_array {
        (rep & !(TYPE_MASK | ARRAY_BIT)) | (TYPE_TOKEN_VECTOR << TYPE_SHIFT)
    } else {
        rep
    }
}

/// `bytes` (a crate layer from openusd) with its vector fields typed as Sdf
/// types them.
pub(super) fn type_vector_fields(bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    let file = CrateFile::open(Cursor::new(bytes.as_slice())).map_err(|e| format!("{e:#}"))?;
    let reps: Vec<u64> = file
        .fields
        .iter()
        .map(|f| {
            let name = file.tokens.get(f.token_index).map_or("", String::as_str);
            vector_rep(name, f.value_rep.0)
        })
        .collect();
    if reps
        .iter()
        .zip(&file.fields)
        .all(|(r, f)| *r == f.value_rep.0)
    {
        return Ok(bytes);
    }
    let fields = file
        .find_section("FIELDS")
        .ok_or("crate layer has no FIELDS section")?;
    let (start, size) = (to_usize(fields.start)?, to_usize(fields.size)?);

    // FIELDS: the field count, the compressed token indices (a byte count and
    // the bytes, kept as they are), then the compressed reps likewise.
    let count = read_u64(&bytes, start)?;
    if count != reps.len() as u64 {
        return Err(format!(
            "FIELDS section holds {count} fields, the reader {}",
            reps.len()
        ));
    }
    let token_bytes = to_usize(read_u64(&bytes, start + 8)?)?;
    let reps_at = start + 16 + token_bytes;
    let old_reps_bytes = to_usize(read_u64(&bytes, reps_at)?)?;
    if reps_at + 8 + old_reps_bytes != start + size {
        return Err("FIELDS section is not laid out as expected".to_owned());
    }
    let raw: Vec<u8> = reps.iter().flat_map(|r| r.to_le_bytes()).collect();
    // TfFastCompression's framing for one chunk: a zero chunk count, then an
    // LZ4 block.
    let mut packed = vec![0_u8];
    packed.extend_from_slice(&lz4_flex::block::compress(&raw));

    let toc = to_usize(read_u64(&bytes, TOC_OFFSET_AT)?)?;
    if toc < start + size || toc > bytes.len() {
        return Err("crate table of contents precedes its FIELDS section".to_owned());
    }
    let mut out = Vec::with_capacity(bytes.len() + packed.len());
    out.extend_from_slice(&bytes[..reps_at]);
    out.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    out.extend_from_slice(&packed);
    out.extend_from_slice(&bytes[start + size..toc]);
    let new_toc = out.len();
    // Every section after FIELDS moves by the change in its length.
    let delta = new_toc as i128 - toc as i128;
    let shift = |at: u64| -> u64 {
        if at > fields.start {
            (at as i128 + delta) as u64
        } else {
            at
        }
    };

    let sections = to_usize(read_u64(&bytes, toc)?)?;
    out.extend_from_slice(&bytes[toc..toc + 8]);
    for i in 0..sections {
        let entry = toc + 8 + i * TOC_ENTRY_BYTES;
        let name = bytes
            .get(entry..entry + 16)
            .ok_or("crate table of contents truncated")?;
        let at = read_u64(&bytes, entry + 16)?;
        let len = read_u64(&bytes, entry + 24)?;
        let len = if at == fields.start {
            (reps_at - start + 8 + packed.len()) as u64
        } else {
            len
        };
        out.extend_from_slice(name);
        out.extend_from_slice(&shift(at).to_le_bytes());
        out.extend_from_slice(&len.to_le_bytes());
    }
    out.extend_from_slice(&bytes[toc + 8 + sections * TOC_ENTRY_BYTES..]);
    out[TOC_OFFSET_AT..TOC_OFFSET_AT + 8].copy_from_slice(&(new_toc as u64).to_le_bytes());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::mesh::TriMesh;
    use crate::scene::usd::{encode_fur, UsdFormat};

    fn crate_layer() -> Vec<u8> {
        let skin = TriMesh::sphere(glam::Vec3::ZERO, 1.0, 8);
        let fur = crate::scene::fur::Fur::grow(&skin, &crate::scene::fur::tests::params(50));
        encode_fur(&fur, UsdFormat::Crate, 1.0).unwrap()
    }

    /// The children fields carry Sdf's vector type, every other token list
    /// stays an array, and the layer's structure reads back whole.
    #[test]
    fn children_are_token_vectors_and_nothing_else_moves() {
        let bytes = crate_layer();
        let file = CrateFile::open(Cursor::new(bytes.as_slice())).unwrap();
        let mut vectors = 0;
        for f in &file.fields {
            let name = file.tokens[f.token_index].as_str();
            let ty = (f.value_rep.0 & TYPE_MASK) >> TYPE_SHIFT;
            if VECTOR_FIELDS.contains(&name) {
                assert_eq!(ty, TYPE_TOKEN_VECTOR, "{name}");
                assert_eq!(f.value_rep.0 & ARRAY_BIT, 0, "{name}");
                vectors += 1;
            } else {
                assert_ne!(ty, TYPE_TOKEN_VECTOR, "{name}");
            }
        }
        // primChildren on the root and on /Fur, properties on /Fur/Strands.
        assert_eq!(vectors, 3);
        let paths: Vec<String> = file.paths.iter().map(|p| p.to_string()).collect();
        assert!(
            paths.iter().any(|p| p == "/Fur/Strands.points"),
            "{paths:?}"
        );
        // Fixing an already fixed layer changes nothing.
        assert_eq!(type_vector_fields(bytes.clone()).unwrap(), bytes);
    }

    #[test]
    fn a_damaged_layer_is_an_error_not_a_panic() {
        let bytes = crate_layer();
        for cut in [0, 20, bytes.len() / 2, bytes.len() - 9] {
            assert!(
                type_vector_fields(bytes[..cut].to_vec()).is_err(),
                "cut at {cut}"
            );
        }
    }
}
