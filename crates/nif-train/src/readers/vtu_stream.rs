//! VTK XML UnstructuredGrid files whose arrays are appended raw (`<AppendedData
//! encoding="raw">`, what VTK and ParaView write by default), uncompressed or zlib-compressed,
//! read without holding the file: the XML header is parsed on its own, then each array nif needs
//! (points, the chosen point array, connectivity, offsets, types) is read from its offset and
//! converted as it streams past. Arrays nif does not use are never read.
//!
//! vtkio holds the whole file, a base64 copy of it (raw appended data is rewritten to inline
//! first, [`super::vtk_fixups`]) and every array decoded at its stored width (64-bit
//! connectivity) at once: about 1.4 kB per point of a tetrahedral mesh, ten times the mesh
//! itself. This reader's peak is the [`Dataset`] plus one block of the file.
//!
//! Anything else (inline arrays, base64 appended data, lz4 / lzma, other data set types) returns
//! `None`, and the vtkio reader takes the file as before.

use std::io::{Read, SeekFrom};
use std::path::Path;

use num_traits::FromPrimitive;
use quick_xml::events::{BytesStart, Event};
use vtkio::model::{CellType, IOBuffer};

use super::fields::{self, Array, Choice, Pick};
use super::vtk::CellTally;
use super::{ReadReport, ReadSeek, Source};
use crate::dataset::{Cells, Dataset};
use crate::{Error, Result};

/// How far into a file the `<AppendedData>` tag is looked for (the XML header before it: a few
/// kilobytes in a raw appended file; a file whose arrays are inline is left to vtkio after this
/// much, read once and dropped).
const MAX_HEADER: usize = 8 << 20;
/// Bytes read from the file at a time.
const CHUNK: usize = 1 << 20;

/// A DataArray's element type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "Int8" => Ty::I8,
            "UInt8" => Ty::U8,
            "Int16" => Ty::I16,
            "UInt16" => Ty::U16,
            "Int32" => Ty::I32,
            "UInt32" => Ty::U32,
            "Int64" => Ty::I64,
            "UInt64" => Ty::U64,
            "Float32" => Ty::F32,
            "Float64" => Ty::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::I64 | Ty::U64 | Ty::F64 => 8,
        }
    }
}

/// One `<DataArray>` of the header.
#[derive(Clone, Debug)]
struct ArrayDecl {
    name: String,
    ty: Ty,
    components: usize,
    /// Offset into the appended data.
    offset: u64,
}

/// One `<Piece>` of the header.
#[derive(Clone, Debug, Default)]
struct PieceDecl {
    points: usize,
    cells: usize,
    point_data: Vec<ArrayDecl>,
    cell_data: Vec<String>,
    coordinates: Option<ArrayDecl>,
    connectivity: Option<ArrayDecl>,
    offsets: Option<ArrayDecl>,
    types: Option<ArrayDecl>,
}

/// How the appended blocks are laid out.
#[derive(Clone, Copy, Debug)]
struct Layout {
    /// Block headers are UInt64 (else UInt32).
    wide: bool,
    big_endian: bool,
    /// zlib-compressed blocks (`vtkZLibDataCompressor`).
    zlib: bool,
}

/// Where a section's `<DataArray>`s go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Section {
    Other,
    PointData,
    CellData,
    Points,
    Cells,
}

/// Reads `src` if it is a raw-appended UnstructuredGrid this reader handles; `None` otherwise.
pub(super) fn read(
    src: Source<'_>,
    field: Option<&str>,
    report: &mut ReadReport,
) -> Result<Option<Dataset>> {
    let path = src.path();
    let file_len = src.len()?;
    let mut r = src.seekable()?;
    let Some((head, data_start)) = find_header(&mut *r).map_err(|e| io(path, e))? else {
        return Ok(None);
    };
    let Some((layout, pieces)) = parse_header(&head) else {
        return Ok(None);
    };
    drop(head);
    let file = File {
        path,
        len: file_len,
        data_start,
        layout,
    };
    // What the dataset will take, from the declared sizes, before any of it is read.
    let mut nodes = 0u64;
    for piece in &pieces {
        if let Some(conn) = &piece.connectivity {
            nodes = nodes.saturating_add(file.declared_len(&mut *r, conn)? as u64);
        }
    }
    let total_points = pieces
        .iter()
        .fold(0u64, |a, p| a.saturating_add(p.points as u64));
    crate::memory::ensure(
        path,
        crate::memory::MESH_POINT
            .saturating_mul(total_points)
            .saturating_add(crate::memory::CELL_NODE.saturating_mul(nodes)),
        &format!("reading this mesh ({total_points} points, {nodes} cell nodes)"),
    )?;

    // The field is chosen from the first piece's point arrays, as the vtkio reader does.
    let first = &pieces[0];
    // A field held as cell data is averaged to the points by the vtkio reader
    // (`cell_data`), which reads the whole file: this reader declines it.
    let is_point = |n: &str| first.point_data.iter().any(|a| a.name == n);
    let cell_field = match field {
        None => first.point_data.is_empty() && !first.cell_data.is_empty(),
        Some(s) => {
            let base = s.rsplit_once(':').map_or(s, |(b, _)| b);
            !is_point(s) && !is_point(base) && first.cell_data.iter().any(|c| c == s || c == base)
        }
    };
    if cell_field {
        return Ok(None);
    }
    let empty = IOBuffer::F32(Vec::new());
    let listed: Vec<Array<'_>> = first
        .point_data
        .iter()
        .map(|a| Array {
            name: &a.name,
            components: a.components,
            data: &empty,
        })
        .collect();
    let choice = fields::choose(path, &listed, &first.cell_data, field)?;
    report.point_arrays = fields::describe(&listed);
    report.field_was_default = choice.default;
    if let Some(w) = &choice.warning {
        report.warnings.push(w.clone());
    }

    let total_points: usize = pieces.iter().map(|p| p.points).sum();
    let mut points: Vec<[f32; 3]> = Vec::with_capacity(file.cap(total_points, 3));
    let mut values: Vec<f32> = Vec::with_capacity(file.cap(total_points, 1));
    let mut lists = CellLists::default();
    let mut connectivity: Vec<u32> = Vec::new();
    for piece in &pieces {
        let base = points.len();
        let conn_base = connectivity.len();
        let (Some(coords), Some(conn), Some(offs), Some(types)) = (
            &piece.coordinates,
            &piece.connectivity,
            &piece.offsets,
            &piece.types,
        ) else {
            return Err(file.bad("a piece lacks its Points or one of its Cells arrays".into()));
        };
        // In the order VTK writes them: point data, points, cells.
        let Some(array) = piece.point_data.iter().find(|a| a.name == choice.array) else {
            return Err(file.bad(format!("array {:?} missing from a piece", choice.array)));
        };
        read_values(&file, &mut *r, array, &choice, piece.points, &mut values)?;
        read_points(&file, &mut *r, coords, piece.points, &mut points)?;
        let conn_len = file.declared_len(&mut *r, conn)?;
        // Reserved up front: growing by doubling would leave up to twice the lists' bytes.
        connectivity.reserve(file.cap(conn_len, 1));
        file.stream(&mut *r, types, piece.cells, "types", &mut |x| {
            let code = index(x).and_then(|t| u8::try_from(t).ok());
            lists.push_type(code.ok_or_else(|| file.bad(format!("{x} is not a VTK cell type")))?);
            Ok(())
        })?;
        // VTK stores each cell's end; some writers add a leading 0.
        let listed = file.declared_len(&mut *r, offs)?;
        let leading = listed == piece.cells + 1 && piece.cells > 0;
        let mut skip = leading;
        let mut last = 0usize;
        let count = if leading { listed } else { piece.cells };
        file.stream(&mut *r, offs, count, "offsets", &mut |x| {
            if std::mem::take(&mut skip) {
                return if x == 0.0 {
                    Ok(())
                } else {
                    Err(file.bad(format!("{} cell offsets for {} cells", listed, piece.cells)))
                };
            }
            let e = index(x)
                .filter(|&e| e >= last && e <= conn_len)
                .ok_or_else(|| {
                    file.bad(format!(
                        "cell offset {x} out of order or past the connectivity ({conn_len})"
                    ))
                })?;
            last = e;
            lists.push_end(conn_base + e);
            Ok(())
        })?;
        let n = piece.points;
        let mut i = 0usize;
        file.stream(&mut *r, conn, conn_len, "connectivity", &mut |x| {
            let v = index(x).filter(|&v| v < n).ok_or_else(|| {
                file.bad(format!(
                    "connectivity entry {i} is point {x}, but the piece has {n} points"
                ))
            })?;
            let v = u32::try_from(base + v).map_err(|_| {
                Error::BadInput(format!("{}: more than 2³² points", path.display()))
            })?;
            connectivity.push(v);
            i += 1;
            Ok(())
        })?;
        if last != conn_len && piece.cells > 0 {
            return Err(file.bad(format!(
                "the cell offsets end at {last}, but the connectivity holds {conn_len} entries"
            )));
        }
    }
    let cells = keep_cells(path, lists, connectivity, report)?;
    Ok(Some(super::vtk::mesh_dataset(
        path,
        points,
        values,
        cells,
        choice.label,
        report,
    )))
}

/// A number that must be a non-negative integer index.
fn index(x: f64) -> Option<usize> {
    (x >= 0.0 && x.fract() == 0.0 && x < 2f64.powi(53)).then_some(x as usize)
}

/// The cell types and ends as they are read. While every cell is of one kind that nif keeps,
/// each `nodes` long (a tetrahedral or hexahedral mesh), neither list is stored: only checked.
#[derive(Debug, Default)]
enum CellLists {
    /// No cell yet.
    #[default]
    Empty,
    /// `cells` cells of VTK type `code`, `nodes` each; the first `ended` ends were read and were
    /// multiples of `nodes`.
    Uniform {
        code: u8,
        nodes: usize,
        cells: usize,
        ended: usize,
    },
    /// Each cell's type, and the ends read so far after a leading 0.
    Listed { types: Vec<u8>, ends: Vec<usize> },
}

impl CellLists {
    fn push_type(&mut self, code: u8) {
        match self {
            Self::Uniform { code: c, cells, .. } if *c == code => *cells += 1,
            Self::Empty => {
                *self = match uniform_nodes(code) {
                    Some(nodes) => Self::Uniform {
                        code,
                        nodes,
                        cells: 1,
                        ended: 0,
                    },
                    None => Self::Listed {
                        types: vec![code],
                        ends: vec![0],
                    },
                }
            }
            Self::Uniform { .. } => {
                self.list();
                self.push_type(code);
            }
            Self::Listed { types, .. } => types.push(code),
        }
    }

    fn push_end(&mut self, end: usize) {
        match self {
            Self::Uniform { nodes, ended, .. } if end == (*ended + 1) * *nodes => *ended += 1,
            Self::Uniform { .. } | Self::Empty => {
                self.list();
                self.push_end(end);
            }
            Self::Listed { ends, .. } => ends.push(end),
        }
    }

    /// Switches to stored lists.
    fn list(&mut self) {
        *self = match std::mem::take(self) {
            Self::Uniform {
                code,
                nodes,
                cells,
                ended,
            } => Self::Listed {
                types: vec![code; cells],
                ends: (0..=ended).map(|i| i * nodes).collect(),
            },
            Self::Empty => Self::Listed {
                types: Vec::new(),
                ends: vec![0],
            },
            listed => listed,
        };
    }
}

/// The node count of a VTK cell type nif keeps as it is (or a voxel), else `None`.
fn uniform_nodes(code: u8) -> Option<usize> {
    match super::vtk::cell_use(CellType::from_u8(code)?) {
        super::vtk::CellUse::Keep(kind) => Some(kind.nodes()),
        super::vtk::CellUse::Voxel => Some(8),
        _ => None,
    }
}

/// Keeps the 3-D cells. One kind: the connectivity as read is the cells (voxels reordered in
/// place). Mixed: the lists are compacted in place (what is written never passes what is read),
/// so no second copy exists.
fn keep_cells(
    path: &Path,
    lists: CellLists,
    mut connectivity: Vec<u32>,
    report: &mut ReadReport,
) -> Result<Cells> {
    let mut tally = CellTally::default();
    let cells = match lists {
        CellLists::Empty => Cells::default(),
        CellLists::Uniform {
            code, nodes, cells, ..
        } => {
            let t = CellType::from_u8(code).ok_or_else(|| bad(path, "unknown cell type"))?;
            let mut kind = None;
            for c in 0..cells {
                let span = c * nodes..(c + 1) * nodes;
                let ids = connectivity[span.clone()].iter().map(|&v| u64::from(v));
                if let Some((k, ids)) = tally.accept(path, c, t, ids, usize::MAX, 0)? {
                    connectivity[span].copy_from_slice(&ids[..nodes]);
                    kind = Some(k);
                }
            }
            match kind {
                Some(kind) => Cells::uniform(kind, connectivity),
                None => Some(Cells::default()),
            }
            .ok_or_else(|| bad(path, "the connectivity does not match the cells"))?
        }
        CellLists::Listed {
            types,
            ends: mut offsets,
        } => {
            let mut kinds = Vec::with_capacity(types.len());
            let mut written = 0usize;
            // Cell c's start: its predecessor's end as read (that slot may be rewritten already).
            let mut start = 0usize;
            for (c, &code) in types.iter().enumerate() {
                let end = offsets[c + 1];
                let nodes = connectivity[start..end].iter().map(|&v| u64::from(v));
                let accepted = match CellType::from_u8(code) {
                    Some(t) => tally.accept(path, c, t, nodes, usize::MAX, 0)?,
                    None => {
                        tally.unknown(code);
                        None
                    }
                };
                if let Some((kind, ids)) = accepted {
                    let k = kind.nodes();
                    connectivity[written..written + k].copy_from_slice(&ids[..k]);
                    written += k;
                    kinds.push(kind);
                    offsets[kinds.len()] = written;
                }
                start = end;
            }
            drop(types);
            offsets.truncate(kinds.len() + 1);
            connectivity.truncate(written);
            connectivity.shrink_to_fit();
            Cells::from_lists(kinds, offsets, connectivity)
                .ok_or_else(|| bad(path, "the cell lists disagree"))?
        }
    };
    tally.finish(path, report)?;
    Ok(cells)
}

fn bad(path: &Path, problem: &str) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        problem: problem.to_owned(),
    }
}

fn read_points(
    file: &File<'_>,
    r: &mut dyn ReadSeek,
    a: &ArrayDecl,
    n: usize,
    out: &mut Vec<[f32; 3]>,
) -> Result<()> {
    let mut xyz = [0f32; 3];
    let mut k = 0;
    file.stream(r, a, 3 * n, "Points", &mut |x| {
        xyz[k] = x as f32;
        k += 1;
        if k == 3 {
            out.push(xyz);
            k = 0;
        }
        Ok(())
    })
}

fn read_values(
    file: &File<'_>,
    r: &mut dyn ReadSeek,
    a: &ArrayDecl,
    choice: &Choice,
    n: usize,
    out: &mut Vec<f32>,
) -> Result<()> {
    let c = a.components.max(1);
    let mut k = 0;
    let mut acc = 0f64;
    // The same arithmetic as `fields::scalars`: a component as f64 then f32, or the f64 norm.
    file.stream(r, a, c * n, &a.name, &mut |x| {
        match choice.pick {
            Pick::Component(i) if i == k => acc = x,
            Pick::Component(_) => {}
            Pick::Magnitude => acc += x.powi(2),
        }
        k += 1;
        if k == c {
            out.push(match choice.pick {
                Pick::Component(_) => acc as f32,
                Pick::Magnitude => acc.sqrt() as f32,
            });
            k = 0;
            acc = 0.0;
        }
        Ok(())
    })
}

fn io(path: &Path, source: std::io::Error) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        error: source,
    }
}

/// The bytes before `<AppendedData encoding="raw">`, and where its data begins (after the `_`).
fn find_header(r: &mut dyn ReadSeek) -> std::io::Result<Option<(Vec<u8>, u64)>> {
    const TAG: &[u8] = b"<AppendedData";
    let mut head = Vec::new();
    let mut buf = vec![0u8; 64 << 10];
    let mut tag_start = None;
    while head.len() < MAX_HEADER {
        let got = r.read(&mut buf)?;
        if got == 0 {
            break;
        }
        let from = head.len().saturating_sub(TAG.len());
        head.extend_from_slice(&buf[..got]);
        if let Some(p) = find(&head[from..], TAG) {
            tag_start = Some(from + p);
            break;
        }
    }
    let Some(tag_start) = tag_start else {
        return Ok(None);
    };
    // Markup hidden in the prolog (or comments among the elements) would make the text search
    // above disagree with the XML parser: vtkio's path refuses such a file, with the reason.
    if super::vtk_fixups::markup_start(&head[..tag_start]).is_err() {
        return Ok(None);
    }
    // The tag, its '>' and the '_' marker are within a few hundred bytes.
    while head.len() < tag_start + 4096 {
        let got = r.read(&mut buf)?;
        if got == 0 {
            break;
        }
        head.extend_from_slice(&buf[..got]);
    }
    let Some(tag_len) = find(&head[tag_start..], b">") else {
        return Ok(None);
    };
    let tag = String::from_utf8_lossy(&head[tag_start..tag_start + tag_len]);
    if !tag.contains("encoding=\"raw\"") && !tag.contains("encoding='raw'") {
        return Ok(None);
    }
    let mut at = tag_start + tag_len + 1;
    while head.get(at).is_some_and(u8::is_ascii_whitespace) {
        at += 1;
    }
    if head.get(at) != Some(&b'_') {
        return Ok(None);
    }
    head.truncate(tag_start);
    Ok(Some((head, at as u64 + 1)))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn attr(e: &BytesStart<'_>, name: &[u8]) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == name)
        .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
}

/// The file's layout and pieces, or `None` when this reader does not handle it (then vtkio
/// reads it, and says what is wrong if anything is).
fn parse_header(head: &[u8]) -> Option<(Layout, Vec<PieceDecl>)> {
    let mut reader = quick_xml::Reader::from_reader(head);
    let mut buf = Vec::new();
    let mut layout = None;
    let mut pieces: Vec<PieceDecl> = Vec::new();
    let mut section = Section::Other;
    let mut in_piece = false;
    loop {
        let event = reader.read_event_into(&mut buf).ok()?;
        match event {
            Event::Eof => break,
            Event::Start(ref e) | Event::Empty(ref e) => {
                let empty = matches!(event, Event::Empty(_));
                match e.name().as_ref() {
                    b"VTKFile" => {
                        if attr(e, b"type").as_deref() != Some("UnstructuredGrid") {
                            return None;
                        }
                        let wide = match attr(e, b"header_type").as_deref() {
                            None | Some("UInt32") => false,
                            Some("UInt64") => true,
                            Some(_) => return None,
                        };
                        let zlib = match attr(e, b"compressor").as_deref().map(str::trim) {
                            None | Some("") => false,
                            Some("vtkZLibDataCompressor") => true,
                            Some(_) => return None,
                        };
                        let big_endian = match attr(e, b"byte_order").as_deref() {
                            None | Some("LittleEndian") => false,
                            Some("BigEndian") => true,
                            Some(_) => return None,
                        };
                        layout = Some(Layout {
                            wide,
                            big_endian,
                            zlib,
                        });
                    }
                    b"Piece" => {
                        // Parallel files name their pieces' files: vtkio reads those.
                        attr(e, b"Source").is_none().then_some(())?;
                        pieces.push(PieceDecl {
                            points: attr(e, b"NumberOfPoints")?.trim().parse().ok()?,
                            cells: attr(e, b"NumberOfCells")?.trim().parse().ok()?,
                            ..PieceDecl::default()
                        });
                        in_piece = !empty;
                    }
                    b"PointData" if in_piece && !empty => section = Section::PointData,
                    b"CellData" if in_piece && !empty => section = Section::CellData,
                    b"Points" if in_piece && !empty => section = Section::Points,
                    b"Cells" if in_piece && !empty => section = Section::Cells,
                    b"DataArray" if in_piece => {
                        let piece = pieces.last_mut()?;
                        let name = attr(e, b"Name").unwrap_or_default();
                        if section == Section::CellData {
                            piece.cell_data.push(name);
                        } else if section != Section::Other {
                            let decl = array_decl(e, name);
                            match section {
                                Section::PointData => piece.point_data.push(decl?),
                                Section::Points => piece.coordinates = Some(decl?),
                                Section::Cells => match decl.as_ref()?.name.as_str() {
                                    "connectivity" => piece.connectivity = decl,
                                    "offsets" => piece.offsets = decl,
                                    "types" => piece.types = decl,
                                    _ => {}
                                },
                                _ => {}
                            }
                        }
                    }
                    _ => {}
                }
            }
            Event::End(ref e) => match e.name().as_ref() {
                b"Piece" => in_piece = false,
                b"PointData" | b"CellData" | b"Points" | b"Cells" => section = Section::Other,
                _ => {}
            },
            _ => {}
        }
        buf.clear();
    }
    let layout = layout?;
    (!pieces.is_empty()).then_some((layout, pieces))
}

/// A DataArray stored in the appended section, or `None` (inline, or a type this reader does not
/// decode).
fn array_decl(e: &BytesStart<'_>, name: String) -> Option<ArrayDecl> {
    if attr(e, b"format").as_deref() != Some("appended") {
        return None;
    }
    Some(ArrayDecl {
        name,
        ty: Ty::parse(&attr(e, b"type")?)?,
        components: match attr(e, b"NumberOfComponents") {
            None => 1,
            Some(c) => c.trim().parse().ok().filter(|&c| c > 0)?,
        },
        offset: attr(e, b"offset")?.trim().parse().ok()?,
    })
}

/// A zlib-compressed array's block size and the compressed size of each block.
type ZlibBlocks = (u64, Vec<u64>);

/// The file being read: where its appended data starts, and how it is laid out.
struct File<'a> {
    path: &'a Path,
    len: u64,
    data_start: u64,
    layout: Layout,
}

impl File<'_> {
    fn bad(&self, problem: String) -> Error {
        Error::Parse {
            path: self.path.to_path_buf(),
            problem,
        }
    }

    /// A capacity for `count` items of `per` numbers: what is declared, but never more than the
    /// file could hold at one byte a number (so a header cannot make it allocate).
    fn cap(&self, count: usize, per: usize) -> usize {
        count.min(usize::try_from(self.len).unwrap_or(usize::MAX) / per.max(1))
    }

    fn header(&self, r: &mut dyn ReadSeek) -> Result<u64> {
        let mut b = [0u8; 8];
        let n = if self.layout.wide { 8 } else { 4 };
        r.read_exact(&mut b[..n])
            .map_err(|_| self.bad("the appended data ends inside a block header".into()))?;
        Ok(match (self.layout.wide, self.layout.big_endian) {
            (true, false) => u64::from_le_bytes(b),
            (true, true) => u64::from_be_bytes(b),
            (false, false) => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            (false, true) => u64::from(u32::from_be_bytes([b[0], b[1], b[2], b[3]])),
        })
    }

    fn seek(&self, r: &mut dyn ReadSeek, a: &ArrayDecl) -> Result<()> {
        let at = self
            .data_start
            .checked_add(a.offset)
            .filter(|&at| at < self.len)
            .ok_or_else(|| {
                self.bad(format!(
                    "array {:?}'s offset {} is past the end of the file",
                    a.name, a.offset
                ))
            })?;
        r.seek(SeekFrom::Start(at)).map_err(|e| io(self.path, e))?;
        Ok(())
    }

    /// The (uncompressed) byte count and, for zlib, the compressed block sizes, of the array at
    /// the reader's position; checked against what the file can hold.
    fn sizes(&self, r: &mut dyn ReadSeek) -> Result<(u64, Option<ZlibBlocks>)> {
        if !self.layout.zlib {
            let n = self.header(r)?;
            return Ok((n, None));
        }
        let blocks = self.header(r)?;
        let block = self.header(r)?;
        let last = self.header(r)?;
        let hdr = if self.layout.wide { 8 } else { 4 };
        if blocks > self.len / hdr {
            return Err(self.bad(format!(
                "a compressed array declares {blocks} blocks, more than the file holds"
            )));
        }
        let mut sizes = Vec::with_capacity(blocks as usize);
        for _ in 0..blocks {
            sizes.push(self.header(r)?);
        }
        let total = match blocks {
            0 => 0,
            b => block
                .checked_mul(b - 1)
                .and_then(|t| t.checked_add(if last == 0 { block } else { last }))
                .ok_or_else(|| self.bad("a compressed array's size overflows".into()))?,
        };
        Ok((total, Some((block, sizes))))
    }

    /// The number of values the array holds, read from its block header.
    fn declared_len(&self, r: &mut dyn ReadSeek, a: &ArrayDecl) -> Result<usize> {
        self.seek(r, a)?;
        let (bytes, _) = self.sizes(r)?;
        Ok((bytes / a.ty.size() as u64) as usize)
    }

    /// Streams the `count` numbers of array `a` into `sink`, converted to f64 (exact for every
    /// type but 64-bit integers beyond 2⁵³, which no index or count reaches).
    fn stream(
        &self,
        r: &mut dyn ReadSeek,
        a: &ArrayDecl,
        count: usize,
        what: &str,
        sink: &mut dyn FnMut(f64) -> Result<()>,
    ) -> Result<()> {
        self.seek(r, a)?;
        let (bytes, zlib) = self.sizes(r)?;
        let size = a.ty.size() as u64;
        if bytes % size != 0 || bytes / size != count as u64 {
            return Err(self.bad(format!(
                "array {what:?} declares {bytes} bytes ({} numbers), expected {count} numbers",
                bytes / size
            )));
        }
        let mut decoder = Decoder {
            ty: a.ty,
            big_endian: self.layout.big_endian,
            carry: Vec::new(),
        };
        let truncated = || {
            self.bad(format!(
                "array {what:?} is cut short by the end of the file"
            ))
        };
        match zlib {
            None => {
                let here = r.stream_position().map_err(|e| io(self.path, e))?;
                if here.saturating_add(bytes) > self.len {
                    return Err(truncated());
                }
                let mut buf = vec![0u8; CHUNK.min(bytes as usize)];
                let mut left = bytes as usize;
                while left > 0 {
                    let n = left.min(buf.len());
                    r.read_exact(&mut buf[..n]).map_err(|_| truncated())?;
                    decoder.feed(&buf[..n], sink)?;
                    left -= n;
                }
            }
            Some((block, sizes)) => {
                let mut compressed = Vec::new();
                let mut plain = Vec::new();
                let mut left = bytes;
                let here = r.stream_position().map_err(|e| io(self.path, e))?;
                if sizes.iter().fold(here, |a, &s| a.saturating_add(s)) > self.len {
                    return Err(truncated());
                }
                for &nc in &sizes {
                    let want = left.min(block);
                    compressed.resize(nc as usize, 0);
                    r.read_exact(&mut compressed).map_err(|_| truncated())?;
                    plain.clear();
                    let got = flate2::read::ZlibDecoder::new(&compressed[..])
                        .take(want + 1)
                        .read_to_end(&mut plain);
                    if got.is_err() || plain.len() as u64 != want {
                        return Err(self.bad(format!(
                            "array {what:?}: a zlib block does not decompress to its {want} bytes"
                        )));
                    }
                    decoder.feed(&plain, sink)?;
                    left -= want;
                }
            }
        }
        Ok(())
    }
}

/// Converts a stream of bytes to numbers; an element split across two feeds is carried over.
struct Decoder {
    ty: Ty,
    big_endian: bool,
    carry: Vec<u8>,
}

macro_rules! decode {
    ($bytes:expr, $big:expr, $sink:expr, $t:ty) => {{
        const N: usize = std::mem::size_of::<$t>();
        for c in $bytes.chunks_exact(N) {
            let b: [u8; N] = c.try_into().unwrap_or([0; N]);
            let v = if $big {
                <$t>::from_be_bytes(b)
            } else {
                <$t>::from_le_bytes(b)
            };
            $sink(v as f64)?;
        }
    }};
}

impl Decoder {
    fn feed(&mut self, mut bytes: &[u8], sink: &mut dyn FnMut(f64) -> Result<()>) -> Result<()> {
        let size = self.ty.size();
        if !self.carry.is_empty() {
            let take = (size - self.carry.len()).min(bytes.len());
            self.carry.extend_from_slice(&bytes[..take]);
            bytes = &bytes[take..];
            if self.carry.len() < size {
                return Ok(());
            }
            let one = std::mem::take(&mut self.carry);
            self.whole(&one, sink)?;
        }
        let whole = bytes.len() / size * size;
        self.whole(&bytes[..whole], sink)?;
        self.carry.extend_from_slice(&bytes[whole..]);
        Ok(())
    }

    fn whole(&self, bytes: &[u8], sink: &mut dyn FnMut(f64) -> Result<()>) -> Result<()> {
        let big = self.big_endian;
        match self.ty {
            Ty::I8 => decode!(bytes, big, sink, i8),
            Ty::U8 => decode!(bytes, big, sink, u8),
            Ty::I16 => decode!(bytes, big, sink, i16),
            Ty::U16 => decode!(bytes, big, sink, u16),
            Ty::I32 => decode!(bytes, big, sink, i32),
            Ty::U32 => decode!(bytes, big, sink, u32),
            Ty::I64 => decode!(bytes, big, sink, i64),
            Ty::U64 => decode!(bytes, big, sink, u64),
            Ty::F32 => decode!(bytes, big, sink, f32),
            Ty::F64 => decode!(bytes, big, sink, f64),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_split_across_blocks_are_carried_over() {
        let values: Vec<f64> = (0..40).map(|i| f64::from(i) * 1.5 - 7.0).collect();
        for (ty, bytes) in [
            (
                Ty::F64,
                values
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect::<Vec<u8>>(),
            ),
            (
                Ty::I32,
                values
                    .iter()
                    .flat_map(|v| (*v as i32).to_le_bytes())
                    .collect(),
            ),
            (
                Ty::F32,
                values
                    .iter()
                    .flat_map(|v| (*v as f32).to_le_bytes())
                    .collect(),
            ),
        ] {
            for split in [1, 3, 5, 7, 13] {
                let mut d = Decoder {
                    ty,
                    big_endian: false,
                    carry: Vec::new(),
                };
                let mut got = Vec::new();
                for part in bytes.chunks(split) {
                    d.feed(part, &mut |x| {
                        got.push(x);
                        Ok(())
                    })
                    .unwrap();
                }
                let want: Vec<f64> = match ty {
                    Ty::I32 => values.iter().map(|v| f64::from(*v as i32)).collect(),
                    _ => values.clone(),
                };
                assert_eq!(got, want, "{ty:?} in pieces of {split}");
                assert!(d.carry.is_empty());
            }
        }
    }
}
