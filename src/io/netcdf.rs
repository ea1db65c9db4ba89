//! NetCDF-3 (classic) files following the CF conventions (CF-1.8: `units`,
//! `long_name`, coordinate variables named after their dimension, `axis`,
//! `positive`), built in memory and written atomically, so that
//! `xarray.open_dataset` reads a run or a sweep table with its units. Also a
//! reader of what it wrote, for tests and tools. NetCDF-3 through the pure-Rust
//! `netcdf3` crate: no system library, the two-command set-up stays.

use super::{write_atomic, IoError};
use netcdf3::{DataSet, FileReader, FileWriter, Version};
use std::cell::RefCell;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::Path;
use std::rc::Rc;

/// The value a missing number is written as, declared as the variable's
/// `_FillValue` (NetCDF's default fill of doubles, `NC_FILL_DOUBLE`), so
/// xarray reads it as NaN. Not NaN itself: attributes must equal themselves.
pub const FILL: f64 = 9.969_209_968_386_869e36;

/// A variable's data.
#[derive(Debug, Clone, PartialEq)]
pub enum Data {
    F64(Vec<f64>),
    /// Booleans as 0/1 (16-bit: an 8-bit attribute of two values needs header
    /// padding that the `netcdf3` crate's reader refuses) with CF
    /// `flag_values`/`flag_meanings`.
    Flag(Vec<bool>),
    /// Text, one string per element of the first dimension, as a character
    /// array padded to the longest string (the second dimension).
    Text(Vec<String>),
}

#[derive(Debug, Clone)]
struct Variable {
    name: String,
    dims: Vec<String>,
    data: Data,
    attributes: Vec<(String, Attribute)>,
}

/// An attribute value.
#[derive(Debug, Clone, PartialEq)]
pub enum Attribute {
    Text(String),
    Number(f64),
    /// Small integers of a flag's own type (its CF `flag_values`).
    Shorts(Vec<i16>),
}

/// A NetCDF file under construction.
#[derive(Debug, Clone, Default)]
pub struct NetcdfFile {
    dims: Vec<(String, usize)>,
    vars: Vec<Variable>,
    global: Vec<(String, Attribute)>,
}

fn format_err(path: &Path, e: impl std::fmt::Debug) -> IoError {
    IoError::Format {
        path: path.display().to_string(),
        reason: format!("NetCDF: {e:?}"),
    }
}

/// CF spelling of a unit: `-` (dimensionless) is `1`.
pub fn cf_units(unit: &str) -> &str {
    if unit == "-" || unit.is_empty() {
        "1"
    } else {
        unit
    }
}

impl NetcdfFile {
    /// A file with CF global attributes: `Conventions`, `title`, `source`.
    pub fn new(title: &str) -> NetcdfFile {
        let mut f = NetcdfFile::default();
        f.global_text("Conventions", "CF-1.8");
        f.global_text("title", title);
        f.global_text(
            "source",
            &format!("saltation {}", env!("CARGO_PKG_VERSION")),
        );
        f
    }

    pub fn global_text(&mut self, name: &str, value: &str) {
        self.global
            .push((name.to_string(), Attribute::Text(value.to_string())));
    }

    pub fn global_number(&mut self, name: &str, value: f64) {
        self.global
            .push((name.to_string(), Attribute::Number(value)));
    }

    /// A dimension of `len` elements.
    pub fn dimension(&mut self, name: &str, len: usize) {
        self.dims.push((name.to_string(), len));
    }

    /// A coordinate variable: a dimension and the variable of the same name.
    /// `axis` is CF's (`Z`, `T`, or empty); heights get `positive = "up"`.
    pub fn coordinate(
        &mut self,
        name: &str,
        units: &str,
        long_name: &str,
        axis: &str,
        values: Vec<f64>,
    ) {
        self.dimension(name, values.len());
        let mut attributes = vec![
            ("units".to_string(), Attribute::Text(cf_units(units).into())),
            ("long_name".to_string(), Attribute::Text(long_name.into())),
        ];
        if !axis.is_empty() {
            attributes.push(("axis".into(), Attribute::Text(axis.into())));
        }
        if axis == "Z" {
            attributes.push(("positive".into(), Attribute::Text("up".into())));
        }
        self.vars.push(Variable {
            name: name.to_string(),
            dims: vec![name.to_string()],
            data: Data::F64(values),
            attributes,
        });
    }

    /// A variable over `dims` (none: a scalar) with its units and long name.
    pub fn variable(
        &mut self,
        name: &str,
        dims: &[&str],
        units: &str,
        long_name: &str,
        data: Data,
    ) {
        let mut attributes = vec![("long_name".to_string(), Attribute::Text(long_name.into()))];
        match &data {
            Data::F64(_) => {
                attributes.insert(0, ("units".into(), Attribute::Text(cf_units(units).into())));
                attributes.push(("_FillValue".into(), Attribute::Number(FILL)));
            }
            Data::Flag(_) => {
                attributes.push(("flag_values".into(), Attribute::Shorts(vec![0, 1])));
                attributes.push(("flag_meanings".into(), Attribute::Text("false true".into())));
            }
            // xarray decodes character arrays to str with this attribute.
            Data::Text(_) => attributes.push(("_Encoding".into(), Attribute::Text("utf-8".into()))),
        }
        self.vars.push(Variable {
            name: name.to_string(),
            dims: dims.iter().map(|d| d.to_string()).collect(),
            data,
            attributes,
        });
    }

    /// The file's bytes (NetCDF-3 classic). `path` names the file in errors.
    pub fn to_bytes(&self, path: &Path) -> Result<Vec<u8>, IoError> {
        let mut ds = DataSet::new();
        for (name, len) in &self.dims {
            ds.add_fixed_dim(name, *len)
                .map_err(|e| format_err(path, e))?;
        }
        let mut text_dims = Vec::new();
        for v in &self.vars {
            if let Data::Text(strings) = &v.data {
                let width = strings.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
                let dim = format!("{}_strlen", v.name);
                ds.add_fixed_dim(&dim, width)
                    .map_err(|e| format_err(path, e))?;
                text_dims.push((v.name.clone(), dim, width));
            }
        }
        for v in &self.vars {
            let dims: Vec<&str> = v.dims.iter().map(String::as_str).collect();
            match &v.data {
                Data::F64(_) => ds
                    .add_var_f64(&v.name, &dims)
                    .map_err(|e| format_err(path, e))?,
                Data::Flag(_) => ds
                    .add_var_i16(&v.name, &dims)
                    .map_err(|e| format_err(path, e))?,
                Data::Text(_) => {
                    let (_, dim, _) = text_dims
                        .iter()
                        .find(|(n, _, _)| *n == v.name)
                        .expect("text dim");
                    let mut d = dims.clone();
                    d.push(dim);
                    ds.add_var_u8(&v.name, &d)
                        .map_err(|e| format_err(path, e))?
                }
            }
            for (a, value) in &v.attributes {
                match value {
                    Attribute::Text(t) => ds.add_var_attr_string(&v.name, a, t),
                    Attribute::Number(x) => ds.add_var_attr_f64(&v.name, a, vec![*x]),
                    Attribute::Shorts(b) => ds.add_var_attr_i16(&v.name, a, b.clone()),
                }
                .map_err(|e| format_err(path, e))?;
            }
        }
        for (a, value) in &self.global {
            match value {
                Attribute::Text(t) => ds.add_global_attr_string(a, t),
                Attribute::Number(x) => ds.add_global_attr_f64(a, vec![*x]),
                Attribute::Shorts(b) => ds.add_global_attr_i16(a, b.clone()),
            }
            .map_err(|e| format_err(path, e))?;
        }
        let buffer = SharedBuffer::default();
        {
            let mut w =
                FileWriter::open_seek_write(&path.display().to_string(), Box::new(buffer.clone()))
                    .map_err(|e| format_err(path, e))?;
            w.set_def(&ds, Version::Classic, 0)
                .map_err(|e| format_err(path, e))?;
            for v in &self.vars {
                match &v.data {
                    Data::F64(x) => w.write_var_f64(&v.name, x),
                    Data::Flag(b) => {
                        let flags: Vec<i16> = b.iter().map(|&b| b as i16).collect();
                        w.write_var_i16(&v.name, &flags)
                    }
                    Data::Text(strings) => {
                        let (_, _, width) = text_dims
                            .iter()
                            .find(|(n, _, _)| *n == v.name)
                            .expect("text dim");
                        let mut chars = vec![0u8; strings.len() * width];
                        for (i, s) in strings.iter().enumerate() {
                            chars[i * width..i * width + s.len()].copy_from_slice(s.as_bytes());
                        }
                        w.write_var_u8(&v.name, &chars)
                    }
                }
                .map_err(|e| format_err(path, e))?;
            }
            w.close().map_err(|e| format_err(path, e))?;
        }
        let bytes = buffer.0.borrow().get_ref().clone();
        Ok(bytes)
    }

    /// Write the file atomically.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        write_atomic(path, &self.to_bytes(path)?)
    }
}

/// An in-memory file the writer can seek in, shared so its bytes can be taken
/// once the writer is closed.
#[derive(Debug, Clone, Default)]
struct SharedBuffer(Rc<RefCell<Cursor<Vec<u8>>>>);

impl Write for SharedBuffer {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for SharedBuffer {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(pos)
    }
}

/// Named attributes.
pub type Attributes = Vec<(String, Attribute)>;

/// What [`read`] gives back of a NetCDF file: every variable's data and
/// attributes, and the global attributes.
#[derive(Debug, Clone, Default)]
pub struct ReadBack {
    pub vars: Vec<(String, Data, Attributes)>,
    pub global: Vec<(String, Attribute)>,
}

impl ReadBack {
    /// A variable's data by name.
    pub fn data(&self, name: &str) -> Option<&Data> {
        self.vars
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, d, _)| d)
    }

    /// A variable's text attribute by name.
    pub fn attribute(&self, var: &str, name: &str) -> Option<&Attribute> {
        self.vars
            .iter()
            .find(|(n, _, _)| n == var)
            .and_then(|(_, _, a)| a.iter().find(|(k, _)| k == name).map(|(_, v)| v))
    }
}

/// Read back a file this module wrote (f64, flag and text variables).
pub fn read(path: &Path) -> Result<ReadBack, IoError> {
    let mut reader = FileReader::open(path).map_err(|e| format_err(path, e))?;
    let attr = |a: &netcdf3::Attribute| -> Attribute {
        if let Some(x) = a.get_f64() {
            Attribute::Number(x[0])
        } else if let Some(b) = a.get_i16() {
            Attribute::Shorts(b.to_vec())
        } else {
            Attribute::Text(a.get_as_string().unwrap_or_default())
        }
    };
    let ds = reader.data_set();
    let global = ds
        .get_global_attrs()
        .iter()
        .map(|a| (a.name().to_string(), attr(a)))
        .collect();
    type Described = (String, Attributes, usize);
    let described: Vec<Described> = ds
        .get_vars()
        .iter()
        .map(|v| {
            (
                v.name().to_string(),
                v.get_attrs()
                    .iter()
                    .map(|a| (a.name().to_string(), attr(a)))
                    .collect(),
                v.get_dims().last().map(|d| d.size()).unwrap_or(1).max(1),
            )
        })
        .collect();
    let mut out = ReadBack {
        global,
        ..ReadBack::default()
    };
    for (name, attributes, width) in described {
        let values = reader.read_var(&name).map_err(|e| format_err(path, e))?;
        let data = if let Some(x) = values.get_f64() {
            Data::F64(x.to_vec())
        } else if let Some(b) = values.get_i16() {
            Data::Flag(b.iter().map(|&b| b != 0).collect())
        } else if let Some(c) = values.get_u8() {
            Data::Text(
                c.chunks(width)
                    .map(|s| {
                        String::from_utf8_lossy(s)
                            .trim_end_matches('\0')
                            .to_string()
                    })
                    .collect(),
            )
        } else {
            continue;
        };
        out.vars.push((name, data, attributes));
    }
    Ok(out)
}
