//! User-facing errors. Bad input (configs, robot model, output paths) is an [`InputError`]: it
//! names the file, the line and column where known, the key, and what was expected, and maps to
//! exit code 2. Everything else is a runtime failure (exit code 1).

use serde::Deserialize;
use std::fmt;

/// One problem with one input file.
#[derive(Clone, Debug, PartialEq)]
pub struct InputError {
    pub file: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    /// Dotted key path, where the problem belongs to one key.
    pub key: Option<String>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl InputError {
    /// A problem with `key` of `file`, at the key's line in `text` (the file's text) where it
    /// is there.
    pub fn at_key(file: &str, text: &str, key: &str, message: String) -> InputError {
        let (line, column) = locate_key(text, key).unzip();
        InputError {
            file: file.to_string(),
            line,
            column,
            key: Some(key.to_string()),
            message,
        }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        if let Some(key) = &self.key {
            write!(f, ": key `{key}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Every problem found in the inputs, reported together.
#[derive(Clone, Debug, PartialEq)]
pub struct InputErrors(pub Vec<InputError>);

impl fmt::Display for InputErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "error: {e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for InputErrors {}

/// Any failure of a command.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Input(InputErrors),
    #[error("error: {0}")]
    Runtime(String),
}

impl Error {
    /// The process exit code: 2 for bad input, 1 for anything else.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) => 2,
            Error::Runtime(_) => 1,
        }
    }

    pub fn input(file: impl Into<String>, key: Option<&str>, message: impl Into<String>) -> Self {
        Error::Input(InputErrors(vec![InputError {
            file: file.into(),
            line: None,
            column: None,
            key: key.map(str::to_string),
            message: message.into(),
        }]))
    }
}

impl Error {
    /// [`Error::input`] at the line of `key` in `text`, the file's text, where it is there.
    pub fn input_in(
        file: impl Into<String>,
        text: &str,
        key: &str,
        message: impl Into<String>,
    ) -> Self {
        Error::Input(InputErrors(vec![InputError::at_key(
            &file.into(),
            text,
            key,
            message.into(),
        )]))
    }
}

/// Whether an I/O error means that the disk (or the user's quota) is full.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::StorageFull
        || e.kind() == std::io::ErrorKind::QuotaExceeded
        || matches!(e.raw_os_error(), Some(28) | Some(122))
}

/// An I/O error as a user reads it: a full disk says so plainly.
pub fn describe_io(e: &std::io::Error) -> String {
    if is_disk_full(e) {
        format!("the disk is full ({e})")
    } else {
        e.to_string()
    }
}

impl Error {
    /// The results folder `out` cannot be created or written: an input error of the folder,
    /// with the I/O error as a user reads it ([`describe_io`]).
    pub fn cannot_write_folder(out: &std::path::Path, e: &std::io::Error) -> Self {
        Error::input(
            out.display().to_string(),
            None,
            format!("cannot write the results folder: {}", describe_io(e)),
        )
    }
}

impl InputErrors {
    /// A file that cannot be read at all: one error of the whole file, `cannot read WHAT: E`
    /// (`what` as "the sweep file", "the config").
    pub fn cannot_read(file: impl Into<String>, what: &str, e: &std::io::Error) -> Self {
        InputErrors(vec![InputError {
            file: file.into(),
            line: None,
            column: None,
            key: None,
            message: format!("cannot read {what}: {e}"),
        }])
    }
}

impl From<InputErrors> for Error {
    fn from(e: InputErrors) -> Self {
        Error::Input(e)
    }
}

/// Line and column (1-based) of byte offset `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Where dotted key `key` (e.g. `target.mass`, or `schedule[1].ramp` inside the second
/// `[[schedule]]` entry) is written in TOML `text`: the line and column of the key, or of its
/// table header where the key itself is absent.
pub fn locate_key(text: &str, key: &str) -> Option<(usize, usize)> {
    if let Some((name, rest)) = key.split_once('[') {
        let (index, leaf) = rest.split_once("].")?;
        let index: usize = index.parse().ok()?;
        let header = format!("[[{name}]]");
        let start = text
            .lines()
            .enumerate()
            .filter(|(_, l)| l.trim() == header)
            .nth(index)?
            .0;
        for (i, raw) in text.lines().enumerate().skip(start + 1) {
            let line = raw.trim();
            if line.starts_with('[') {
                break;
            }
            if line.split_once('=').is_some_and(|(k, _)| k.trim() == leaf) {
                return Some((i + 1, raw.find(leaf).unwrap_or(0) + 1));
            }
        }
        return Some((start + 1, 1));
    }
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", key),
    };
    let mut current = String::new();
    let mut header_line = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            current = line
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            if current == key {
                // A table of its own: `[robot.links.9]` for key `robot.links.9`.
                return Some((i + 1, 1));
            }
            if current == table {
                header_line = Some((i + 1, 1));
            }
            continue;
        }
        if current == table {
            if let Some((k, _)) = line.split_once('=') {
                if k.trim().trim_matches('"') == leaf {
                    let column = raw.find(k.trim()).unwrap_or(0) + 1;
                    return Some((i + 1, column));
                }
            }
        }
    }
    header_line
}

/// One step of a path into a TOML document.
#[derive(Clone, Debug, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

fn dotted(path: &[Step]) -> String {
    let mut s = String::new();
    for step in path {
        match step {
            Step::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

type DeValue<'i> = toml::Spanned<toml::de::DeValue<'i>>;

/// The deepest key or array entry of `value` whose key or value holds byte `at` (a table's
/// own span may cover only its header, so every child is searched); false where none does.
fn path_to(value: &toml::de::DeValue<'_>, at: usize, path: &mut Vec<Step>) -> bool {
    match value {
        toml::de::DeValue::Table(t) => {
            for (k, v) in t.iter() {
                path.push(Step::Key(k.get_ref().to_string()));
                if k.span().contains(&at)
                    || path_to(v.get_ref(), at, path)
                    || v.span().contains(&at)
                {
                    return true;
                }
                path.pop();
            }
            false
        }
        toml::de::DeValue::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                path.push(Step::Index(i));
                if path_to(v.get_ref(), at, path) || v.span().contains(&at) {
                    return true;
                }
                path.pop();
            }
            false
        }
        _ => false,
    }
}

/// Remove the entry at `path` from `value`; false where there is none.
fn remove_at(value: &mut toml::de::DeValue<'_>, path: &[Step]) -> bool {
    let Some((first, rest)) = path.split_first() else {
        return false;
    };
    match (value, first) {
        (toml::de::DeValue::Table(t), Step::Key(k)) => {
            if rest.is_empty() {
                t.remove(k.as_str()).is_some()
            } else {
                t.iter_mut()
                    .find(|(key, _)| key.get_ref() == k)
                    .is_some_and(|(_, v)| remove_at(v.get_mut(), rest))
            }
        }
        (toml::de::DeValue::Array(a), Step::Index(i)) => {
            if rest.is_empty() {
                let mut kept = toml::de::DeArray::new();
                let mut removed = false;
                for (j, v) in a.iter().enumerate() {
                    if j == *i {
                        removed = true;
                    } else {
                        kept.push(v.clone());
                    }
                }
                *a = kept;
                removed
            } else {
                a.get_mut(*i).is_some_and(|v| remove_at(v.get_mut(), rest))
            }
        }
        _ => false,
    }
}

/// What [`parse_toml`] made of a document: the value (where the keys that do fit make one),
/// the table of the keys that fit, and every key that did not.
pub struct Parsed<T> {
    pub value: Option<T>,
    pub table: toml::Table,
    pub errors: Vec<InputError>,
}

/// Deserialize the TOML document `text` (`file` names it in errors) as `T`, or the table under
/// key `sub` of it: every unknown key, wrongly typed value and incomplete entry is reported,
/// each with its line, column and dotted key (`axes[1].max`, `scenario.slider.max`), not only
/// the first. Bad entries are dropped and the rest deserialized again, so the value returned
/// holds every key that fits (a struct with defaults takes the default for a dropped key),
/// and the checks of its values can still run. A syntax error is reported alone. A missing
/// `sub` gives no value and no error.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &str,
    sub: Option<&str>,
) -> Result<Parsed<T>, InputErrors> {
    let root = toml::de::DeTable::parse(text).map_err(|e| toml_error(&e, text, file))?;
    let span = root.span();
    let mut document: DeValue<'_> =
        toml::Spanned::new(span, toml::de::DeValue::Table(root.into_inner()));
    let mut errors = Vec::new();
    for _ in 0..1000 {
        let target = match sub {
            None => Some(document.clone()),
            Some(key) => match document.get_ref() {
                toml::de::DeValue::Table(t) => t
                    .iter()
                    .find(|(k, _)| k.get_ref() == key)
                    .map(|(_, v)| v.clone()),
                _ => None,
            },
        };
        let Some(target) = target else {
            return Ok(Parsed {
                value: None,
                table: toml::Table::new(),
                errors,
            });
        };
        let result = T::deserialize(toml::de::ValueDeserializer::from(target.clone()));
        match result {
            Ok(value) => {
                let table = toml::Table::deserialize(toml::de::ValueDeserializer::from(target))
                    .unwrap_or_default();
                return Ok(Parsed {
                    value: Some(value),
                    table,
                    errors,
                });
            }
            Err(e) => {
                let mut path = Vec::new();
                if let Some(s) = e.span() {
                    if !path_to(document.get_ref(), s.start, &mut path) {
                        path.clear();
                    }
                }
                let (line, column) = e.span().map(|s| line_column(text, s.start)).unzip();
                let message = with_suggestion(e.message().trim());
                let key = (!path.is_empty()).then(|| dotted(&path));
                let removable = match sub {
                    None => !path.is_empty(),
                    Some(k) => path.len() > 1 && path[0] == Step::Key(k.to_string()),
                };
                errors.push(InputError {
                    file: file.to_string(),
                    line,
                    column,
                    key,
                    message,
                });
                if !removable || !remove_at(document.get_mut(), &path) {
                    return Ok(Parsed {
                        value: None,
                        table: toml::Table::new(),
                        errors,
                    });
                }
            }
        }
    }
    Ok(Parsed {
        value: None,
        table: toml::Table::new(),
        errors,
    })
}

/// The edit distance (insertions, deletions, substitutions, transpositions of neighbours)
/// between `a` and `b`.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for j in 0..=b.len() {
        d[0][j] = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut best = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                best = best.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = best;
        }
    }
    d[a.len()][b.len()]
}

/// The candidate closest to `word` by [`edit_distance`], if it is close enough to be what was
/// meant (at most a third of the word's length, and at least 1 edit, away; ties: the first).
pub fn did_you_mean<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| (edit_distance(word, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// A serde message `unknown field `x`, expected one of `a`, `b`` (or `expected `a``) with the
/// closest expected name offered: `...; did you mean `a`?`.
fn with_suggestion(message: &str) -> String {
    let Some(rest) = message.strip_prefix("unknown field `") else {
        return message.to_string();
    };
    let Some((word, expected)) = rest.split_once('`') else {
        return message.to_string();
    };
    let names: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
    match did_you_mean(word, names) {
        Some(m) => format!("{message}; did you mean `{m}`?"),
        None => message.to_string(),
    }
}

/// A TOML syntax or type error as an [`InputErrors`] with line, column and the key.
pub fn toml_error(e: &toml::de::Error, text: &str, file: &str) -> InputErrors {
    let (line, column) = e.span().map(|s| line_column(text, s.start)).unzip();
    let key = e.span().and_then(|s| key_at(text, s.start));
    InputErrors(vec![InputError {
        file: file.to_string(),
        line,
        column,
        key,
        message: with_suggestion(e.message().trim()),
    }])
}

/// The dotted key written on the line that holds byte `offset` (table header prefix included;
/// entries of an array of tables as `name[i]`).
pub fn key_at(text: &str, offset: usize) -> Option<String> {
    let (line, _) = line_column(text, offset);
    let mut table = String::new();
    let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if let Some(name) = l.strip_prefix("[[") {
            let name = name.trim_end_matches(']').trim().to_string();
            let n = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{n}]");
            *n += 1;
            if i + 1 == line {
                return Some(table);
            }
        } else if l.starts_with('[') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if i + 1 == line {
                return Some(table);
            }
        } else if i + 1 == line {
            let k = l
                .split_once('=')
                .map(|(k, _)| k.trim().trim_matches('"').to_string())?;
            return Some(if table.is_empty() {
                k
            } else {
                format!("{table}.{k}")
            });
        }
    }
    None
}
