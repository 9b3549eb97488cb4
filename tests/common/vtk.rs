//! Reads back the VTK files dembond writes (its own inline base64 PolyData and the
//! `.pvtp` of a split run's pieces), for tests that compare a split run's frames with
//! one world's: every array's raw little-endian bytes by name. Not a general VTK reader.

// Each file that uses it uses a part of it.
#![allow(dead_code)]

use base64::Engine as _;
use std::collections::BTreeMap;

/// One `.vtp` file's arrays: `points` (3 × f64 per point), each `PointData` and
/// `CellData` array by name (raw bytes and bytes per entry), and the line cells'
/// connectivity (two i64 point indices per line).
#[derive(Debug, Default)]
pub struct Vtp {
    pub points: Vec<[u64; 3]>,
    pub point_data: BTreeMap<String, (Vec<u8>, usize)>,
    pub cell_data: BTreeMap<String, (Vec<u8>, usize)>,
    pub lines: Vec<[usize; 2]>,
}

fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    Some(tag[start..start + tag[start..].find('"')?].to_string())
}

fn decode(body: &str) -> Vec<u8> {
    let raw = base64::engine::general_purpose::STANDARD
        .decode(body.trim())
        .unwrap();
    let n = u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize;
    assert_eq!(raw.len(), 8 + n, "a binary array's byte count");
    raw[8..].to_vec()
}

/// Reads a `.vtp` written by dembond (base64 encoding).
pub fn read_vtp(text: &str) -> Vtp {
    let mut v = Vtp::default();
    let mut section = "";
    let mut rest = text;
    while let Some(at) = rest.find('<') {
        rest = &rest[at..];
        let end = rest.find('>').unwrap();
        let tag = &rest[..=end];
        for s in ["<PointData", "<CellData", "<Points", "<Verts", "<Lines"] {
            if tag.starts_with(s) {
                section = s;
            }
        }
        if tag.starts_with("<DataArray") {
            let close = rest.find("</DataArray>").unwrap();
            let bytes = decode(&rest[end + 1..close]);
            let comps: usize = attr(tag, "NumberOfComponents").map_or(1, |c| c.parse().unwrap());
            let size = match attr(tag, "type").unwrap().as_str() {
                "Float64" | "Int64" => 8,
                "Int32" => 4,
                t => panic!("type {t}"),
            } * comps;
            let name = attr(tag, "Name");
            match section {
                "<Points" => {
                    v.points = bytes
                        .chunks(24)
                        .map(|c| {
                            let f = |k: usize| {
                                u64::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap())
                            };
                            [f(0), f(1), f(2)]
                        })
                        .collect()
                }
                "<PointData" => {
                    v.point_data.insert(name.unwrap(), (bytes, size));
                }
                "<CellData" => {
                    v.cell_data.insert(name.unwrap(), (bytes, size));
                }
                "<Lines" if name.as_deref() == Some("connectivity") => {
                    let idx: Vec<usize> = bytes
                        .chunks(8)
                        .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as usize)
                        .collect();
                    v.lines = idx.chunks(2).map(|c| [c[0], c[1]]).collect();
                }
                _ => {}
            }
            rest = &rest[close..];
        }
        rest = &rest[1..];
    }
    v
}

/// The pieces a `.pvtp` names (`Piece Source`), in order.
pub fn pvtp_sources(text: &str) -> Vec<String> {
    text.match_indices("<Piece ")
        .map(|(at, _)| attr(&text[at..at + text[at..].find('>').unwrap()], "Source").unwrap())
        .collect()
}

/// Entry `k` of an array.
pub fn entry(a: &(Vec<u8>, usize), k: usize) -> &[u8] {
    &a.0[k * a.1..(k + 1) * a.1]
}

/// The whole-world numbers of a piece's points (its `id` point array).
pub fn ids(v: &Vtp) -> Vec<usize> {
    let a = &v.point_data["id"];
    (0..a.0.len() / 4)
        .map(|k| i32::from_le_bytes(entry(a, k).try_into().unwrap()) as usize)
        .collect()
}

/// Checks that the pieces of a split run's frame hold what one world's file `whole`
/// does: a particle file's points and point arrays for every particle once (by `id`);
/// a bond file's lines (by their ends' ids) once each, with their cell arrays and
/// their ends' positions. Returns how many lines and points the pieces hold.
pub fn assert_pieces_are_the_whole(whole: &Vtp, pieces: &[Vtp], what: &str) -> (usize, usize) {
    let mut seen = vec![false; whole.points.len()];
    let mut lines = BTreeMap::new();
    let mut points = 0;
    for p in pieces {
        let ids = ids(p);
        assert_eq!(ids.len(), p.points.len(), "{what}: ids");
        for (k, &g) in ids.iter().enumerate() {
            assert_eq!(
                p.points[k], whole.points[g],
                "{what}: point of particle {g}"
            );
        }
        points += ids.len();
        if whole.lines.is_empty() {
            for (k, &g) in ids.iter().enumerate() {
                assert!(!seen[g], "{what}: particle {g} twice");
                seen[g] = true;
                for (name, a) in &whole.point_data {
                    assert_eq!(
                        entry(&p.point_data[name], k),
                        entry(a, g),
                        "{what}: {name} of {g}"
                    );
                }
            }
        }
        for (c, l) in p.lines.iter().enumerate() {
            let pair = [ids[l[0]], ids[l[1]]];
            let cells: Vec<Vec<u8>> = p.cell_data.values().map(|a| entry(a, c).to_vec()).collect();
            assert!(
                lines.insert(pair, cells).is_none(),
                "{what}: line {pair:?} twice"
            );
        }
    }
    if whole.lines.is_empty() {
        assert!(seen.iter().all(|&s| s), "{what}: every particle drawn");
    } else {
        let want: BTreeMap<[usize; 2], Vec<Vec<u8>>> = whole
            .lines
            .iter()
            .enumerate()
            .map(|(c, l)| {
                (
                    *l,
                    whole
                        .cell_data
                        .values()
                        .map(|a| entry(a, c).to_vec())
                        .collect(),
                )
            })
            .collect();
        assert_eq!(lines.len(), want.len(), "{what}: lines");
        assert!(lines == want, "{what}: the lines or their arrays differ");
    }
    (lines.len(), points)
}
