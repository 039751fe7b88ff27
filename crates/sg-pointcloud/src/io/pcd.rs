//! PCD v0.7 (PCL's format): `DATA ascii`, `binary` and (reading only) `binary_compressed`.
//!
//! Colour is PCL's packed field: `rgb` (`TYPE F` or `U`, size 4) or `rgba` (`U`) holding
//! `a << 24 | r << 16 | g << 8 | b`. We write `rgb` as `TYPE F`: in binary data with alpha 255
//! (as PCL does); in ascii data as the float whose bits are the packed value with alpha 0,
//! printed exactly (`2.3509886e-39`), because PCL's ascii reader parses `TYPE F` tokens as
//! floats and an opaque colour would be a NaN. The reader takes an `rgb` token that is a plain
//! integer as the packed bits (some writers print it so) and any other token as a float whose
//! bits are the packed value.
//! Other fields (normals, intensity, ..) are skipped; `x y z` may be `F 4` or `F 8`.
//! NaN points (PCL's organised clouds) are kept; see [`PointCloud::remove_non_finite`].
//! In ascii data every point's line must end with a line break (writers, PCL's included, end
//! every line), so a file cut inside its last number is reported as truncated.

use std::io::Write;
use std::path::Path;

use crate::cloud::PointCloud;
use crate::error::Result;
use crate::io::{format_error, header_lines, read_file, terminated, write_atomically, write_f32};

/// The data encoding of a written PCD file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdEncoding {
    /// `DATA ascii`: one point per line.
    Ascii,
    /// `DATA binary`: packed little-endian records.
    Binary,
}

/// Reads a PCD file.
pub fn read_pcd(path: impl AsRef<Path>) -> Result<PointCloud> {
    let path = path.as_ref();
    read_pcd_bytes(&read_file(path)?, &path.display().to_string())
}

/// Writes a PCD file (x y z, and `rgb` when the cloud has colour).
pub fn write_pcd(path: impl AsRef<Path>, cloud: &PointCloud, encoding: PcdEncoding) -> Result<()> {
    write_atomically(path.as_ref(), |w| write_pcd_to(w, cloud, encoding))
}

/// Writes PCD to any writer.
pub fn write_pcd_to(
    w: &mut dyn Write,
    cloud: &PointCloud,
    encoding: PcdEncoding,
) -> std::io::Result<()> {
    let colored = cloud.has_colors();
    let n = cloud.len();
    writeln!(w, "# .PCD v0.7 - Point Cloud Data file format")?;
    writeln!(w, "VERSION 0.7")?;
    if colored {
        writeln!(
            w,
            "FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1"
        )?;
    } else {
        writeln!(w, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1")?;
    }
    writeln!(
        w,
        "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}"
    )?;
    let packed = |c: [u8; 3]| {
        0xFF00_0000u32 | u32::from(c[0]) << 16 | u32::from(c[1]) << 8 | u32::from(c[2])
    };
    match encoding {
        PcdEncoding::Ascii => {
            writeln!(w, "DATA ascii")?;
            for (i, p) in cloud.points().iter().enumerate() {
                write_f32(w, p[0])?;
                w.write_all(b" ")?;
                write_f32(w, p[1])?;
                w.write_all(b" ")?;
                write_f32(w, p[2])?;
                if let Some(c) = cloud.color(i) {
                    // PCL's ascii reader parses a `TYPE F` value as a float, so the packed
                    // colour is printed as the float with those bits. Alpha is left 0 here:
                    // with alpha 255 the float would be a NaN and the colour lost.
                    let bits = packed(c) & 0x00FF_FFFF;
                    write!(w, " {:e}", f32::from_bits(bits))?;
                }
                w.write_all(b"\n")?;
            }
        }
        PcdEncoding::Binary => {
            writeln!(w, "DATA binary")?;
            let mut buf = Vec::with_capacity(n * if colored { 16 } else { 12 });
            for (i, p) in cloud.points().iter().enumerate() {
                for c in p {
                    buf.extend_from_slice(&c.to_le_bytes());
                }
                if let Some(c) = cloud.color(i) {
                    buf.extend_from_slice(&packed(c).to_le_bytes());
                }
            }
            w.write_all(&buf)?;
        }
    }
    Ok(())
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

#[derive(Clone, Copy, PartialEq)]
enum Data {
    Ascii,
    Binary,
    Compressed,
}

/// Reads PCD from bytes; `source_name` names the source in errors.
pub fn read_pcd_bytes(bytes: &[u8], source_name: &str) -> Result<PointCloud> {
    let err =
        |line: usize, reason: String| format_error(source_name, format!("line {line}: "), reason);
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut kinds: Option<Vec<u8>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let mut data = None;
    let mut offset = 0usize;
    let mut last_line = 0;
    for (line_no, line) in header_lines(bytes) {
        offset += line.len() + 1 + usize::from(bytes.get(offset + line.len()) == Some(&b'\r'));
        last_line = line_no;
        let text = std::str::from_utf8(line)
            .map_err(|_| err(line_no, "header is not UTF-8 text".into()))?;
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut tokens = text.split_whitespace();
        let key = tokens.next().unwrap_or_default().to_ascii_uppercase();
        let values: Vec<&str> = tokens.collect();
        let parse_usize = |v: &str| {
            v.parse::<usize>()
                .map_err(|_| err(line_no, format!("{key}: `{v}` is not a count")))
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = Some(values.iter().map(|s| s.to_string()).collect()),
            "SIZE" => {
                sizes = Some(
                    values
                        .iter()
                        .map(|v| parse_usize(v))
                        .collect::<Result<_>>()?,
                )
            }
            "TYPE" => {
                kinds = Some(
                    values
                        .iter()
                        .map(|v| match v.to_ascii_uppercase().as_str() {
                            "F" => Ok(b'F'),
                            "I" => Ok(b'I'),
                            "U" => Ok(b'U'),
                            other => Err(err(line_no, format!("unknown TYPE `{other}`"))),
                        })
                        .collect::<Result<_>>()?,
                )
            }
            "COUNT" => {
                counts = Some(
                    values
                        .iter()
                        .map(|v| parse_usize(v))
                        .collect::<Result<_>>()?,
                )
            }
            "WIDTH" => width = Some(parse_usize(values.first().copied().unwrap_or(""))?),
            "HEIGHT" => height = Some(parse_usize(values.first().copied().unwrap_or(""))?),
            "POINTS" => points = Some(parse_usize(values.first().copied().unwrap_or(""))?),
            "DATA" => {
                data = Some(
                    match values.first().map(|v| v.to_ascii_lowercase()).as_deref() {
                        Some("ascii") => Data::Ascii,
                        Some("binary") => Data::Binary,
                        Some("binary_compressed") => Data::Compressed,
                        other => {
                            return Err(err(line_no, format!("unknown DATA encoding {other:?}")))
                        }
                    },
                );
                break;
            }
            other => return Err(err(line_no, format!("unknown header key `{other}`"))),
        }
    }
    let Some(data) = data else {
        return Err(err(
            last_line,
            "header ends without a DATA line (truncated file?)".into(),
        ));
    };
    let offset = offset.min(bytes.len());
    let names = names.ok_or_else(|| err(last_line, "missing FIELDS".into()))?;
    let sizes = sizes.ok_or_else(|| err(last_line, "missing SIZE".into()))?;
    let kinds = kinds.ok_or_else(|| err(last_line, "missing TYPE".into()))?;
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err(err(
            last_line,
            "FIELDS, SIZE, TYPE and COUNT have different lengths".into(),
        ));
    }
    let fields: Vec<Field> = names
        .into_iter()
        .zip(sizes)
        .zip(kinds)
        .zip(counts)
        .map(|(((name, size), kind), count)| Field {
            name,
            size,
            kind,
            count,
        })
        .collect();
    for f in &fields {
        let ok = match f.kind {
            b'F' => f.size == 4 || f.size == 8,
            _ => matches!(f.size, 1 | 2 | 4 | 8),
        };
        if !ok {
            return Err(err(
                last_line,
                format!(
                    "field `{}` has unsupported TYPE {} SIZE {}",
                    f.name, f.kind as char, f.size
                ),
            ));
        }
    }
    let n = match (points, width, height) {
        (Some(p), _, _) => p,
        (None, Some(w), Some(h)) => w
            .checked_mul(h)
            .ok_or_else(|| err(last_line, "WIDTH * HEIGHT overflows".into()))?,
        _ => return Err(err(last_line, "missing POINTS (and WIDTH/HEIGHT)".into())),
    };
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let (Some(ix), Some(iy), Some(iz)) = (find("x"), find("y"), find("z")) else {
        return Err(err(last_line, "the fields must include x, y and z".into()));
    };
    for &i in &[ix, iy, iz] {
        if fields[i].kind != b'F' || fields[i].count != 1 {
            return Err(err(
                last_line,
                format!("field `{}` must be a single float", fields[i].name),
            ));
        }
    }
    let color_field = find("rgb").or_else(|| find("rgba"));
    if let Some(ci) = color_field {
        if fields[ci].size != 4 || fields[ci].count != 1 {
            return Err(err(
                last_line,
                format!(
                    "colour field `{}` must be one 4-byte value",
                    fields[ci].name
                ),
            ));
        }
    }
    // Cap the pre-allocation by what the data could hold, so a lying header cannot exhaust memory.
    let capacity = n.min(bytes.len().saturating_sub(offset));
    let mut cloud = PointCloud::with_capacity(capacity, color_field.is_some());
    let body = &bytes[offset..];
    match data {
        Data::Ascii => read_ascii(
            body,
            last_line,
            &fields,
            [ix, iy, iz],
            color_field,
            n,
            &mut cloud,
            source_name,
        )?,
        Data::Binary => {
            let record: usize = fields.iter().map(|f| f.size * f.count).sum();
            let need = record
                .checked_mul(n)
                .ok_or_else(|| err(last_line, "data size overflows".into()))?;
            if body.len() < need {
                return Err(format_error(
                    source_name,
                    format!("byte {offset}: "),
                    format!("truncated binary data: {n} points of {record} bytes need {need} bytes, found {}", body.len()),
                ));
            }
            let layout = Layout::interleaved(&fields, record);
            decode_binary(
                body,
                &layout,
                &fields,
                [ix, iy, iz],
                color_field,
                n,
                &mut cloud,
            );
        }
        Data::Compressed => {
            let header_err =
                |reason: String| format_error(source_name, format!("byte {offset}: "), reason);
            if body.len() < 8 {
                return Err(header_err(
                    "truncated binary_compressed data: missing the size words".into(),
                ));
            }
            let compressed = u32::from_le_bytes([body[0], body[1], body[2], body[3]]) as usize;
            let uncompressed = u32::from_le_bytes([body[4], body[5], body[6], body[7]]) as usize;
            if body.len() - 8 < compressed {
                return Err(header_err(format!(
                    "truncated binary_compressed data: {compressed} compressed bytes announced, {} present",
                    body.len() - 8
                )));
            }
            let record: usize = fields.iter().map(|f| f.size * f.count).sum();
            let need = record
                .checked_mul(n)
                .ok_or_else(|| header_err("data size overflows".into()))?;
            if uncompressed < need {
                return Err(header_err(format!(
                    "binary_compressed holds {uncompressed} bytes, {n} points need {need}"
                )));
            }
            let raw = lzf_decompress(&body[8..8 + compressed], uncompressed).map_err(header_err)?;
            let layout = Layout::planar(&fields, n);
            decode_binary(
                &raw,
                &layout,
                &fields,
                [ix, iy, iz],
                color_field,
                n,
                &mut cloud,
            );
        }
    }
    Ok(cloud)
}

/// Where field `f`, element 0, of point `i` starts: `base[f] + i * step[f]`.
struct Layout {
    base: Vec<usize>,
    step: Vec<usize>,
}

impl Layout {
    fn interleaved(fields: &[Field], record: usize) -> Self {
        let mut base = Vec::with_capacity(fields.len());
        let mut o = 0;
        for f in fields {
            base.push(o);
            o += f.size * f.count;
        }
        Self {
            base,
            step: vec![record; fields.len()],
        }
    }

    /// PCL's binary_compressed layout: all values of field 0, then of field 1, ...
    fn planar(fields: &[Field], n: usize) -> Self {
        let mut base = Vec::with_capacity(fields.len());
        let mut o = 0;
        for f in fields {
            base.push(o);
            o += f.size * f.count * n;
        }
        Self {
            base,
            step: fields.iter().map(|f| f.size * f.count).collect(),
        }
    }
}

fn float_at(bytes: &[u8], at: usize, size: usize) -> f32 {
    if size == 8 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[at..at + 8]);
        f64::from_le_bytes(b) as f32
    } else {
        f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
    }
}

fn unpack(v: u32) -> [u8; 3] {
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

fn decode_binary(
    bytes: &[u8],
    layout: &Layout,
    fields: &[Field],
    xyz: [usize; 3],
    color: Option<usize>,
    n: usize,
    cloud: &mut PointCloud,
) {
    for i in 0..n {
        let p = xyz.map(|f| float_at(bytes, layout.base[f] + i * layout.step[f], fields[f].size));
        match color {
            Some(c) => {
                let at = layout.base[c] + i * layout.step[c];
                let v =
                    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
                cloud.push_colored(p, unpack(v));
            }
            None => cloud.push(p),
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn read_ascii(
    body: &[u8],
    header_lines_count: usize,
    fields: &[Field],
    xyz: [usize; 3],
    color: Option<usize>,
    n: usize,
    cloud: &mut PointCloud,
    source_name: &str,
) -> Result<()> {
    // Token position of each field's first element.
    let mut first_token = Vec::with_capacity(fields.len());
    let mut t = 0;
    for f in fields {
        first_token.push(t);
        t += f.count;
    }
    let tokens_per_point = t;
    let mut read = 0;
    let mut tokens: Vec<&str> = Vec::with_capacity(tokens_per_point);
    for (i, line) in header_lines(body) {
        if read == n {
            break;
        }
        let line_no = header_lines_count + i;
        let err = |reason: String| format_error(source_name, format!("line {line_no}: "), reason);
        let text = std::str::from_utf8(line).map_err(|_| err("not UTF-8 text".into()))?;
        tokens.clear();
        tokens.extend(text.split_whitespace());
        if tokens.is_empty() {
            continue;
        }
        if tokens.len() < tokens_per_point {
            return Err(err(format!(
                "{} values, the fields need {tokens_per_point}",
                tokens.len()
            )));
        }
        if !terminated(body, line) {
            return Err(err(
                "truncated ascii data: the last point's line has no line end".into(),
            ));
        }
        let mut p = [0f32; 3];
        for (k, &f) in xyz.iter().enumerate() {
            let tok = tokens[first_token[f]];
            p[k] = tok
                .parse::<f32>()
                .map_err(|_| err(format!("`{tok}` is not a number ({})", fields[f].name)))?;
        }
        match color {
            Some(c) => {
                let tok = tokens[first_token[c]];
                let bits = match tok.parse::<u32>() {
                    Ok(v) => v,
                    Err(_) => tok
                        .parse::<f32>()
                        .map(f32::to_bits)
                        .map_err(|_| err(format!("`{tok}` is not a packed colour")))?,
                };
                cloud.push_colored(p, unpack(bits));
            }
            None => cloud.push(p),
        }
        read += 1;
    }
    if read < n {
        return Err(format_error(
            source_name,
            "",
            format!("truncated ascii data: {read} of {n} points"),
        ));
    }
    Ok(())
}

/// LZF decompression (the format of PCL's `binary_compressed`, liblzf's `lzf_decompress`).
fn lzf_decompress(input: &[u8], out_len: usize) -> std::result::Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(out_len);
    let mut i = 0;
    while i < input.len() {
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if i + len > input.len() {
                return Err("corrupt LZF data: literal run past the end".into());
            }
            out.extend_from_slice(&input[i..i + len]);
            i += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&extra) = input.get(i) else {
                    return Err("corrupt LZF data: truncated length".into());
                };
                len += extra as usize;
                i += 1;
            }
            let Some(&low) = input.get(i) else {
                return Err("corrupt LZF data: truncated back reference".into());
            };
            i += 1;
            let back = ((ctrl & 0x1f) << 8) + low as usize + 1;
            if back > out.len() {
                return Err("corrupt LZF data: back reference before the start".into());
            }
            let start = out.len() - back;
            for k in 0..len + 2 {
                let b = out[start + k];
                out.push(b);
            }
        }
        if out.len() > out_len {
            return Err("corrupt LZF data: output longer than announced".into());
        }
    }
    if out.len() != out_len {
        return Err(format!(
            "corrupt LZF data: {} bytes decoded, {out_len} announced",
            out.len()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PointCloud {
        PointCloud::from_points_and_colors(
            vec![
                [0.1, -2.5, 3.0e-7],
                [1.0e6, 0.333_333_34, -0.0],
                [f32::NAN, 1.0, 2.0],
            ],
            vec![[255, 0, 0], [1, 2, 3], [255, 255, 255]],
        )
        .expect("same lengths")
    }

    fn same(a: &PointCloud, b: &PointCloud) -> bool {
        a.len() == b.len()
            && a.colors() == b.colors()
            && a.points()
                .iter()
                .zip(b.points())
                .all(|(p, q)| (0..3).all(|k| p[k].to_bits() == q[k].to_bits()))
    }

    #[test]
    fn round_trip_both_encodings_with_and_without_colour() {
        for enc in [PcdEncoding::Ascii, PcdEncoding::Binary] {
            for cloud in [
                sample(),
                {
                    let mut c = sample();
                    c.strip_colors();
                    c
                },
                PointCloud::new(),
            ] {
                let mut buf = Vec::new();
                write_pcd_to(&mut buf, &cloud, enc).expect("in memory");
                let back = read_pcd_bytes(&buf, "mem").expect("valid");
                assert!(same(&cloud, &back), "{enc:?}: {cloud:?} vs {back:?}");
            }
        }
    }

    #[test]
    fn truncated_and_malformed_files_are_errors() {
        for enc in [PcdEncoding::Ascii, PcdEncoding::Binary] {
            let mut buf = Vec::new();
            write_pcd_to(&mut buf, &sample(), enc).expect("in memory");
            for cut in [10, buf.len() / 2, buf.len() - 3] {
                assert!(
                    read_pcd_bytes(&buf[..cut], "cut").is_err(),
                    "{enc:?} cut at {cut}"
                );
            }
        }
        let bad = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 oops\n";
        let e = read_pcd_bytes(bad, "bad.pcd").expect_err("not a number");
        assert!(e.to_string().contains("bad.pcd: line 9"), "{e}");
        let no_z = b"FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n";
        assert!(read_pcd_bytes(no_z, "m").is_err());
        let huge =
            b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 18446744073709551615\nDATA binary\n";
        assert!(read_pcd_bytes(huge, "m").is_err());
    }

    #[test]
    fn lzf_literal_and_back_reference() {
        // "abcabcabc": literal "abc", then a back reference of length 6 at distance 3.
        let data = [2u8, b'a', b'b', b'c', (4 << 5) as u8, 2];
        assert_eq!(lzf_decompress(&data, 9).expect("valid"), b"abcabcabc");
        assert!(lzf_decompress(&data[..5], 9).is_err());
        assert!(lzf_decompress(&[(1 << 5) as u8, 5], 3).is_err());
    }
}
