//! Reading a command's inputs: scenario files and robot models, every problem an input error
//! that names the file, the line and the key. A scenario (or sweep) that names no URDF uses the
//! built-in arm, the repository's `sweeps/paper_arm.urdf` compiled into the binary, so a
//! scenario file works from any folder. Output names (`run.name`, `sweep.name`) are checked to
//! be one plain path component.

use crate::error::{locate_key, Error, InputError, InputErrors};
use crate::model::{urdf, RobotModel};
use crate::sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The paper case, compiled in so that `ffsweep run` works from any folder.
pub const EMBEDDED_SCENARIO: &str = include_str!("../sweeps/paper.toml");
/// The paper's arm, compiled in: the robot of every scenario that names no URDF.
pub const EMBEDDED_URDF: &str = include_str!("../sweeps/paper_arm.urdf");
/// The `robot.urdf` value that names the built-in arm.
pub const BUILTIN_URDF: &str = "builtin:paper_arm.urdf";

/// Where a value was given: the file, the line (where known) and the key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    pub file: String,
    pub line: Option<usize>,
    pub key: String,
}

/// Check that `name` can name an output folder: one plain path component of letters, digits,
/// `-`, `_` and `.`, not `.` or `..`, at most 200 characters.
pub fn check_output_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 200
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "expected a plain folder name (letters, digits, `-`, `_`, `.`; not `.` or `..`), got {name:?}"
        ))
    }
}

/// A name made from a file stem: characters outside the output-name alphabet become `_`.
pub fn name_from_stem(path: &Path, fallback: &str) -> String {
    let stem = path.file_stem().map_or_else(
        || fallback.to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let name: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if check_output_name(&name).is_ok() {
        name
    } else {
        fallback.to_string()
    }
}

/// Whether the TOML `table` names `robot.urdf`.
pub fn names_urdf(table: &toml::Table) -> bool {
    table
        .get("robot")
        .and_then(|r| r.as_table())
        .is_some_and(|r| r.contains_key("urdf"))
}

/// Resolve `robot.urdf` of a scenario read from a file in `dir`: a path the file named is made
/// relative to `dir`; a scenario that named none gets the built-in arm.
pub fn resolve_urdf(scenario: &mut Scenario, dir: &Path, named: bool) {
    if !named {
        scenario.robot.urdf = PathBuf::from(BUILTIN_URDF);
    } else if scenario.robot.urdf != Path::new(BUILTIN_URDF) {
        scenario.resolve_paths(dir);
    }
}

/// The robot model at `urdf` (or the built-in arm) and its text; `asked` says which file and
/// line named it, for the error when it cannot be read.
pub fn load_model(urdf: &Path, asked: &Source) -> Result<(RobotModel, String), InputErrors> {
    let (text, file) = if urdf == Path::new(BUILTIN_URDF) {
        (
            EMBEDDED_URDF.to_string(),
            "<built-in sweeps/paper_arm.urdf>".to_string(),
        )
    } else {
        let text = std::fs::read_to_string(urdf).map_err(|e| {
            InputErrors(vec![InputError {
                file: asked.file.clone(),
                line: asked.line,
                column: asked.line.map(|_| 1),
                key: Some(asked.key.clone()),
                message: format!("cannot read the robot model {}: {e}", urdf.display()),
            }])
        })?;
        (text, urdf.display().to_string())
    };
    let model = urdf::parse(&text, &file).map_err(|e| {
        let at = match asked.line {
            Some(l) => format!("{}:{l}", asked.file),
            None => asked.file.clone(),
        };
        InputErrors(vec![InputError {
            file: e.file.clone(),
            line: e.line.map(|l| l as usize),
            column: None,
            key: None,
            message: format!(
                "{} (the robot model named by {} in {at})",
                e.message, asked.key
            ),
        }])
    })?;
    Ok((model, text))
}

/// A scenario with its robot model loaded.
pub struct Loaded {
    pub scenario: Scenario,
    pub model: Arc<RobotModel>,
    /// The scenario file, as errors and summaries name it.
    pub file: String,
    /// The scenario file's text.
    pub text: String,
    /// The URDF's text.
    pub urdf_text: String,
}

/// Read and check a scenario file (every problem at once) and resolve its URDF.
pub fn read_scenario(path: &Path) -> Result<(Scenario, String), InputErrors> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputErrors::cannot_read(file.clone(), "the scenario file", &e))?;
    scenario_from_text(&text, &file, path.parent().unwrap_or(Path::new(".")))
}

/// [`read_scenario`] from text; `dir` is the folder relative paths start from.
pub fn scenario_from_text(
    text: &str,
    file: &str,
    dir: &Path,
) -> Result<(Scenario, String), InputErrors> {
    let mut errors = Vec::new();
    let scenario = match Scenario::from_toml(text, file) {
        Ok(s) => Some(s),
        Err(e) => {
            errors.extend(e.0);
            None
        }
    };
    let table: toml::Table = toml::from_str(text).unwrap_or_default();
    if let Some(name) = table
        .get("run")
        .and_then(|r| r.as_table())
        .and_then(|r| r.get("name"))
        .and_then(|n| n.as_str())
    {
        if let Err(message) = check_output_name(name) {
            let (line, column) = locate_key(text, "run.name").unzip();
            errors.push(InputError {
                file: file.to_string(),
                line,
                column,
                key: Some("run.name".into()),
                message,
            });
        }
    }
    match scenario {
        Some(mut s) if errors.is_empty() => {
            resolve_urdf(&mut s, dir, names_urdf(&table));
            Ok((s, text.to_string()))
        }
        _ => Err(InputErrors(errors)),
    }
}

/// Where `robot.urdf` of a scenario file was named (the file itself).
pub fn urdf_source(file: &str, text: &str) -> Source {
    Source {
        file: file.to_string(),
        line: locate_key(text, "robot.urdf").map(|(l, _)| l),
        key: "robot.urdf".into(),
    }
}

/// Load a scenario file (None: the embedded paper case) and its robot model.
pub fn load(path: Option<&Path>) -> Result<Loaded, Error> {
    let (scenario, file, text) = match path {
        Some(p) => {
            let (s, text) = read_scenario(p)?;
            (s, p.display().to_string(), text)
        }
        None => {
            let file = "<embedded sweeps/paper.toml>".to_string();
            let mut s = Scenario::from_toml(EMBEDDED_SCENARIO, &file)?;
            s.robot.urdf = PathBuf::from(BUILTIN_URDF);
            (s, file, EMBEDDED_SCENARIO.to_string())
        }
    };
    let (model, urdf_text) = load_model(&scenario.robot.urdf, &urdf_source(&file, &text))?;
    Ok(Loaded {
        scenario,
        model: Arc::new(model),
        file,
        text,
        urdf_text,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_are_one_plain_component() {
        for good in ["paper", "monte_carlo", "run-2.v1", "a"] {
            assert!(check_output_name(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            ".",
            "..",
            "../x",
            "/abs",
            "a/b",
            "a\\b",
            "line\nbreak",
            "sp ace",
            "tab\t",
        ] {
            assert!(check_output_name(bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            name_from_stem(Path::new("/x/my sweep.toml"), "sweep"),
            "my_sweep"
        );
        assert_eq!(name_from_stem(Path::new("/x/..toml"), "sweep"), "sweep");
    }
}
