//! Choosing the one scalar per point that nif models, from a file's named arrays: by name, by
//! vector component (`V:0`, `V:x`) or by magnitude (`V:mag`).

use std::path::Path;

use vtkio::model::IOBuffer;

use crate::{Error, Result};

/// A named point array of a file, borrowed.
#[derive(Clone, Copy, Debug)]
pub(super) struct Array<'a> {
    /// Its name.
    pub name: &'a str,
    /// Components per point.
    pub components: usize,
    /// The values, `components` per point.
    pub data: &'a IOBuffer,
}

/// Which scalar to take from an array.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Pick {
    /// One component.
    Component(usize),
    /// The Euclidean norm of all components.
    Magnitude,
}

/// A field choice: which array, which scalar of it, and what to call the result.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Choice {
    /// The array's name.
    pub array: String,
    /// The scalar taken from it.
    pub pick: Pick,
    /// The field's name in the dataset (`Temp`, `V:mag`, `V:0`).
    pub label: String,
    /// Whether no field was asked for.
    pub default: bool,
    /// Something to tell the user about the choice.
    pub warning: Option<String>,
}

/// How each array can be asked for, for messages: `Temp`, `V (3 components: V:mag, V:0..V:2)`.
pub(super) fn describe(arrays: &[Array<'_>]) -> Vec<String> {
    arrays
        .iter()
        .map(|a| match a.components {
            1 => a.name.to_owned(),
            n => format!(
                "{0} ({n} components: {0}:mag, {0}:0..{0}:{1})",
                a.name,
                n - 1
            ),
        })
        .collect()
}

/// Parses a component suffix: `mag`/`magnitude`, a number, or `x`/`y`/`z`.
fn parse_pick(suffix: &str) -> Option<Pick> {
    match suffix.to_ascii_lowercase().as_str() {
        "mag" | "magnitude" => Some(Pick::Magnitude),
        "x" => Some(Pick::Component(0)),
        "y" => Some(Pick::Component(1)),
        "z" => Some(Pick::Component(2)),
        s => s.parse().ok().map(Pick::Component),
    }
}

/// The label of a pick of array `name` with `components` components.
fn label(name: &str, components: usize, pick: Pick) -> String {
    match pick {
        Pick::Component(0) if components == 1 => name.to_owned(),
        Pick::Component(i) => format!("{name}:{i}"),
        Pick::Magnitude => format!("{name}:mag"),
    }
}

/// Chooses the field `spec` (or the first point array) among `point` arrays; `cell` names the
/// cell arrays, so that asking for one says it is cell data rather than "missing".
pub(super) fn choose(
    path: &Path,
    point: &[Array<'_>],
    cell: &[String],
    spec: Option<&str>,
) -> Result<Choice> {
    let Some(spec) = spec else {
        let Some(first) = point.first() else {
            return Err(Error::BadInput(if cell.is_empty() {
                format!("{}: the file has no point arrays", path.display())
            } else {
                format!(
                    "{}: the file has only cell data ({}); nif needs point data (convert it, \
                     e.g. with ParaView's Cell Data to Point Data filter)",
                    path.display(),
                    cell.join(", ")
                )
            }));
        };
        let mut choice = whole_array(first);
        choice.default = true;
        return Ok(choice);
    };
    // A name that exists as written wins, so names that contain ':' still work.
    if let Some(a) = point.iter().find(|a| a.name == spec) {
        return Ok(whole_array(a));
    }
    if let Some((base, suffix)) = spec.rsplit_once(':')
        && let Some(a) = point.iter().find(|a| a.name == base)
        && let Some(pick) = parse_pick(suffix)
    {
        if let Pick::Component(i) = pick
            && i >= a.components
        {
            return Err(Error::BadInput(format!(
                "{}: {base:?} has {} component(s); component {i} does not exist \
                 (use {base}:0..{base}:{} or {base}:mag)",
                path.display(),
                a.components,
                a.components - 1
            )));
        }
        return Ok(Choice {
            array: base.to_owned(),
            pick,
            label: label(base, a.components, pick),
            default: false,
            warning: None,
        });
    }
    let base = spec.rsplit_once(':').map_or(spec, |(b, _)| b);
    if cell.iter().any(|c| c == spec || c == base) {
        return Err(Error::BadInput(format!(
            "{}: {spec:?} is cell data; nif needs point data (convert it, e.g. with ParaView's \
             Cell Data to Point Data filter){}",
            path.display(),
            if point.is_empty() {
                String::new()
            } else {
                format!("; point arrays: {}", describe(point).join(", "))
            }
        )));
    }
    Err(Error::MissingField {
        path: path.to_path_buf(),
        field: spec.to_owned(),
        available: describe(point),
    })
}

/// The choice of a whole array: itself if scalar, its magnitude if a vector.
fn whole_array(a: &Array<'_>) -> Choice {
    if a.components == 1 {
        Choice {
            array: a.name.to_owned(),
            pick: Pick::Component(0),
            label: a.name.to_owned(),
            default: false,
            warning: None,
        }
    } else {
        Choice {
            array: a.name.to_owned(),
            pick: Pick::Magnitude,
            label: label(a.name, a.components, Pick::Magnitude),
            default: false,
            warning: Some(format!(
                "{0:?} has {1} components: using its magnitude {0}:mag (pick one with {0}:0..{0}:{2})",
                a.name,
                a.components,
                a.components - 1
            )),
        }
    }
}

/// Conversion of every numeric element type to `f64` (exact for all but 64-bit integers).
trait AsF64: Copy {
    fn as_f64(self) -> f64;
}

macro_rules! as_f64 {
    ($($t:ty),*) => {$(
        impl AsF64 for $t {
            fn as_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
as_f64!(u8, i8, u16, i16, u32, i32, u64, i64, f32, f64);

fn pick_from<T: AsF64>(data: &[T], components: usize, pick: Pick) -> Vec<f32> {
    match pick {
        Pick::Component(i) => data
            .chunks_exact(components)
            .map(|c| c[i].as_f64() as f32)
            .collect(),
        Pick::Magnitude => data
            .chunks_exact(components)
            .map(|c| c.iter().map(|x| x.as_f64().powi(2)).sum::<f64>().sqrt() as f32)
            .collect(),
    }
}

/// The whole buffer as `f32` (coordinates, or a one-component array).
pub(super) fn to_f32(path: &Path, what: &str, data: &IOBuffer) -> Result<Vec<f32>> {
    scalars(path, what, data, 1, Pick::Component(0), None)
}

/// The picked scalar of each of `n` points (`None`: as many as there are).
pub(super) fn scalars(
    path: &Path,
    name: &str,
    data: &IOBuffer,
    components: usize,
    pick: Pick,
    n: Option<usize>,
) -> Result<Vec<f32>> {
    let components = components.max(1);
    let len = data.len();
    let expected = n.map(|n| n * components);
    if expected.is_some_and(|e| e != len) || !len.is_multiple_of(components) {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            problem: format!(
                "array {name:?} holds {len} numbers, expected {} ({components} per point)",
                expected.map_or_else(|| format!("a multiple of {components}"), |e| e.to_string())
            ),
        });
    }
    Ok(match data {
        IOBuffer::Bit(_) => {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                problem: format!("array {name:?} is a bit array; nif reads numeric arrays"),
            });
        }
        IOBuffer::U8(v) => pick_from(v, components, pick),
        IOBuffer::I8(v) => pick_from(v, components, pick),
        IOBuffer::U16(v) => pick_from(v, components, pick),
        IOBuffer::I16(v) => pick_from(v, components, pick),
        IOBuffer::U32(v) => pick_from(v, components, pick),
        IOBuffer::I32(v) => pick_from(v, components, pick),
        IOBuffer::U64(v) => pick_from(v, components, pick),
        IOBuffer::I64(v) => pick_from(v, components, pick),
        IOBuffer::F32(v) => pick_from(v, components, pick),
        IOBuffer::F64(v) => pick_from(v, components, pick),
    })
}
