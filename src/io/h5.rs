//! The only file that knows the HDF5 crate (pure-Rust `rust-hdf5`: no system
//! libhdf5 or cmake needed).

use super::{commit, prepare_output, temp_path};
use crate::error::{Error, Result};
use crate::observe::{Data, Section};
use rust_hdf5::H5File;
use std::path::Path;

/// Root attributes of every output file.
pub struct Meta {
    pub strings: Vec<(String, String)>,
    pub numbers: Vec<(String, f64)>,
    pub integers: Vec<(String, u64)>,
}

impl Meta {
    /// The root strings every flicker file starts with (version, resolved scene,
    /// scene name, creation time, model), so `flicker merge` and readers find
    /// them under the same names whatever command wrote the file.
    pub fn identity(resolved: &str, name: &str, model: &str) -> Vec<(String, String)> {
        vec![
            ("flicker_version".into(), crate::VERSION.into()),
            ("scene".into(), resolved.into()),
            ("scene_name".into(), name.into()),
            ("created".into(), crate::io::now_iso8601()),
            ("model".into(), model.into()),
        ]
    }
}

fn h5err(path: &Path) -> impl Fn(rust_hdf5::error::Hdf5Error) -> Error + '_ {
    move |e| Error::runtime(format!("{}: HDF5 write failed: {e}", path.display()))
}

/// Write `sections` (one group each) and the root attributes atomically to `path`.
pub fn write(path: &Path, meta: &Meta, sections: &[Section], force: bool) -> Result<()> {
    prepare_output(path, force)?;
    let tmp = temp_path(path);
    let result = write_file(&tmp, meta, sections);
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    commit(&tmp, path)
}

fn write_file(tmp: &Path, meta: &Meta, sections: &[Section]) -> Result<()> {
    let e = h5err(tmp);
    let f = H5File::create(tmp).map_err(&e)?;
    for (k, v) in &meta.strings {
        f.set_attr_string(k, v).map_err(&e)?;
    }
    for (k, v) in &meta.numbers {
        f.set_attr_numeric(k, v).map_err(&e)?;
    }
    for (k, v) in &meta.integers {
        f.set_attr_numeric(k, v).map_err(&e)?;
    }
    // Groups by path, so a section "a/b" nests in the group of section "a".
    let mut groups: std::collections::HashMap<String, rust_hdf5::H5Group> =
        std::collections::HashMap::new();
    for s in sections {
        let mut path = String::new();
        for part in s.group.split('/').filter(|p| !p.is_empty()) {
            let child = if path.is_empty() {
                part.to_string()
            } else {
                format!("{path}/{part}")
            };
            if !groups.contains_key(&child) {
                let g = match groups.get(&path) {
                    Some(parent) => parent.create_group(part),
                    None => f.create_group(part),
                }
                .map_err(&e)?;
                groups.insert(child.clone(), g);
            }
            path = child;
        }
        let Some(g) = groups.get(&path) else {
            return Err(Error::runtime(format!(
                "{}: empty group name",
                tmp.display()
            )));
        };
        for (name, data) in &s.datasets {
            match data {
                Data::F64(v) => {
                    let ds = g
                        .new_dataset::<f64>()
                        .shape([v.len()])
                        .create(name)
                        .map_err(&e)?;
                    ds.write_raw(v).map_err(&e)?;
                }
                Data::F64x2(v, r, c) => {
                    let ds = g
                        .new_dataset::<f64>()
                        .shape([*r, *c])
                        .create(name)
                        .map_err(&e)?;
                    ds.write_raw(v).map_err(&e)?;
                }
                Data::F64xN(v, shape) => {
                    let ds = g
                        .new_dataset::<f64>()
                        .shape(shape.as_slice())
                        .create(name)
                        .map_err(&e)?;
                    ds.write_raw(v).map_err(&e)?;
                }
                Data::Strings(v) => {
                    let refs: Vec<&str> = v.iter().map(|s| s.as_str()).collect();
                    g.write_vlen_strings(name, &refs).map_err(&e)?;
                }
                Data::U64(v) => {
                    let ds = g
                        .new_dataset::<u64>()
                        .shape([v.len()])
                        .create(name)
                        .map_err(&e)?;
                    ds.write_raw(v).map_err(&e)?;
                }
            }
        }
        for (k, v) in &s.attrs {
            g.set_attr_numeric(k, v).map_err(&e)?;
        }
        for (k, v) in &s.string_attrs {
            g.set_attr_string(k, v).map_err(&e)?;
        }
    }
    f.close().map_err(&e)?;
    Ok(())
}

/// Read a float dataset and its shape (for tests and tools).
pub fn read_f64(path: &Path, name: &str) -> Result<(Vec<f64>, Vec<usize>)> {
    let e = |x: rust_hdf5::error::Hdf5Error| {
        Error::runtime(format!("{}: cannot read {name}: {x}", path.display()))
    };
    let f = H5File::open(path).map_err(e)?;
    let ds = f.dataset(name).map_err(e)?;
    let shape = ds.shape();
    Ok((ds.read_raw::<f64>().map_err(e)?, shape))
}

/// Read a root string attribute.
pub fn read_root_string(path: &Path, name: &str) -> Result<String> {
    let e = |x: rust_hdf5::error::Hdf5Error| {
        Error::runtime(format!(
            "{}: cannot read attribute {name}: {x}",
            path.display()
        ))
    };
    let f = H5File::open(path).map_err(e)?;
    f.attr_string(name).map_err(e)
}

/// An HDF5 file opened for reading by a tool that did not write it (`flicker
/// fit`). The caller has already read the file from disk, so a failure here is
/// bad content (exit 2: truncated, corrupt or not HDF5 after all), and a missing
/// object is `None`, for the caller to name.
pub struct Reader {
    f: H5File,
    file: String,
}

/// One line, whatever the crate's message holds.
fn one_line(e: &rust_hdf5::error::Hdf5Error) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

impl Reader {
    pub fn open(path: &Path) -> Result<Reader> {
        let file = path.display().to_string();
        match H5File::open(path) {
            Ok(f) => Ok(Reader { f, file }),
            Err(rust_hdf5::error::Hdf5Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::PermissionDenied
                ) =>
            {
                Err(Error::runtime(format!("{file}: cannot open: {e}")))
            }
            Err(e) => Err(Error::input(format!(
                "{file}: not a readable HDF5 file (truncated or corrupt?): {}",
                one_line(&e)
            ))),
        }
    }

    fn bad(&self, what: &str, e: rust_hdf5::error::Hdf5Error) -> Error {
        Error::input(format!(
            "{}: cannot read {what} (truncated or corrupt file?): {}",
            self.file,
            one_line(&e)
        ))
    }

    /// A numeric dataset converted to f64, with its shape; `None` if absent.
    pub fn dataset_f64(&self, name: &str) -> Result<Option<(Vec<f64>, Vec<usize>)>> {
        let ds = match self.f.dataset(name) {
            Ok(ds) => ds,
            Err(rust_hdf5::error::Hdf5Error::NotFound(_)) => return Ok(None),
            Err(e) => return Err(self.bad(name, e)),
        };
        let shape = ds.shape();
        let v = ds.read_numeric_as::<f64>().map_err(|e| self.bad(name, e))?;
        Ok(Some((v, shape)))
    }

    /// A variable-length string dataset; `None` if absent.
    pub fn dataset_strings(&self, name: &str) -> Result<Option<Vec<String>>> {
        let ds = match self.f.dataset(name) {
            Ok(ds) => ds,
            Err(rust_hdf5::error::Hdf5Error::NotFound(_)) => return Ok(None),
            Err(e) => return Err(self.bad(name, e)),
        };
        let v = ds.read_vlen_strings().map_err(|e| self.bad(name, e))?;
        Ok(Some(v))
    }

    /// An integer dataset; `None` if absent.
    pub fn dataset_u64(&self, name: &str) -> Result<Option<Vec<u64>>> {
        let ds = match self.f.dataset(name) {
            Ok(ds) => ds,
            Err(rust_hdf5::error::Hdf5Error::NotFound(_)) => return Ok(None),
            Err(e) => return Err(self.bad(name, e)),
        };
        Ok(Some(
            ds.read_numeric_as::<u64>().map_err(|e| self.bad(name, e))?,
        ))
    }

    /// An integer root attribute (its first element); `None` if absent.
    pub fn root_u64(&self, name: &str) -> Result<Option<u64>> {
        let a = match self.f.attr(name) {
            Ok(a) => a,
            Err(rust_hdf5::error::Hdf5Error::NotFound(_)) => return Ok(None),
            Err(e) => return Err(self.bad(&format!("attribute {name}"), e)),
        };
        let v = a
            .read_numeric_as::<u64>()
            .map_err(|e| self.bad(&format!("attribute {name}"), e))?;
        Ok(v.first().copied())
    }

    /// A numeric root attribute as f64 (its first element); `None` if absent.
    pub fn root_f64(&self, name: &str) -> Result<Option<f64>> {
        let a = match self.f.attr(name) {
            Ok(a) => a,
            Err(rust_hdf5::error::Hdf5Error::NotFound(_)) => return Ok(None),
            Err(e) => return Err(self.bad(&format!("attribute {name}"), e)),
        };
        let v = a
            .read_numeric_as::<f64>()
            .map_err(|e| self.bad(&format!("attribute {name}"), e))?;
        Ok(v.first().copied())
    }

    /// A root string attribute; `None` if absent or not a string.
    pub fn root_string(&self, name: &str) -> Option<String> {
        self.f.attr_string(name).ok()
    }

    /// A string attribute of a root group; `None` if absent or not a string.
    pub fn group_string(&self, group: &str, name: &str) -> Option<String> {
        let g = self.f.root_group().group(group).ok()?;
        g.attr(name).ok()?.read_string().ok()
    }

    /// Every group's datasets (as the bits of their values) and every attribute, in
    /// name order, skipping attributes named in `skip`: for comparing files bit for bit.
    pub fn fingerprint(&self, skip: &[&str]) -> Result<Vec<(String, String)>> {
        let mut out = Vec::new();
        let attr_text = |a: &rust_hdf5::H5Attribute| -> String {
            if let Ok(s) = a.read_string() {
                return s;
            }
            a.read_numeric_as::<f64>()
                .map(|v| {
                    v.iter()
                        .map(|x| format!("{:016x}", x.to_bits()))
                        .collect::<Vec<_>>()
                        .join(",")
                })
                .unwrap_or_else(|_| "?".into())
        };
        let mut names = self.f.attr_names().unwrap_or_default();
        names.sort();
        for n in names.into_iter().filter(|n| !skip.contains(&n.as_str())) {
            if let Ok(a) = self.f.attr(&n) {
                out.push((format!("@{n}"), attr_text(&a)));
            }
        }
        // Every group, nested ones (a section "a/b") included, in path order.
        let mut groups: Vec<(String, rust_hdf5::H5Group)> = Vec::new();
        let mut stack = vec![(String::new(), self.f.root_group())];
        while let Some((path, grp)) = stack.pop() {
            for name in grp.group_names().unwrap_or_default() {
                let child = if path.is_empty() {
                    name.clone()
                } else {
                    format!("{path}/{name}")
                };
                let sub = grp.group(&name).map_err(|e| self.bad(&child, e))?;
                stack.push((child, sub));
            }
            if !path.is_empty() {
                groups.push((path, grp));
            }
        }
        groups.sort_by(|a, b| a.0.cmp(&b.0));
        for (g, grp) in groups {
            let mut an = grp.attr_names().unwrap_or_default();
            an.sort();
            for n in an {
                if let Ok(a) = grp.attr(&n) {
                    out.push((format!("{g}@{n}"), attr_text(&a)));
                }
            }
            let mut ds = grp.dataset_names().unwrap_or_default();
            ds.sort();
            for d in ds {
                let name = format!("{g}/{d}");
                let bits = match self.dataset_u64(&name) {
                    Ok(Some(v)) => v
                        .iter()
                        .map(|x| format!("{x}"))
                        .collect::<Vec<_>>()
                        .join(","),
                    _ => match self.dataset_f64(&name)? {
                        Some((v, shape)) => format!(
                            "{shape:?}:{}",
                            v.iter()
                                .map(|x| format!("{:016x}", x.to_bits()))
                                .collect::<Vec<_>>()
                                .join(",")
                        ),
                        None => String::new(),
                    },
                };
                out.push((name, bits));
            }
        }
        Ok(out)
    }

    /// Names of the groups at the root.
    pub fn root_groups(&self) -> Vec<String> {
        self.f.root_group().group_names().unwrap_or_default()
    }
}
