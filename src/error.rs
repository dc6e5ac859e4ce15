//! User-facing errors. Bad input (configs, robot model, output paths) is an [`InputError`]: it
//! names the file, the line and column where known, the key, and what was expected, and maps to
//! exit code 2. Everything else is a runtime failure (exit code 1).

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

/// Where dotted key `key` (e.g. `target.mass`) is written in TOML `text`: the line and column of
/// the key, or of its table header where the key itself is absent.
pub fn locate_key(text: &str, key: &str) -> Option<(usize, usize)> {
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
