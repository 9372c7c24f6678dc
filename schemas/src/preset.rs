//! Where a command's config comes from, decided the same way by every stage (dataset,
//! training, sweep): `--config FILE`, else `--preset NAME`, else the config a previous run
//! saved in the output folder (so a plain re-run resumes it), else the `default` preset.

use std::path::{Path, PathBuf};

/// A config with named presets, readable from TOML text.
pub trait Preset: Sized {
    /// What it configures, for messages: `dataset`, `training`, `sweep`.
    const KIND: &'static str;
    /// The preset names, in the order `--help` lists them.
    const PRESETS: &'static [&'static str];
    /// The named preset, or `None` for an unknown name.
    fn preset(name: &str) -> Option<Self>;
    /// Parses (and validates) a config file's text.
    fn parse(text: &str) -> Result<Self, Box<dyn std::error::Error + Send + Sync>>;
}

/// Where a resolved config came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// `--config FILE`.
    File(PathBuf),
    /// `--preset NAME`.
    Preset(String),
    /// The config saved in the output folder by an earlier run: this run resumes it.
    Saved(PathBuf),
    /// Nothing given and nothing saved: the `default` preset.
    Default,
}

/// Why no config could be resolved. Each message names the file or preset.
#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    /// No preset of that name.
    #[error("unknown preset {name:?}; the {kind} presets are {}", presets.join(", "))]
    UnknownPreset {
        /// What the config configures.
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names there are.
        presets: &'static [&'static str],
    },
    /// The config file could not be read.
    #[error("{}: cannot read the {kind} config", path.display())]
    Read {
        /// What the config configures.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The config file does not parse or has a value out of range.
    #[error("{}: invalid {kind} config: {source}", path.display())]
    Parse {
        /// What the config configures.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// What the parser or the validation said.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Reads and parses a config file.
pub fn read_config<T: Preset>(path: &Path) -> Result<T, ResolveError> {
    let text = std::fs::read_to_string(path).map_err(|source| ResolveError::Read {
        kind: T::KIND,
        path: path.into(),
        source,
    })?;
    T::parse(&text).map_err(|source| ResolveError::Parse {
        kind: T::KIND,
        path: path.into(),
        source,
    })
}

/// The named preset, or an error listing the presets there are.
pub fn preset<T: Preset>(name: &str) -> Result<T, ResolveError> {
    T::preset(name).ok_or_else(|| ResolveError::UnknownPreset {
        kind: T::KIND,
        name: name.into(),
        presets: T::PRESETS,
    })
}

/// The config a command runs with: `config` (a file) if given, else the preset `preset`,
/// else the file `saved` if it exists (the output folder's copy: resuming), else the
/// `default` preset. Returns where it came from too.
pub fn resolve<T: Preset>(
    config: Option<&Path>,
    preset_name: Option<&str>,
    saved: Option<&Path>,
) -> Result<(T, Origin), ResolveError> {
    if let Some(path) = config {
        return Ok((read_config(path)?, Origin::File(path.into())));
    }
    if let Some(name) = preset_name {
        return Ok((preset(name)?, Origin::Preset(name.into())));
    }
    if let Some(path) = saved.filter(|p| p.is_file()) {
        return Ok((read_config(path)?, Origin::Saved(path.into())));
    }
    Ok((preset("default")?, Origin::Default))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq)]
    struct Toy(u32);

    impl Preset for Toy {
        const KIND: &'static str = "toy";
        const PRESETS: &'static [&'static str] = &["default", "big"];
        fn preset(name: &str) -> Option<Self> {
            match name {
                "default" => Some(Toy(1)),
                "big" => Some(Toy(100)),
                _ => None,
            }
        }
        fn parse(text: &str) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
            Ok(Toy(text.trim().parse()?))
        }
    }

    #[test]
    fn file_then_preset_then_saved_then_default() {
        let d = std::env::temp_dir().join(format!("suction-preset-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let (file, saved) = (d.join("given.toml"), d.join("saved.toml"));
        std::fs::write(&file, "7").unwrap();
        std::fs::write(&saved, "9").unwrap();
        let r = |c: Option<&Path>, p: Option<&str>, s: Option<&Path>| resolve::<Toy>(c, p, s);
        assert_eq!(
            r(Some(&file), Some("big"), Some(&saved)).unwrap(),
            (Toy(7), Origin::File(file.clone()))
        );
        assert_eq!(
            r(None, Some("big"), Some(&saved)).unwrap(),
            (Toy(100), Origin::Preset("big".into()))
        );
        assert_eq!(r(None, None, Some(&saved)).unwrap(), (Toy(9), Origin::Saved(saved.clone())));
        assert_eq!(r(None, None, Some(&d.join("absent"))).unwrap(), (Toy(1), Origin::Default));
        let e = r(None, Some("huge"), None).unwrap_err().to_string();
        assert_eq!(e, "unknown preset \"huge\"; the toy presets are default, big");
        std::fs::write(&file, "seven").unwrap();
        let e = r(Some(&file), None, None).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: invalid toy config: ", file.display())), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
