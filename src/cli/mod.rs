//! Subcommands, one module each.

pub mod accuracy;
pub mod bench;
pub mod render;
pub mod trace;

/// A clap value parser for counts that must be at least 1 (repetitions, image sizes): `0` is refused while the
/// arguments are parsed, with "must be at least 1" after the flag's name.
pub(crate) fn at_least_one<T>(text: &str) -> Result<T, String>
where
    T: std::str::FromStr + PartialOrd + From<u8>,
    T::Err: std::fmt::Display,
{
    let value: T = text.trim().parse().map_err(|e: T::Err| e.to_string())?;
    if value < T::from(1) {
        return Err("must be at least 1".into());
    }
    Ok(value)
}
