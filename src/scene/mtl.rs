//! MTL material libraries: a line-numbered check of our own, `tobj` to parse, and the mapping to [`Material`].
//!
//! The check runs first because `tobj` reports no line and panics on a colour with fewer than three numbers.

use std::path::Path;

use glam::Vec3;

use super::{lines, Dielectric, Glossy, Material, NamedMaterial, Phong};
use crate::{Error, Result};

/// Diffuse albedo of an MTL material without `Kd` (the grey of [`Material::default_diffuse`]).
const DEFAULT_KD: f32 = 0.7;
/// Phong exponent of an MTL material without `Ns`.
const DEFAULT_NS: f32 = 1.0;
/// Index of refraction of a dielectric MTL material without `Ni`.
const DEFAULT_IOR: f32 = 1.5;

/// Reads and checks a material library. `Ok(None)` when the file does not exist, which the caller only warns about.
pub(crate) fn read(path: &Path) -> Result<Option<tobj::MTLLoadResult>> {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    let text = lines::utf8(bytes).map_err(|(line, msg)| Error::at_line(path, line, msg))?;
    for (i, line) in text.lines().enumerate() {
        check_line(line).map_err(|msg| Error::at_line(path, i + 1, msg))?;
    }
    let lib = tobj::load_mtl_buf(&mut text.as_bytes());
    if let Err(e) = &lib {
        return Err(Error::invalid(path, format!("tobj: {e}")));
    }
    Ok(Some(lib))
}

/// Checks one MTL line; statements we do not use pass unchecked (as `tobj` keeps them as unknown parameters).
fn check_line(line: &str) -> std::result::Result<(), String> {
    let mut words = line.split_whitespace();
    let Some(key) = words.next() else { return Ok(()) };
    let args: Vec<&str> = words.collect();
    match key {
        "newmtl" if args.is_empty() => Err("newmtl needs a material name".into()),
        "Ka" | "Kd" | "Ks" | "Ke" | "Tf" => colour(key, &args),
        "Ns" => number(key, &args, "in [0, 1e6]", |x| (0.0..=super::MAX_PHONG_EXPONENT).contains(&x)),
        "Ni" => number(key, &args, "greater than 0", |x| x >= f32::MIN_POSITIVE),
        "d" | "Tr" => number(key, &args, "in [0, 1]", |x| (0.0..=1.0).contains(&x)),
        "illum" => match args.as_slice() {
            [n] if n.parse::<u8>().is_ok_and(|n| n <= 10) => Ok(()),
            _ => Err(format!("illum takes one integer 0..=10, found `{}`", args.join(" "))),
        },
        k if (k.starts_with("map_") || k == "bump") && args.is_empty() => Err(format!("{k} needs a file name")),
        _ => Ok(()),
    }
}

fn parse(args: &[&str]) -> Option<Vec<f32>> {
    args.iter().map(|a| a.parse::<f32>().ok().filter(|x| x.is_finite())).collect()
}

fn colour(key: &str, args: &[&str]) -> std::result::Result<(), String> {
    match parse(args) {
        Some(v) if v.len() == 3 && v.iter().all(|&x| x >= 0.0) => Ok(()),
        _ => Err(format!("{key} takes three non-negative numbers r g b, found `{}`", args.join(" "))),
    }
}

/// One finite number for which `ok` holds, described as `range` in the error.
fn number(key: &str, args: &[&str], range: &str, ok: impl Fn(f32) -> bool) -> std::result::Result<(), String> {
    match parse(args).as_deref() {
        Some(&[x]) if ok(x) => Ok(()),
        _ => Err(format!("{key} takes one finite number {range}, found `{}`", args.join(" "))),
    }
}

/// Maps a checked MTL material (see `docs/scene-format.md`). `obj` names the mesh in warnings.
pub(crate) fn to_named_material(m: &tobj::Material, obj: &Path, warnings: &mut Vec<String>) -> NamedMaterial {
    let illum = m.illumination_model.unwrap_or(2);
    let rgb = |c: Option<[f32; 3]>, default: f32| c.map_or(Vec3::splat(default), Vec3::from_array);
    let tf = m.unknown_param.get("Tf").and_then(|s| triple(s));
    let opacity = m.dissolve.or_else(|| tr(m).map(|t| 1.0 - t)).unwrap_or(1.0);
    let material = if matches!(illum, 4 | 6 | 7) {
        Material::Dielectric(Dielectric {
            ior: m.optical_density.unwrap_or(DEFAULT_IOR),
            tint: tf.map_or(Vec3::ONE, Vec3::from_array),
            roughness: 0.0,
        })
    } else {
        if opacity < 1.0 {
            warnings.push(format!(
                "{}: material `{}` has d = {opacity} with illum {illum}: transparency needs illum 4, 6 or 7, so it \
                 is rendered opaque",
                obj.display(),
                m.name
            ));
        }
        let ks = if illum <= 1 { Vec3::ZERO } else { rgb(m.specular, 0.0) };
        Material::Phong(Phong {
            kd: rgb(m.diffuse, DEFAULT_KD),
            ks,
            ns: m.shininess.unwrap_or(DEFAULT_NS),
            kr: if matches!(illum, 3 | 5) { ks } else { Vec3::ZERO },
            emission: rgb(m.emissive, 0.0),
        })
    };
    NamedMaterial { name: m.name.clone(), material }
}

/// How an OBJ's reflective MTL materials (`illum 3` and `5`) reflect: the `[[mesh]]` key `reflection`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MtlReflection {
    /// Whitted's: a Phong highlight plus a perfect-mirror ray weighted `Ks`.
    #[default]
    Mirror,
    /// A [`Glossy`] lobe of exponent `Ns` and albedo `Ks`, traced with glossy rays.
    Glossy,
}

/// Turns the materials [`to_named_material`] made from `illum 3` or `5` (the only ones with a mirror term) into
/// [`Material::Glossy`] with the same `Kd`, `Ks`, `Ns` and `Ke`.
pub(crate) fn make_glossy(materials: &mut [NamedMaterial]) {
    for m in materials {
        if let Material::Phong(p) = &m.material {
            if p.kr != Vec3::ZERO {
                m.material = Material::Glossy(Glossy { kd: p.kd, ks: p.ks, ns: p.ns, emission: p.emission });
            }
        }
    }
}

fn tr(m: &tobj::Material) -> Option<f32> {
    m.unknown_param.get("Tr").and_then(|s| s.trim().parse().ok())
}

fn triple(s: &str) -> Option<[f32; 3]> {
    let v = parse(&s.split_whitespace().collect::<Vec<_>>())?;
    v.try_into().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_what_tobj_would_panic_on() {
        assert!(check_line("Kd 0.5").is_err());
        assert!(check_line("Kd 0.5 0.5").is_err());
        assert!(check_line("Kd 0.5 0.5 0.5").is_ok());
    }

    #[test]
    fn checks_ranges() {
        for bad in [
            "Ns -1",
            "Ns 2e6",
            "Ns inf",
            "Ni 0",
            "Ni inf",
            "d 2",
            "Tr x",
            "illum 11",
            "illum",
            "map_Kd",
            "newmtl",
            "Ks nan 0 0",
        ] {
            assert!(check_line(bad).is_err(), "{bad} accepted");
        }
        for good in ["", "# c", "Ns 0", "Ni 1.33", "d 0.5", "illum 7", "map_Kd a.png", "Pr 0.5"] {
            assert!(check_line(good).is_ok(), "{good} rejected");
        }
    }
}
