//! Wavefront OBJ meshes (with their MTL material libraries) through `tobj`.
//!
//! `tobj` parses, but its errors carry no line number, and a few malformed inputs make it misbehave (an index far
//! out of range overflows its arithmetic; an `l` polyline comes back as a polygon). So the text is first checked by
//! a light scan of our own, which reports the file and line of the first problem, and only a file that passes goes
//! to `tobj`. The scan also counts triangles, which cross-checks what `tobj` returns.
//!
//! Triangle `i` of the result is the `i`-th triangle in OBJ face order after fan triangulation (face
//! `v0 v1 v2 v3 ...` gives `(v0 v1 v2), (v0 v2 v3), ...`), the numbering Embree's harness uses: `tobj` splits the
//! file into models at `o`, `g` and `usemtl` lines but emits them in file order, and they are concatenated in that
//! order.
//!
//! Faces whose every corner names a normal (`f v//vn`, `f v/vt/vn`) get those as shading normals; faces without
//! (or with only some corners' normals) are shaded flat. `tobj` makes up normal indices for corners that have
//! none, so which faces are smooth is taken from the scan, not from `tobj`.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::{lines, mtl, Geometry, Material, NamedMaterial};
use crate::{Error, Result};

/// An OBJ file loaded as triangles, with the materials its faces use.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjMesh {
    /// The triangles, in the file's own coordinates; `material_of` indexes [`ObjMesh::materials`].
    pub geometry: Geometry,
    /// The MTL materials, in library order, then [`DEFAULT_MATERIAL_NAME`] if any face has no (known) material.
    pub materials: Vec<NamedMaterial>,
    /// Non-fatal findings (a missing MTL, an unknown `usemtl`, dropped faces), one line each, naming the file.
    pub warnings: Vec<String>,
}

/// Name of the material given to faces without a known material.
pub const DEFAULT_MATERIAL_NAME: &str = "default";

/// Loads an OBJ file and the MTL libraries it names (relative to the OBJ's directory).
///
/// Errors name the file and, for malformed content, the line: malformed lines, face indices that are zero or refer
/// to vertices not yet defined, non-finite coordinates, malformed MTL, and a mesh without triangles. A missing OBJ
/// is [`Error::Io`]; a missing MTL is only a warning, and its faces get the default material.
pub fn load_obj(path: &Path) -> Result<ObjMesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = lines::utf8(bytes).map_err(|(line, msg)| Error::at_line(path, line, msg))?;
    let scan = scan(path, &text)?;
    if scan.triangles == 0 {
        return Err(Error::invalid(path, "the mesh has no triangles (no face with three or more vertices)"));
    }
    let mut warnings = scan.warnings(path);
    let text = if scan.rewrite { normalized(&text) } else { text };
    let (models, tobj_materials) = run_tobj(path, &text, &mut warnings)?;
    let mesh = assemble(path, models, &tobj_materials, &scan.smooth, &mut warnings)?;
    if mesh.geometry.len() != scan.triangles {
        let msg = format!("tobj returned {} triangles where the file has {}", mesh.geometry.len(), scan.triangles);
        return Err(Error::invalid(path, msg));
    }
    warn_unknown_usemtl(path, &scan.usemtl, &tobj_materials, &mut warnings);
    Ok(ObjMesh { warnings, ..mesh })
}

/// What the scan found in a file that passed it.
#[derive(Default)]
struct Scan {
    /// Triangles after fan triangulation.
    triangles: usize,
    /// Per triangle, whether its face names a normal at every corner.
    smooth: Vec<bool>,
    /// Faces with one or two vertices: dropped, as Embree's reader drops them.
    short_faces: usize,
    /// `l` lines: ignored.
    polylines: usize,
    /// Each material name used by `usemtl`, with the first line using it, in file order.
    usemtl: Vec<(String, usize)>,
    /// Whether `tobj` must be given [`normalized`] text.
    rewrite: bool,
}

impl Scan {
    fn warnings(&self, path: &Path) -> Vec<String> {
        let mut out = Vec::new();
        if self.short_faces > 0 {
            out.push(format!("{}: {} faces with fewer than 3 vertices ignored", path.display(), self.short_faces));
        }
        if self.polylines > 0 {
            out.push(format!("{}: {} line elements (l) ignored", path.display(), self.polylines));
        }
        out
    }
}

/// Running counts of the elements defined so far, which relative and absolute indices refer to.
#[derive(Default)]
struct Counts {
    v: usize,
    vt: usize,
    vn: usize,
    /// Whether the vertices carry colours (`v x y z r g b`): all must or none, or `tobj` misindexes them.
    coloured: Option<bool>,
}

fn scan(path: &Path, text: &str) -> Result<Scan> {
    let mut scan = Scan::default();
    let mut counts = Counts::default();
    let mut seen_mtl: HashMap<&str, ()> = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let at = |msg: String| Error::at_line(path, i + 1, msg);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let coloured = check_vertex(words).map_err(at)?;
                if *counts.coloured.get_or_insert(coloured) != coloured {
                    return Err(at("vertex colours must be given on every vertex or on none".into()));
                }
                counts.v += 1;
            }
            Some("vt") => {
                numbers(words, 2, "texture coordinate").map_err(at)?;
                counts.vt += 1;
            }
            Some("vn") => {
                numbers(words, 3, "normal").map_err(at)?;
                counts.vn += 1;
            }
            Some("f") => match check_face(words, &counts).map_err(at)? {
                (0, _) => return Err(at("face without vertices".into())),
                (1 | 2, _) => scan.short_faces += 1,
                (n, smooth) => {
                    scan.triangles += n - 2;
                    scan.smooth.extend(std::iter::repeat_n(smooth, n - 2));
                }
            },
            Some("l") => {
                scan.polylines += 1;
                scan.rewrite = true;
            }
            Some(key @ ("usemtl" | "mtllib")) => {
                let rest = &line.trim_start()[key.len()..];
                let name = rest.trim();
                if name.is_empty() {
                    return Err(at(format!("{key} needs a name")));
                }
                scan.rewrite |= !rest.starts_with(' ') || rest[1..].starts_with(char::is_whitespace);
                if key == "usemtl" && seen_mtl.insert(name, ()).is_none() {
                    scan.usemtl.push((name.to_string(), i + 1));
                }
            }
            _ => {}
        }
        scan.rewrite |= line.starts_with(char::is_whitespace) && !line.trim().is_empty();
    }
    Ok(scan)
}

/// Checks a `v` line after the keyword: `x y z`, `x y z w` or `x y z r g b`. Returns whether it has a colour.
fn check_vertex(words: std::str::SplitWhitespace) -> std::result::Result<bool, String> {
    let values: Vec<&str> = words.collect();
    let parsed = values.iter().map(|w| w.parse::<f32>()).collect::<std::result::Result<Vec<f32>, _>>();
    let Ok(v) = parsed else {
        return Err(format!("malformed vertex: expected numbers, found `{}`", values.join(" ")));
    };
    if v.len() != 3 && v.len() != 4 && v.len() != 6 {
        return Err(format!("a vertex takes 3 coordinates (or x y z w, or x y z r g b), found {} numbers", v.len()));
    }
    let w = if v.len() == 4 { v[3] } else { 1.0 };
    if w == 0.0 {
        return Err("vertex weight w is zero".into());
    }
    let p = Vec3::new(v[0], v[1], v[2]) / w;
    if !p.is_finite() || v.iter().any(|x| !x.is_finite()) {
        return Err(format!("vertex coordinate is not a finite number: `{}`", values.join(" ")));
    }
    Ok(v.len() == 6)
}

/// Checks that at least `n` finite numbers follow (`tobj` ignores any beyond `n`).
fn numbers(words: std::str::SplitWhitespace, n: usize, what: &str) -> std::result::Result<(), String> {
    let values: Vec<&str> = words.take(n).collect();
    let ok = values.len() == n && values.iter().all(|w| w.parse::<f32>().is_ok_and(f32::is_finite));
    if ok {
        Ok(())
    } else {
        Err(format!("malformed {what}: expected {n} finite numbers, found `{}`", values.join(" ")))
    }
}

/// Checks an `f` line after the keyword; returns its number of vertices and whether every one names a normal.
fn check_face(words: std::str::SplitWhitespace, counts: &Counts) -> std::result::Result<(usize, bool), String> {
    let mut n = 0;
    let mut normals = 0;
    for word in words {
        let mut parts = word.split('/');
        let v = parts.next().unwrap_or_default();
        if v.is_empty() {
            return Err(format!("malformed face vertex `{word}`: the position index is missing"));
        }
        check_index(v, counts.v, "vertex", word)?;
        for (part, (count, what)) in parts.by_ref().zip([(counts.vt, "texture coordinate"), (counts.vn, "normal")]) {
            if !part.is_empty() {
                check_index(part, count, what, word)?;
                normals += usize::from(what == "normal");
            }
        }
        if parts.next().is_some() {
            return Err(format!("malformed face vertex `{word}`: more than three indices"));
        }
        n += 1;
    }
    Ok((n, n > 0 && normals == n))
}

/// Checks one 1-based (or negative, relative) index against the `defined` elements so far.
fn check_index(text: &str, defined: usize, what: &str, word: &str) -> std::result::Result<(), String> {
    let Ok(index) = text.parse::<isize>() else {
        return Err(format!("malformed face vertex `{word}`: `{text}` is not an integer"));
    };
    if index == 0 {
        return Err(format!("face {what} index 0 in `{word}`: OBJ indices start at 1"));
    }
    // Positive indices count from the first element, negative ones back from the last: either way at most
    // `defined` elements can be reached.
    if index.unsigned_abs() <= defined {
        Ok(())
    } else {
        Err(format!("face {what} index {index} is out of range: {defined} defined before this line"))
    }
}

/// The text as `tobj` reads it the way the scan did: `l` lines removed (`tobj` would read a polyline of three or
/// more points as a polygon; Embree's reader ignores them), leading whitespace removed (`tobj` splits names off at
/// the line's first space), and one space after `usemtl` and `mtllib` (`tobj` would see a tab-separated name as
/// empty).
fn normalized(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let line = line.trim_start();
        let key = line.split_whitespace().next().unwrap_or_default();
        match key {
            "l" => {}
            "usemtl" | "mtllib" => {
                out.push_str(key);
                out.push(' ');
                out.push_str(line[key.len()..].trim());
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

/// Side results of `tobj`'s material-library callback, which can only return a `tobj` error.
#[derive(Default)]
struct MtlOutcome {
    warnings: Vec<String>,
    error: Option<Error>,
}

fn run_tobj(path: &Path, text: &str, warnings: &mut Vec<String>) -> Result<(Vec<tobj::Model>, Vec<tobj::Material>)> {
    let options = tobj::LoadOptions { triangulate: true, ignore_points: true, ignore_lines: true, single_index: false };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let outcome = RefCell::new(MtlOutcome::default());
    let loader = |name: &Path| load_library(&dir.join(name), &mut outcome.borrow_mut());
    let loaded = tobj::load_obj_buf(&mut text.as_bytes(), &options, loader);
    let outcome = outcome.into_inner();
    if let Some(err) = outcome.error {
        return Err(err);
    }
    warnings.extend(outcome.warnings);
    let (models, materials) = loaded.map_err(|e| Error::invalid(path, format!("tobj: {e}")))?;
    // `tobj` reports a library failure here only when no library loaded; ours are already reported above.
    Ok((models, materials.unwrap_or_default()))
}

fn load_library(path: &Path, outcome: &mut MtlOutcome) -> tobj::MTLLoadResult {
    match mtl::read(path) {
        Ok(Some(lib)) => lib,
        Ok(None) => {
            let msg = format!("{}: material library not found; its faces get the default material", path.display());
            outcome.warnings.push(msg);
            Err(tobj::LoadError::OpenFileFailed)
        }
        Err(err) => {
            outcome.error.get_or_insert(err);
            Err(tobj::LoadError::MaterialParseError)
        }
    }
}

/// Concatenates `tobj`'s models in file order; `smooth[i]` says whether triangle `i` keeps its normals.
fn assemble(
    path: &Path,
    models: Vec<tobj::Model>,
    tobj_materials: &[tobj::Material],
    smooth: &[bool],
    warnings: &mut Vec<String>,
) -> Result<ObjMesh> {
    let mut materials: Vec<NamedMaterial> =
        tobj_materials.iter().map(|m| mtl::to_named_material(m, path, warnings)).collect();
    let mut default_id = None;
    let mut geometry = Geometry::default();
    for model in models {
        let mesh = model.mesh;
        let material = match mesh.material_id.filter(|&id| id < materials.len()) {
            Some(id) => id,
            None => *default_id.get_or_insert_with(|| push_default(&mut materials)),
        };
        let base = geometry.positions.len();
        let normal_base = geometry.normals.len();
        geometry.positions.extend(mesh.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])));
        geometry.normals.extend(mesh.normals.chunks_exact(3).map(|n| Vec3::new(n[0], n[1], n[2]).normalize_or_zero()));
        let mut normal_corners = mesh.normal_indices.chunks_exact(3);
        for tri in mesh.indices.chunks_exact(3) {
            let corner = |k: usize| u32::try_from(base + tri[k] as usize);
            let (Ok(a), Ok(b), Ok(c)) = (corner(0), corner(1), corner(2)) else {
                return Err(Error::invalid(path, "more than 2^32 vertices"));
            };
            let normals = normal_corners.next();
            if let Some(n) = normals.filter(|_| smooth.get(geometry.indices.len()) == Some(&true)) {
                let corner = |k: usize| u32::try_from(normal_base + n[k] as usize).unwrap_or(u32::MAX);
                geometry.normal_indices.resize(geometry.indices.len(), Geometry::FLAT);
                geometry.normal_indices.push([corner(0), corner(1), corner(2)]);
            }
            geometry.indices.push([a, b, c]);
            geometry.material_of.push(material as u32);
        }
    }
    Ok(ObjMesh { geometry, materials, warnings: Vec::new() })
}

fn push_default(materials: &mut Vec<NamedMaterial>) -> usize {
    materials.push(NamedMaterial { name: DEFAULT_MATERIAL_NAME.into(), material: Material::default_diffuse() });
    materials.len() - 1
}

fn warn_unknown_usemtl(path: &Path, used: &[(String, usize)], known: &[tobj::Material], warnings: &mut Vec<String>) {
    // With a library missing, its warning already explains every unknown name.
    if warnings.iter().any(|w| w.contains("material library not found")) {
        return;
    }
    for (name, line) in used {
        if !known.iter().any(|m| &m.name == name) {
            let msg = format!(
                "{}:{line}: material `{name}` is not defined; its faces get the default material",
                path.display()
            );
            warnings.push(msg);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan_str(text: &str) -> Result<Scan> {
        scan(Path::new("t.obj"), text)
    }

    #[test]
    fn scan_counts_fan_triangles() {
        let s = scan_str("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\nf 1 2 3 4 5\nf 1 2 3\nf 1 2\n").unwrap();
        assert_eq!((s.triangles, s.short_faces), (4, 1));
    }

    #[test]
    fn scan_rejects_bad_indices_with_line() {
        let bad = ["f 1 2 4", "f 0 1 2", "f -4 1 2", "f 1/9 2 3", "f 1//x 2 3", "f 1/1/1/1 2 3", "f /1 2 3"];
        for face in bad {
            let text = format!("v 0 0 0\nv 1 0 0\nv 1 1 0\n{face}\n");
            let err = scan_str(&text).err().unwrap_or_else(|| panic!("{face} accepted"));
            assert!(err.to_string().starts_with("t.obj:4: "), "{face}: {err}");
        }
        assert!(scan_str("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -1 -2 -3\n").is_ok());
    }

    #[test]
    fn scan_rejects_bad_vertices() {
        for v in ["v 1 2", "v 1 2 x", "v nan 0 0", "v inf 0 0", "v 1 2 3 0", "v 1e39 0 0", "v 1 2 3 4 5"] {
            assert!(scan_str(v).is_err(), "{v} accepted");
        }
    }
}
