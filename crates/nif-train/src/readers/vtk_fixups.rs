//! Two VTK XML encodings that vtkio 0.7.0-rc2 does not decode, rewritten into ones it does
//! before it parses the file:
//!
//! 1. **Raw appended data** (`<AppendedData encoding="raw">`, what ParaView and VTK write by
//!    default): vtkio only decodes base64 appended data (its raw decoder sits behind a feature the
//!    crate does not define). A raw block has the layout of an inline binary array before base64
//!    (a byte-count header, or for compressed data the header `[nb][nu][np][nc_1..nc_nb]`, then
//!    the bytes), so each appended array is cut out at its `offset`, base64-encoded as VTK encodes
//!    inline arrays (header and compressed blocks separately when compressed), and moved into its
//!    `<DataArray>` with `format="binary"`.
//! 2. **Compressed arrays whose size is a whole number of blocks**: VTK then writes `np = 0`
//!    ("no partial last block"), but vtkio sizes its output `nu·(nb − 1) + np` and comes up one
//!    block short (and drops the array without a word). Every 64³ / 128³ / 256³ float grid written
//!    with zlib hits this. The header is patched to `np = nu`, which means the same thing and
//!    which vtkio reads right.

use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;

/// Where the markup of a VTK XML file begins: after a byte-order mark and the XML declaration,
/// processing instructions, comments and DOCTYPE before the root element. These readers find
/// elements by searching the text, as the XML parser does not, so a file that hides markup in
/// its prolog (a fuzz crash: an `<AppendedData>` inside the declaration's text, which the text
/// search took for the real one while vtkio read the real one, unchecked) or that holds
/// comments or processing instructions among the elements is refused; VTK writes neither.
pub(super) fn markup_start(xml: &[u8]) -> Result<usize, String> {
    let mut at = if xml.starts_with(&[0xEF, 0xBB, 0xBF]) {
        3
    } else {
        0
    };
    loop {
        while xml.get(at).is_some_and(u8::is_ascii_whitespace) {
            at += 1;
        }
        let rest = &xml[at..];
        let close: &[u8] = if rest.starts_with(b"<?") {
            b"?>"
        } else if rest.starts_with(b"<!--") {
            b"-->"
        } else if rest.starts_with(b"<!") {
            b">"
        } else {
            break;
        };
        at = find(xml, close, at + 2).ok_or("an unterminated XML declaration or comment")?
            + close.len();
    }
    let hidden = |tag: &[u8]| find(&xml[..at], tag, 0).is_some();
    if [&b"<VTKFile"[..], b"<DataArray", b"<AppendedData", b"<Piece"]
        .iter()
        .any(|t| hidden(t))
    {
        return Err(
            "VTK elements inside the XML declaration or a comment before the root \
                    element: not a file VTK wrote"
                .into(),
        );
    }
    if find(xml, b"<!--", at).is_some() || find(xml, b"<?", at).is_some() {
        return Err(
            "comments or processing instructions among the VTK elements are not read \
                    (VTK writes none)"
                .into(),
        );
    }
    Ok(at)
}

/// The file rewritten so that vtkio reads it, or `None` when it needs no change.
pub(super) fn fix(bytes: &[u8]) -> Result<Option<Vec<u8>>, String> {
    // The markup's start, checked on the part before the appended data (which is not text).
    let first_appended = find(bytes, b"<AppendedData", 0).unwrap_or(bytes.len());
    let body = markup_start(&bytes[..first_appended])?;
    let appended = match find(bytes, b"<AppendedData", body) {
        None => None,
        Some(tag_start) => {
            let tag_end = find(bytes, b">", tag_start).ok_or("unterminated <AppendedData> tag")?;
            let tag = std::str::from_utf8(&bytes[tag_start..tag_end])
                .map_err(|_| "the <AppendedData> tag is not UTF-8")?;
            let raw = attr(tag, "encoding").as_deref() == Some("raw");
            // The data starts after the '_' that follows the tag (VTK's marker).
            let mut start = tag_end + 1;
            while bytes.get(start).is_some_and(u8::is_ascii_whitespace) {
                start += 1;
            }
            if bytes.get(start) != Some(&b'_') {
                return Err("appended data does not start with '_'".into());
            }
            Some(Appended {
                tag_start,
                data_start: start + 1,
                raw,
            })
        }
    };
    let xml_end = appended.as_ref().map_or(bytes.len(), |a| a.tag_start);
    let Ok(xml) = std::str::from_utf8(&bytes[..xml_end]) else {
        // vtkio still parses a VTK XML file with stray non-UTF-8 bytes, and then allocates what
        // its headers declare, unchecked (a fuzz crash): such a file is refused here.
        if bytes[..xml_end].windows(8).any(|w| w == b"<VTKFile") {
            return Err("the XML part of this VTK file is not UTF-8 text".into());
        }
        return Ok(None); // not text: let vtkio say what is wrong
    };
    let Some(vtk_tag) = xml
        .find("<VTKFile")
        .and_then(|s| xml[s..].find('>').map(|e| &xml[s..s + e]))
    else {
        return Ok(None);
    };
    let layout = Layout {
        header_bytes: match attr(vtk_tag, "header_type").as_deref() {
            None | Some("UInt32") => 4,
            Some("UInt64") => 8,
            Some(other) => return Err(format!("unknown header_type {other:?}")),
        },
        big_endian: attr(vtk_tag, "byte_order").as_deref() == Some("BigEndian"),
        compressed: attr(vtk_tag, "compressor").is_some_and(|c| !c.trim().is_empty()),
    };
    let raw_appended = appended.as_ref().is_some_and(|a| a.raw);
    if !layout.compressed && !raw_appended {
        return Ok(None);
    }

    // Base64 appended data is patched in place (same length), so offsets stay valid.
    let mut b64_appended: Option<Vec<u8>> = match &appended {
        Some(a) if !a.raw => {
            let end = find(bytes, b"</AppendedData>", a.data_start).unwrap_or(bytes.len());
            Some(bytes[a.data_start..end].to_vec())
        }
        _ => None,
    };
    let mut changed = raw_appended;
    let mut out = String::with_capacity(bytes.len() + bytes.len() / 3 + 64);
    let mut pos = 0;
    while let Some(rel) = xml[pos..].find("<DataArray") {
        let start = pos + rel;
        let end = start
            + xml[start..]
                .find('>')
                .ok_or("unterminated <DataArray> tag")?;
        let self_closing = xml[..end].ends_with('/');
        let tag = &xml[start..if self_closing { end - 1 } else { end }];
        out.push_str(&xml[pos..start]);
        pos = end + 1;
        let format = attr(tag, "format");
        match format.as_deref() {
            Some("appended") if raw_appended => {
                let data = appended
                    .as_ref()
                    .map_or(&[][..], |a| &bytes[a.data_start..]);
                let offset = offset_of(tag)?;
                let array = ArrayDecl::of(&xml[..start], tag);
                out.push_str("<DataArray");
                for (name, value) in attrs(tag) {
                    match name {
                        "offset" => {}
                        "format" => out.push_str(" format=\"binary\""),
                        _ => {
                            out.push(' ');
                            out.push_str(name);
                            out.push_str("=\"");
                            out.push_str(value);
                            out.push('"');
                        }
                    }
                }
                out.push('>');
                out.push_str(&layout.encode_raw(data, offset, &array)?);
                out.push_str("</DataArray>");
                if !self_closing {
                    let close = xml[pos..]
                        .find("</DataArray>")
                        .ok_or("an appended <DataArray> is not closed")?;
                    pos += close + "</DataArray>".len();
                }
            }
            Some("appended") if layout.compressed => {
                out.push_str(&xml[start..=end]);
                if let Some(text) = b64_appended.as_mut() {
                    let offset = offset_of(tag)?;
                    let array = ArrayDecl::of(&xml[..start], tag);
                    changed |= layout.patch_b64_header(text, offset, &array)?;
                }
            }
            Some("binary") if layout.compressed && !self_closing => {
                out.push_str(&xml[start..=end]);
                let close = pos
                    + xml[pos..]
                        .find("</DataArray>")
                        .ok_or("a binary <DataArray> is not closed")?;
                let mut text = xml.as_bytes()[pos..close].to_vec();
                let lead = text
                    .iter()
                    .position(|b| !b.is_ascii_whitespace())
                    .unwrap_or(text.len());
                if lead < text.len() {
                    let array = ArrayDecl::of(&xml[..start], tag);
                    changed |= layout.patch_b64_header(&mut text, lead, &array)?;
                }
                out.push_str(std::str::from_utf8(&text).map_err(|_| "bad base64 text")?);
                pos = close;
            }
            _ => out.push_str(&xml[start..=end]),
        }
    }
    if !changed {
        return Ok(None);
    }
    out.push_str(&xml[pos..]);
    let mut out = out.into_bytes();
    match (&appended, b64_appended) {
        (Some(a), Some(text)) => {
            out.extend_from_slice(&bytes[a.tag_start..a.data_start]);
            out.extend_from_slice(&text);
            out.extend_from_slice(&bytes[a.data_start + text.len()..]);
        }
        (Some(_), None) => out.extend_from_slice(b"\n</VTKFile>\n"),
        (None, _) => {}
    }
    Ok(Some(out))
}

/// What an XML file's text declares, which vtkio does not pass on.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct Declared {
    /// The point arrays (`<DataArray Name=…>` inside `<PointData>`), in order: vtkio drops an
    /// array it cannot decode without a word, and this tells.
    pub point_arrays: Vec<String>,
    /// The ImageData `Direction` matrix, which vtkio ignores.
    pub direction: Option<[f64; 9]>,
}

/// Reads [`Declared`] from the file's text (empty for non-XML files).
pub(super) fn declared(bytes: &[u8]) -> Declared {
    let end = find(bytes, b"<AppendedData", 0).unwrap_or(bytes.len());
    let Ok(xml) = std::str::from_utf8(&bytes[..end]) else {
        return Declared::default();
    };
    let direction = xml.find("<ImageData").and_then(|s| {
        let tag = &xml[s..s + xml[s..].find('>')?];
        let v: Vec<f64> = attr(tag, "Direction")?
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        <[f64; 9]>::try_from(v).ok()
    });
    let mut names = Vec::new();
    let mut pos = 0;
    while let Some(rel) = xml[pos..].find("<PointData") {
        let start = pos + rel;
        let stop = xml[start..]
            .find("</PointData>")
            .map_or(xml.len(), |e| start + e);
        let mut section = &xml[start..stop];
        while let Some(d) = section.find("<DataArray") {
            let tag_end = section[d..].find('>').map_or(section.len(), |e| d + e);
            if let Some(name) = attr(&section[d..tag_end], "Name")
                && !names.contains(&name)
            {
                names.push(name);
            }
            section = &section[tag_end..];
        }
        pos = stop.max(start + 1);
    }
    Declared {
        point_arrays: names,
        direction,
    }
}

/// Where the `<AppendedData>` element is.
struct Appended {
    tag_start: usize,
    data_start: usize,
    raw: bool,
}

fn offset_of(tag: &str) -> Result<usize, String> {
    attr(tag, "offset")
        .ok_or("an appended <DataArray> has no offset")?
        .trim()
        .parse()
        .map_err(|_| "an appended <DataArray> has a bad offset".into())
}

/// How blocks are laid out.
struct Layout {
    header_bytes: usize,
    big_endian: bool,
    compressed: bool,
}

impl Layout {
    /// Header integer `i` of the block at `at`.
    fn header(&self, data: &[u8], at: usize, i: usize) -> Result<usize, String> {
        let s = at + i * self.header_bytes;
        let b = data
            .get(s..s + self.header_bytes)
            .ok_or("data ends inside an array header")?;
        let v = match (self.header_bytes, self.big_endian) {
            (4, false) => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            (4, true) => u64::from(u32::from_be_bytes([b[0], b[1], b[2], b[3]])),
            (_, false) => u64::from_le_bytes(std::array::from_fn(|k| b[k])),
            (_, true) => u64::from_be_bytes(std::array::from_fn(|k| b[k])),
        };
        usize::try_from(v).map_err(|_| "array size too large".into())
    }

    /// Writes header integer `i` of the block at `at`.
    fn set_header(&self, data: &mut [u8], at: usize, i: usize, v: usize) {
        let s = at + i * self.header_bytes;
        let b: Vec<u8> = match (self.header_bytes, self.big_endian) {
            (4, false) => (v as u32).to_le_bytes().to_vec(),
            (4, true) => (v as u32).to_be_bytes().to_vec(),
            (_, false) => (v as u64).to_le_bytes().to_vec(),
            (_, true) => (v as u64).to_be_bytes().to_vec(),
        };
        if let Some(dst) = data.get_mut(s..s + b.len()) {
            dst.copy_from_slice(&b);
        }
    }

    /// Checks a decoded compression header `[nb][nu][np][nc_1..nc_nb]` against the array's
    /// declared length and the `present` bytes that follow it, before vtkio allocates the
    /// `nu·(nb − 1) + np` bytes it declares (a fuzzed header asked for 2⁶² bytes).
    fn check_blocks(&self, head: &[u8], present: usize, array: &ArrayDecl) -> Result<(), String> {
        let (nb, nu, np) = (
            self.header(head, 0, 0)?,
            self.header(head, 0, 1)?,
            self.header(head, 0, 2)?,
        );
        let name = &array.name;
        if np > nu {
            return Err(format!(
                "array {name:?}: its compression header declares a last block of {np} bytes, \
                 larger than the block size {nu}"
            ));
        }
        let last = if np == 0 { nu } else { np };
        let declared = match nb {
            0 => Some(0),
            _ => nu
                .checked_mul(nb - 1)
                .and_then(|full| full.checked_add(last)),
        }
        .ok_or_else(|| format!("array {name:?}: its compression header declares too many bytes"))?;
        let mut packed = 0usize;
        for i in 0..nb {
            packed = packed.saturating_add(self.header(head, 0, 3 + i)?);
        }
        if packed > present {
            return Err(format!(
                "array {name:?}: its compression header declares {packed} compressed bytes, \
                 but only {present} follow"
            ));
        }
        if let Some(expected) = array.bytes {
            if declared != expected {
                return Err(format!(
                    "array {name:?}: its compression header declares {declared} bytes, but \
                     {} × {} × {} ({}) makes {expected}",
                    array.tuples.unwrap_or_default(),
                    array.components,
                    array.type_size.unwrap_or_default(),
                    array.type_name,
                ));
            }
        } else if declared
            > packed
                .saturating_mul(MAX_ZLIB_RATIO)
                .saturating_add(nb * 64)
        {
            // No declared length (a cell connectivity): zlib expands at most 1032-fold.
            return Err(format!(
                "array {name:?}: its compression header declares {declared} bytes from \
                 {packed} compressed bytes, more than zlib can expand to"
            ));
        }
        Ok(())
    }

    /// Sets `np = nu` in a decoded compression header with a full last block; says if it did.
    fn patch_np(&self, head: &mut [u8]) -> Result<bool, String> {
        let (nb, nu, np) = (
            self.header(head, 0, 0)?,
            self.header(head, 0, 1)?,
            self.header(head, 0, 2)?,
        );
        if nb > 0 && np == 0 {
            self.set_header(head, 0, 2, nu);
            return Ok(true);
        }
        Ok(false)
    }

    /// Patches the base64 compression header that starts at `at` in `text`, in place.
    fn patch_b64_header(
        &self,
        text: &mut [u8],
        at: usize,
        array: &ArrayDecl,
    ) -> Result<bool, String> {
        let chunk = |n: usize| 4 * n.div_ceil(3);
        let decode = |t: &[u8], n: usize| -> Result<Vec<u8>, String> {
            let s = t
                .get(at..at + chunk(n))
                .ok_or("compressed array header runs past the data")?;
            BASE64
                .decode(s)
                .map_err(|e| format!("bad base64 in a compressed array header: {e}"))
        };
        let first = decode(text, self.header_bytes)?;
        let nb = self.header(&first, 0, 0)?;
        let len = nb
            .checked_add(3)
            .and_then(|n| n.checked_mul(self.header_bytes))
            .ok_or("bad block count")?;
        let mut head = decode(text, len)?;
        // Every byte after the header, decoded, bounds what the blocks can hold.
        let present = text.len().saturating_sub(at + chunk(len)) / 4 * 3;
        self.check_blocks(&head, present, array)?;
        if !self.patch_np(&mut head)? {
            return Ok(false);
        }
        let enc = BASE64.encode(&head);
        text[at..at + enc.len()].copy_from_slice(enc.as_bytes());
        Ok(true)
    }

    /// The base64 text of the raw appended block at `offset`, as VTK writes it inline.
    fn encode_raw(&self, data: &[u8], offset: usize, array: &ArrayDecl) -> Result<String, String> {
        let slice = |a: usize, len: usize| {
            a.checked_add(len)
                .and_then(|b| data.get(a..b))
                .ok_or_else(|| format!("appended array at offset {offset} runs past the data"))
        };
        if self.compressed {
            let nb = self.header(data, offset, 0)?;
            let head_len = nb
                .checked_add(3)
                .and_then(|n| n.checked_mul(self.header_bytes))
                .ok_or("bad block count")?;
            let mut total = 0usize;
            for i in 0..nb {
                total = total
                    .checked_add(self.header(data, offset, 3 + i)?)
                    .ok_or("bad block size")?;
            }
            let mut head = slice(offset, head_len)?.to_vec();
            let present = data.len().saturating_sub(offset + head_len);
            self.check_blocks(&head, present, array)?;
            self.patch_np(&mut head)?;
            let body = slice(offset + head_len, total)?;
            Ok(BASE64.encode(head) + &BASE64.encode(body))
        } else {
            let n = self.header(data, offset, 0)?;
            Ok(BASE64.encode(slice(offset, self.header_bytes + n)?))
        }
    }
}

/// The most zlib (deflate) expands its input: 1032 to 1.
const MAX_ZLIB_RATIO: usize = 1032;

/// What an XML `<DataArray>` tag and the elements around it declare of its length.
#[derive(Debug, Default)]
struct ArrayDecl {
    /// The `Name` attribute (or `"?"`).
    name: String,
    /// The `type` attribute.
    type_name: String,
    /// Bytes per component of `type`, when known.
    type_size: Option<usize>,
    /// `NumberOfComponents` (default 1).
    components: usize,
    /// Number of tuples, from the enclosing `<Piece>`'s extent or point and cell counts, when
    /// the section says which (connectivity and faces have no declared length).
    tuples: Option<usize>,
    /// `tuples × components × type_size`, when all three are known.
    bytes: Option<usize>,
}

impl ArrayDecl {
    /// The array of `tag`, whose element starts after `before` (the file's text up to it).
    fn of(before: &str, tag: &str) -> Self {
        let name = attr(tag, "Name").unwrap_or_else(|| "?".into());
        let type_name = attr(tag, "type").unwrap_or_default();
        let type_size = match type_name.as_str() {
            "Int8" | "UInt8" => Some(1),
            "Int16" | "UInt16" => Some(2),
            "Int32" | "UInt32" | "Float32" => Some(4),
            "Int64" | "UInt64" | "Float64" => Some(8),
            _ => None,
        };
        let components = attr(tag, "NumberOfComponents")
            .and_then(|c| c.trim().parse().ok())
            .unwrap_or(1);
        let tuples = Self::tuples(before, &name);
        let bytes = tuples
            .zip(type_size)
            .and_then(|(t, s)| t.checked_mul(components)?.checked_mul(s));
        ArrayDecl {
            name,
            type_name,
            type_size,
            components,
            tuples,
            bytes,
        }
    }

    /// The number of tuples the enclosing section declares, if it declares one.
    fn tuples(before: &str, name: &str) -> Option<usize> {
        let piece = &before[before.rfind("<Piece")?..];
        let piece_tag = &piece[..piece.find('>')?];
        // The innermost open section: the last opener before the array.
        let section = ["<PointData", "<CellData", "<Points", "<Cells"]
            .into_iter()
            .filter_map(|s| piece.rfind(s).map(|at| (at, s)))
            .max()?
            .1;
        let count =
            |attribute: &str| -> Option<usize> { attr(piece_tag, attribute)?.trim().parse().ok() };
        let extent = || -> Option<[usize; 3]> {
            let e: Vec<i64> = attr(piece_tag, "Extent")?
                .split_whitespace()
                .map(|v| v.parse().ok())
                .collect::<Option<_>>()?;
            let [a, b, c, d, f, g] = <[i64; 6]>::try_from(e).ok()?;
            let n = |lo: i64, hi: i64| usize::try_from(hi.checked_sub(lo)?.checked_add(1)?).ok();
            Some([n(a, b)?, n(c, d)?, n(f, g)?])
        };
        let product = |d: [usize; 3]| d[0].checked_mul(d[1])?.checked_mul(d[2]);
        match section {
            "<PointData" | "<Points" => count("NumberOfPoints").or_else(|| product(extent()?)),
            // An image's cells: one fewer than points along each axis wider than one point.
            "<CellData" => count("NumberOfCells")
                .or_else(|| product(extent()?.map(|n| if n > 1 { n - 1 } else { n }))),
            _ if name == "offsets" || name == "types" => count("NumberOfCells"),
            _ => None,
        }
    }
}

/// Position of `needle` in `hay` at or after `from`.
fn find(hay: &[u8], needle: &[u8], from: usize) -> Option<usize> {
    hay.get(from..)?
        .windows(needle.len())
        .position(|w| w == needle)
        .map(|p| p + from)
}

/// The attributes of a tag (`<Name a="1" b='2'`), in order.
fn attrs(tag: &str) -> Vec<(&str, &str)> {
    let mut out = Vec::new();
    let mut rest = tag.trim_start_matches('<');
    rest = rest.trim_start_matches(|c: char| !c.is_whitespace());
    while let Some(eq) = rest.find('=') {
        let name = rest[..eq].trim();
        let after = rest[eq + 1..].trim_start();
        let Some(quote) = after.chars().next().filter(|c| *c == '"' || *c == '\'') else {
            break;
        };
        let Some(close) = after[1..].find(quote) else {
            break;
        };
        out.push((name, &after[1..1 + close]));
        rest = &after[close + 2..];
    }
    out
}

/// One attribute's value.
fn attr(tag: &str, name: &str) -> Option<String> {
    attrs(tag)
        .into_iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| v.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attributes_parse_with_both_quotes() {
        let a = attrs(r#"<DataArray type="Float32" Name='a b' format="appended" offset="12""#);
        assert_eq!(
            a,
            vec![
                ("type", "Float32"),
                ("Name", "a b"),
                ("format", "appended"),
                ("offset", "12")
            ]
        );
    }

    #[test]
    fn files_that_vtkio_reads_are_left_alone() {
        let xml = br#"<VTKFile type="ImageData"><AppendedData encoding="base64">_AAAA</AppendedData></VTKFile>"#;
        assert_eq!(fix(xml), Ok(None));
        assert_eq!(fix(b"<VTKFile/>"), Ok(None));
        assert_eq!(fix(b"\xff\xfe not text"), Ok(None));
    }

    #[test]
    fn a_vtk_xml_file_that_is_not_utf8_is_refused() {
        let e = fix(b"<?\xff\xffxml version=\"1.0\"?><VTKFile type=\"ImageData\"></VTKFile>");
        assert!(e.as_ref().is_err_and(|m| m.contains("not UTF-8")), "{e:?}");
    }

    #[test]
    fn truncated_raw_data_is_an_error() {
        let mut f = br#"<VTKFile type="ImageData" header_type="UInt32"><ImageData><Piece><PointData><DataArray type="Float32" Name="a" format="appended" offset="0"/></PointData></Piece></ImageData><AppendedData encoding="raw">_"#.to_vec();
        f.extend_from_slice(&16u32.to_le_bytes());
        f.extend_from_slice(&[0u8; 8]);
        let e = fix(&f).unwrap_err();
        assert!(e.contains("runs past"), "{e}");
    }

    #[test]
    fn full_last_block_header_is_patched() {
        let layout = Layout {
            header_bytes: 4,
            big_endian: false,
            compressed: true,
        };
        let mut head: Vec<u8> = [2u32, 32768, 0, 10, 12]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let enc = BASE64.encode(&head);
        // The 22 compressed bytes the header declares follow it.
        let mut text = format!("  {enc}{}rest", "A".repeat(32)).into_bytes();
        let array = ArrayDecl {
            bytes: Some(65536),
            ..ArrayDecl::default()
        };
        assert_eq!(layout.patch_b64_header(&mut text, 2, &array), Ok(true));
        let s = std::str::from_utf8(&text).unwrap();
        assert!(s.starts_with("  ") && s.ends_with("rest"));
        let decoded = BASE64.decode(&s[2..2 + enc.len()]).unwrap();
        assert_eq!(layout.header(&decoded, 0, 2), Ok(32768));
        // A partial last block is left as it is.
        assert_eq!(layout.patch_np(&mut head), Ok(true));
        assert_eq!(layout.patch_np(&mut head), Ok(false));
    }
}
