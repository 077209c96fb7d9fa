//! Writing results without ever clobbering a user's files.
//!
//! - No output may be one of the command's inputs (a scenario, a URDF, `problem.json` re-solved in
//!   its own folder...): [`Outputs::new`] and [`write_file`] refuse before any work is done.
//! - Results are written under temporary names and renamed into place only when the whole set is
//!   written ([`Outputs::commit`]), so an interrupted or failed run leaves the previous results
//!   intact; a failed run renames its diagnostics to distinct names instead
//!   ([`Outputs::commit_failed`]: `solution.json` becomes `solution.failed.json`).
//! - A result holding a non-finite number is never written as a success: see [`first_non_finite`].
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

/// The canonical form of an existing path (symbolic links and `..` resolved), `None` if absent.
fn canonical(p: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(p).ok()
}

/// The inputs of a command, to compare outputs against.
#[derive(Debug, Default, Clone)]
pub struct Inputs {
    files: Vec<(PathBuf, PathBuf)>,
}

impl Inputs {
    /// Records the input files that exist (the others cannot be overwritten by an output).
    pub fn new<'a>(paths: impl IntoIterator<Item = &'a Path>) -> Self {
        Self {
            files: paths
                .into_iter()
                .filter_map(|p| canonical(p).map(|c| (p.to_path_buf(), c)))
                .collect(),
        }
    }

    /// Errors when `output` is one of the inputs.
    ///
    /// # Errors
    /// Naming the output and the input it would overwrite.
    pub fn check(&self, output: &Path) -> anyhow::Result<()> {
        let Some(c) = canonical(output) else {
            return Ok(());
        };
        if let Some((given, _)) = self.files.iter().find(|(_, ci)| *ci == c) {
            bail!(
                "refusing to write `{}`: it is the input `{}` (choose another output)",
                output.display(),
                given.display()
            );
        }
        Ok(())
    }
}

/// `name` with `.failed` before its extension: `solution.json` -> `solution.failed.json`.
pub fn failed_name(name: &str) -> String {
    match name.rsplit_once('.') {
        Some((stem, ext)) => format!("{stem}.failed.{ext}"),
        None => format!("{name}.failed"),
    }
}

/// A temporary name next to `path`, unique to this process.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file renamed into place, after checking that `path`
/// is not one of `inputs`.
///
/// # Errors
/// When `path` is an input, or on a write or rename failure (naming the file).
pub fn write_file(path: &Path, bytes: &[u8], inputs: &Inputs) -> anyhow::Result<()> {
    inputs.check(path)?;
    let tmp = temporary(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing `{}`", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| {
        let _ = std::fs::remove_file(&tmp);
        format!("renaming `{}` to `{}`", tmp.display(), path.display())
    })
}

/// A set of result files in one folder, staged under temporary names.
#[derive(Debug)]
pub struct Outputs {
    dir: PathBuf,
    staged: Vec<(String, PathBuf)>,
}

impl Outputs {
    /// Creates the folder (if absent) and checks that none of `names` in it is an input.
    ///
    /// # Errors
    /// When the folder cannot be created or an output would overwrite an input.
    pub fn new(dir: &Path, names: &[&str], inputs: &Inputs) -> anyhow::Result<Self> {
        for n in names {
            inputs
                .check(&dir.join(n))
                .with_context(|| format!("--out `{}` would overwrite an input", dir.display()))?;
            inputs
                .check(&dir.join(failed_name(n)))
                .with_context(|| format!("--out `{}` would overwrite an input", dir.display()))?;
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating `{}`", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            staged: Vec::new(),
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes `bytes` under a temporary name for the result `name`.
    ///
    /// # Errors
    /// On a write failure.
    pub fn stage(&mut self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        let tmp = temporary(&self.dir.join(name));
        std::fs::write(&tmp, bytes).with_context(|| format!("writing `{}`", tmp.display()))?;
        self.staged.push((name.to_string(), tmp));
        Ok(())
    }

    fn rename_all(mut self, rename: impl Fn(&str) -> String) -> anyhow::Result<Vec<String>> {
        let mut names = Vec::new();
        for (name, tmp) in std::mem::take(&mut self.staged) {
            let target = rename(&name);
            let path = self.dir.join(&target);
            std::fs::rename(&tmp, &path)
                .with_context(|| format!("renaming `{}` to `{}`", tmp.display(), path.display()))?;
            names.push(target);
        }
        Ok(names)
    }

    /// Renames every staged file to its result name; returns the names.
    ///
    /// # Errors
    /// On a rename failure.
    pub fn commit(self) -> anyhow::Result<Vec<String>> {
        self.rename_all(str::to_string)
    }

    /// Renames every staged file to its failure name ([`failed_name`]), leaving any previous
    /// results in place; returns the names.
    ///
    /// # Errors
    /// On a rename failure.
    pub fn commit_failed(self) -> anyhow::Result<Vec<String>> {
        self.rename_all(failed_name)
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        // Staged files of a run that stopped on an error.
        for (_, tmp) in &self.staged {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// The first non-finite number of a JSON value (serde_json writes NaN and infinities as `null`, so
/// they are found as nulls where numbers were) or of CSV text, as a location for the message.
pub fn first_non_finite_csv(csv: &str) -> Option<String> {
    let header: Vec<&str> = csv.lines().next().unwrap_or("").split(',').collect();
    for (i, line) in csv.lines().enumerate().skip(1) {
        for (j, field) in line.split(',').enumerate() {
            if field.trim().parse::<f64>().is_ok_and(|v| !v.is_finite()) {
                let col = header.get(j).copied().unwrap_or("?");
                return Some(format!("line {} column `{col}` = {field}", i + 1));
            }
        }
    }
    None
}

/// The path of the first non-finite number of a serializable value (as `a.b[3].c`), if any.
///
/// serde_json writes NaN and infinities as `null`, indistinguishable from an absent option, so the
/// value is walked by a serializer of its own that looks at every float.
///
/// # Errors
/// When the value cannot be serialized.
pub fn first_non_finite<T: serde::Serialize>(value: &T) -> anyhow::Result<Option<String>> {
    let mut checker = FiniteChecker::default();
    match value.serialize(&mut checker) {
        Ok(()) => Ok(None),
        Err(Found(path)) if !path.is_empty() => Ok(Some(path)),
        Err(Found(_)) => Ok(Some("(top level)".into())),
    }
}

/// The error of [`FiniteChecker`]: the path of the non-finite float (or a serialization message).
#[derive(Debug)]
struct Found(String);

impl std::fmt::Display for Found {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Found {}
impl serde::ser::Error for Found {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Found(msg.to_string())
    }
}

/// A serializer that stops at the first non-finite float, with the path to it.
#[derive(Default)]
struct FiniteChecker {
    path: Vec<String>,
}

impl FiniteChecker {
    fn float(&self, v: f64) -> Result<(), Found> {
        if v.is_finite() {
            return Ok(());
        }
        let mut p = String::new();
        for s in &self.path {
            if !s.starts_with('[') && !p.is_empty() {
                p.push('.');
            }
            p.push_str(s);
        }
        Err(Found(format!("{p} = {v}")))
    }
    fn item<T: serde::Serialize + ?Sized>(&mut self, key: String, v: &T) -> Result<(), Found> {
        self.path.push(key);
        v.serialize(&mut *self)?;
        self.path.pop();
        Ok(())
    }
}

macro_rules! ok_primitives {
    ($($f:ident: $t:ty),*) => {
        $(fn $f(self, _v: $t) -> Result<(), Found> { Ok(()) })*
    };
}

impl<'a> serde::Serializer for &'a mut FiniteChecker {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Compound<'a>;
    type SerializeTuple = Compound<'a>;
    type SerializeTupleStruct = Compound<'a>;
    type SerializeTupleVariant = Compound<'a>;
    type SerializeMap = Compound<'a>;
    type SerializeStruct = Compound<'a>;
    type SerializeStructVariant = Compound<'a>;
    ok_primitives!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8]);
    fn serialize_f32(self, v: f32) -> Result<(), Found> {
        self.float(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), Found> {
        self.float(v)
    }
    fn serialize_none(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_some<T: serde::Serialize + ?Sized>(self, v: &T) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_newtype_struct<T: serde::Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: serde::Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        self.item(variant.to_string(), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, Found> {
        Ok(Compound { c: self, index: 0 })
    }
}

/// The compound serializers of [`FiniteChecker`]: items are named by index, fields by name.
struct Compound<'a> {
    c: &'a mut FiniteChecker,
    index: usize,
}

impl Compound<'_> {
    fn next<T: serde::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        let key = format!("[{}]", self.index);
        self.index += 1;
        self.c.item(key, v)
    }
}

macro_rules! seq_like {
    ($($tr:ident :: $m:ident),*) => {
        $(impl serde::ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = Found;
            fn $m<T: serde::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
                self.next(v)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        })*
    };
}
seq_like!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

macro_rules! struct_like {
    ($($tr:ident),*) => {
        $(impl serde::ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = Found;
            fn serialize_field<T: serde::Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                v: &T,
            ) -> Result<(), Found> {
                self.c.item(key.to_string(), v)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        })*
    };
}
struct_like!(SerializeStruct, SerializeStructVariant);

impl serde::ser::SerializeMap for Compound<'_> {
    type Ok = ();
    type Error = Found;
    fn serialize_key<T: serde::Serialize + ?Sized>(&mut self, _: &T) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_value<T: serde::Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        self.next(v)
    }
    fn end(self) -> Result<(), Found> {
        Ok(())
    }
}
