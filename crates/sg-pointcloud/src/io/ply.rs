//! PLY 1.0: `ascii`, `binary_little_endian` (read and write) and `binary_big_endian` (read).
//!
//! The writer emits one `vertex` element with `float x y z` and, for coloured clouds,
//! `uchar red green blue`. The reader takes `x y z` of any scalar type, colour from
//! `red green blue` (or `diffuse_red ..`, or `r g b`) of type `uchar`, skips other properties
//! and elements (lists included) and ignores everything after the vertex element (faces).
//! Ascii records must end with a line break, so a file cut inside its last number is an error.

use std::io::Write;
use std::path::Path;

use crate::cloud::PointCloud;
use crate::error::Result;
use crate::io::{format_error, read_file, terminated, write_atomically, write_f32};

/// The data encoding of a written PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
}

/// Reads a PLY file.
pub fn read_ply(path: impl AsRef<Path>) -> Result<PointCloud> {
    let path = path.as_ref();
    read_ply_bytes(&read_file(path)?, &path.display().to_string())
}

/// Writes a PLY file.
pub fn write_ply(path: impl AsRef<Path>, cloud: &PointCloud, encoding: PlyEncoding) -> Result<()> {
    write_atomically(path.as_ref(), |w| write_ply_to(w, cloud, encoding))
}

/// Writes PLY to any writer.
pub fn write_ply_to(
    w: &mut dyn Write,
    cloud: &PointCloud,
    encoding: PlyEncoding,
) -> std::io::Result<()> {
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
    };
    writeln!(
        w,
        "ply\nformat {format} 1.0\ncomment written by sg-pointcloud"
    )?;
    writeln!(w, "element vertex {}", cloud.len())?;
    writeln!(w, "property float x\nproperty float y\nproperty float z")?;
    if cloud.has_colors() {
        writeln!(
            w,
            "property uchar red\nproperty uchar green\nproperty uchar blue"
        )?;
    }
    writeln!(w, "end_header")?;
    match encoding {
        PlyEncoding::Ascii => {
            for (i, p) in cloud.points().iter().enumerate() {
                write_f32(w, p[0])?;
                w.write_all(b" ")?;
                write_f32(w, p[1])?;
                w.write_all(b" ")?;
                write_f32(w, p[2])?;
                if let Some(c) = cloud.color(i) {
                    write!(w, " {} {} {}", c[0], c[1], c[2])?;
                }
                w.write_all(b"\n")?;
            }
        }
        PlyEncoding::BinaryLittleEndian => {
            let mut buf = Vec::with_capacity(cloud.len() * 15);
            for (i, p) in cloud.points().iter().enumerate() {
                for c in p {
                    buf.extend_from_slice(&c.to_le_bytes());
                }
                if let Some(c) = cloud.color(i) {
                    buf.extend_from_slice(&c);
                }
            }
            w.write_all(&buf)?;
        }
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }};
        }
        match self {
            Self::I8 => f64::from(b[0] as i8),
            Self::U8 => f64::from(b[0]),
            Self::I16 => f64::from(get!(i16, 2)),
            Self::U16 => f64::from(get!(u16, 2)),
            Self::I32 => f64::from(get!(i32, 4)),
            Self::U32 => f64::from(get!(u32, 4)),
            Self::F32 => f64::from(get!(f32, 4)),
            Self::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    kind: Scalar,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Binary { big: bool },
}

/// Reads PLY from bytes; `source_name` names the source in errors.
pub fn read_ply_bytes(bytes: &[u8], source_name: &str) -> Result<PointCloud> {
    let err =
        |line: usize, reason: String| format_error(source_name, format!("line {line}: "), reason);
    let mut elements: Vec<Element> = Vec::new();
    let mut format = None;
    let mut offset = 0usize;
    let mut line_no = 0usize;
    let mut ended = false;
    while offset < bytes.len() {
        let end = bytes[offset..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |p| offset + p);
        let raw = &bytes[offset..end];
        offset = (end + 1).min(bytes.len());
        line_no += 1;
        let text = std::str::from_utf8(raw)
            .map_err(|_| err(line_no, "header is not UTF-8 text".into()))?
            .trim();
        let tokens: Vec<&str> = text.split_whitespace().collect();
        if line_no == 1 {
            if text != "ply" {
                return Err(err(1, "not a PLY file (first line is not `ply`)".into()));
            }
            continue;
        }
        match tokens.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match tokens.get(1).copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::Binary { big: false },
                    Some("binary_big_endian") => Format::Binary { big: true },
                    other => return Err(err(line_no, format!("unknown format {other:?}"))),
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) = (tokens.get(1), tokens.get(2)) else {
                    return Err(err(line_no, "element needs a name and a count".into()));
                };
                let count = count
                    .parse()
                    .map_err(|_| err(line_no, format!("`{count}` is not a count")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let Some(element) = elements.last_mut() else {
                    return Err(err(line_no, "property before any element".into()));
                };
                let bad_type = |t: &str| err(line_no, format!("unknown property type `{t}`"));
                let property = if tokens.get(1) == Some(&"list") {
                    let (Some(ct), Some(it), Some(name)) =
                        (tokens.get(2), tokens.get(3), tokens.get(4))
                    else {
                        return Err(err(
                            line_no,
                            "list property needs count type, item type and name".into(),
                        ));
                    };
                    let count_type = Scalar::parse(ct).ok_or_else(|| bad_type(ct))?;
                    Property {
                        name: name.to_string(),
                        list: Some(count_type),
                        kind: Scalar::parse(it).ok_or_else(|| bad_type(it))?,
                    }
                } else {
                    let (Some(t), Some(name)) = (tokens.get(1), tokens.get(2)) else {
                        return Err(err(line_no, "property needs a type and a name".into()));
                    };
                    Property {
                        name: name.to_string(),
                        list: None,
                        kind: Scalar::parse(t).ok_or_else(|| bad_type(t))?,
                    }
                };
                element.properties.push(property);
            }
            Some("end_header") => {
                ended = true;
                break;
            }
            Some(other) => return Err(err(line_no, format!("unknown header keyword `{other}`"))),
        }
    }
    if !ended {
        return Err(err(
            line_no,
            "header has no end_header (truncated file?)".into(),
        ));
    }
    let format = format.ok_or_else(|| err(line_no, "missing format line".into()))?;
    let Some(vertex_pos) = elements.iter().position(|e| e.name == "vertex") else {
        return Err(err(line_no, "no vertex element".into()));
    };
    let vertex = &elements[vertex_pos];
    let find = |names: &[&str]| {
        vertex
            .properties
            .iter()
            .position(|p| names.contains(&p.name.as_str()) && p.list.is_none())
    };
    let (Some(ix), Some(iy), Some(iz)) = (find(&["x"]), find(&["y"]), find(&["z"])) else {
        return Err(err(
            line_no,
            "vertex element needs x, y and z properties".into(),
        ));
    };
    let color = match (
        find(&["red", "diffuse_red", "r"]),
        find(&["green", "diffuse_green", "g"]),
        find(&["blue", "diffuse_blue", "b"]),
    ) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    let body = &bytes[offset..];
    let n = vertex.count;
    let mut cloud = PointCloud::with_capacity(n.min(body.len()), color.is_some());
    let to_u8 = |v: f64| v.clamp(0.0, 255.0) as u8;
    match format {
        Format::Ascii => {
            let mut lines = body
                .split(|&b| b == b'\n')
                .enumerate()
                .map(|(i, l)| (line_no + 1 + i, l));
            let mut next_line = |what: &str| -> Result<(usize, Vec<&str>)> {
                for (no, l) in lines.by_ref() {
                    let text =
                        std::str::from_utf8(l).map_err(|_| err(no, "not UTF-8 text".into()))?;
                    let tokens: Vec<&str> = text.split_whitespace().collect();
                    if !tokens.is_empty() && !terminated(body, l) {
                        return Err(err(
                            no,
                            "truncated ascii data: the line has no line end".into(),
                        ));
                    }
                    if !tokens.is_empty() {
                        return Ok((no, tokens));
                    }
                }
                Err(format_error(
                    source_name,
                    "",
                    format!("truncated ascii data: missing {what}"),
                ))
            };
            for element in &elements[..vertex_pos] {
                for _ in 0..element.count {
                    next_line(&format!("`{}` records", element.name))?;
                }
            }
            let mut values = vec![0f64; vertex.properties.len()];
            let mut xyz_tokens = [""; 3];
            for read in 0..n {
                let (no, tokens) = next_line(&format!("vertices ({read} of {n} read)"))?;
                let mut t = 0;
                for (k, p) in vertex.properties.iter().enumerate() {
                    if let Some(axis) = [ix, iy, iz].iter().position(|&a| a == k) {
                        xyz_tokens[axis] = tokens.get(t).copied().unwrap_or("");
                    }
                    let mut take = || -> Result<f64> {
                        let tok = tokens.get(t).ok_or_else(|| {
                            err(no, "too few values for the vertex properties".into())
                        })?;
                        t += 1;
                        tok.parse::<f64>()
                            .map_err(|_| err(no, format!("`{tok}` is not a number")))
                    };
                    if p.list.is_some() {
                        let count = take()?;
                        if !(count >= 0.0 && count.fract() == 0.0) {
                            return Err(err(no, format!("bad list length {count}")));
                        }
                        for _ in 0..count as usize {
                            take()?;
                        }
                    } else {
                        values[k] = take()?;
                    }
                }
                // Parse x y z as f32 text directly so ascii round trips are exact.
                let mut p = [0f32; 3];
                for (axis, tok) in xyz_tokens.iter().enumerate() {
                    p[axis] = tok
                        .parse::<f32>()
                        .map_err(|_| err(no, format!("`{tok}` is not a number")))?;
                }
                match color {
                    Some(c) => cloud.push_colored(p, c.map(|k| to_u8(values[k]))),
                    None => cloud.push(p),
                }
            }
        }
        Format::Binary { big } => {
            let mut at = 0usize;
            let truncated = |at: usize, what: &str| {
                format_error(
                    source_name,
                    format!("byte {}: ", offset + at),
                    format!("truncated binary data in {what}"),
                )
            };
            let read_record =
                |element: &Element, values: &mut Vec<f64>, at: &mut usize| -> Result<()> {
                    values.clear();
                    for p in &element.properties {
                        if let Some(ct) = p.list {
                            let b = body
                                .get(*at..*at + ct.size())
                                .ok_or_else(|| truncated(*at, &element.name))?;
                            let count = ct.read(b, big);
                            *at += ct.size();
                            if !(count >= 0.0 && count.fract() == 0.0) {
                                return Err(format_error(
                                    source_name,
                                    format!("byte {}: ", offset + *at),
                                    format!("bad list length {count}"),
                                ));
                            }
                            let len = (count as usize)
                                .checked_mul(p.kind.size())
                                .ok_or_else(|| truncated(*at, &element.name))?;
                            if body.len() < *at + len {
                                return Err(truncated(*at, &element.name));
                            }
                            *at += len;
                            values.push(0.0);
                        } else {
                            let b = body
                                .get(*at..*at + p.kind.size())
                                .ok_or_else(|| truncated(*at, &element.name))?;
                            values.push(p.kind.read(b, big));
                            *at += p.kind.size();
                        }
                    }
                    Ok(())
                };
            let mut values = Vec::new();
            for element in &elements[..vertex_pos] {
                for _ in 0..element.count {
                    read_record(element, &mut values, &mut at)?;
                }
            }
            for _ in 0..n {
                read_record(vertex, &mut values, &mut at)?;
                let p = [ix, iy, iz].map(|k| values[k] as f32);
                match color {
                    Some(c) => cloud.push_colored(p, c.map(|k| to_u8(values[k]))),
                    None => cloud.push(p),
                }
            }
        }
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foreign_layouts_are_read() {
        let text = b"ply\nformat ascii 1.0\nelement camera 1\nproperty float f\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty list uchar int extra\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n7\n1 2 3 2 9 9 10 20 30\n4 5 6 0 40 50 60\n3 0 1 1\n";
        let c = read_ply_bytes(text, "m").expect("valid");
        assert_eq!(c.points(), &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(c.colors(), Some(&[[10, 20, 30], [40, 50, 60]][..]));
        let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        for v in [1.5f32, -2.0, 0.25] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(
            read_ply_bytes(&be, "m").expect("valid").points(),
            &[[1.5, -2.0, 0.25]]
        );
        assert!(read_ply_bytes(&be[..be.len() - 1], "m").is_err());
        assert!(read_ply_bytes(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
            "m"
        )
        .is_err());
        assert!(read_ply_bytes(b"plx\n", "m").is_err());
    }
}
