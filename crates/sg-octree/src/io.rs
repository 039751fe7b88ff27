//! OctoMap 1.9 files: `.bt` (binary, max-likelihood occupancy only) and `.ot` (full log-odds,
//! optionally colour), byte-compatible with liboctomap's `writeBinary` / `readBinary` and
//! `write` / `AbstractOcTree::read`.
//!
//! # Layout
//!
//! Both start with a text header:
//!
//! ```text
//! # Octomap OcTree binary file          (.ot: "# Octomap OcTree file")
//! # (feel free to add / change comments, but leave the first line as it is!)
//! #
//! id OcTree                              (or ColorOcTree)
//! size 1234                              (number of nodes)
//! res 0.05                               (C++ ostream formatting: 6 significant digits)
//! data
//! ```
//!
//! followed by the nodes depth-first from the root:
//! * `.bt`: per inner node two bytes holding 2 bits per child (children 0-3, then 4-7; low
//!   bits first): `00` absent, `01` free leaf, `10` occupied leaf, `11` inner node (its own
//!   two bytes follow later, in child order). Before writing, liboctomap converts the tree to
//!   max likelihood and prunes it; [`OcTree::write_bt`] does the same on a copy. Reading sets
//!   free leaves to the lower clamping bound, occupied ones to the upper, inner nodes to the
//!   maximum of their children (and, as liboctomap does, the root to the upper bound).
//! * `.ot`: per node its `f32` log-odds (little-endian), for `ColorOcTree` 3 colour bytes, then
//!   one byte with bit `i` set when child `i` exists.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use crate::color::Color;
use crate::error::{OctreeError, Result};
use crate::key::TREE_DEPTH;
use crate::params::OccupancyParams;
use crate::tree::{Node, OcTree, NONE, ROOT};

/// First line of a `.bt` file.
pub const BINARY_FILE_HEADER: &str = "# Octomap OcTree binary file";
/// First line of a `.ot` file.
pub const FILE_HEADER: &str = "# Octomap OcTree file";
const COMMENT: &str =
    "# (feel free to add / change comments, but leave the first line as it is!)\n#\n";

/// Formats like a C++ `std::ostream` with default flags (`%g`, 6 significant digits).
pub fn format_cpp_double(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    if !x.is_finite() {
        return if x.is_nan() {
            "nan".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let sci = format!("{x:.5e}");
    let (mantissa, exp) = sci.split_once('e').unwrap_or((sci.as_str(), "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if !(-4..6).contains(&exp) {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa), exp.abs())
    } else {
        let decimals = (5 - exp).max(0) as usize;
        strip(&format!("{x:.decimals$}"))
    }
}

/// The tree-type name written in headers.
fn tree_type(tree: &OcTree) -> &'static str {
    if tree.has_color() {
        "ColorOcTree"
    } else {
        "OcTree"
    }
}

fn header(first_line: &str, tree: &OcTree) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "{first_line}\n{COMMENT}id {}\nsize {}\nres {}\ndata\n",
        tree_type(tree),
        tree.num_nodes(),
        format_cpp_double(tree.resolution())
    );
    s
}

struct Header {
    id: String,
    size: usize,
    resolution: f64,
    data_offset: usize,
}

/// Parses the header like liboctomap's `AbstractOcTree::readHeader`, with line numbers in errors.
fn parse_header(bytes: &[u8], first_line: &str, name: &str) -> Result<Header> {
    let err = |message: String| OctreeError::Format {
        source_name: name.to_string(),
        message,
    };
    let first_end = bytes
        .iter()
        .position(|&b| b == b'\n')
        .unwrap_or(bytes.len());
    let first = String::from_utf8_lossy(&bytes[..first_end]);
    if !first.starts_with(first_line) {
        let shown: String = first.chars().take(60).collect();
        return Err(err(format!(
            "wrong header: the first line must start with {first_line:?}, found {shown:?}"
        )));
    }
    let mut pos = (first_end + 1).min(bytes.len());
    let mut line = 2usize;
    let (mut id, mut size, mut resolution) = (None::<String>, None::<usize>, None::<f64>);
    loop {
        // Next whitespace-separated token.
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            if bytes[pos] == b'\n' {
                line += 1;
            }
            pos += 1;
        }
        if pos >= bytes.len() {
            return Err(err(format!(
                "truncated header: no \"data\" line (read {line} lines)"
            )));
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let token = String::from_utf8_lossy(&bytes[start..pos]).into_owned();
        let rest_of_line = |pos: &mut usize| -> String {
            let s = *pos;
            while *pos < bytes.len() && bytes[*pos] != b'\n' {
                *pos += 1;
            }
            String::from_utf8_lossy(&bytes[s..*pos]).trim().to_string()
        };
        match token.as_str() {
            "data" => {
                let _ = rest_of_line(&mut pos);
                pos = (pos + 1).min(bytes.len());
                break;
            }
            t if t.starts_with('#') => {
                let _ = rest_of_line(&mut pos);
            }
            "id" => {
                let v = rest_of_line(&mut pos);
                id = Some(v.split_whitespace().next().unwrap_or("").to_string());
            }
            "res" => {
                let v = rest_of_line(&mut pos);
                match v.parse::<f64>() {
                    Ok(r) if r.is_finite() && r > 0.0 => resolution = Some(r),
                    _ => {
                        return Err(err(format!(
                            "header line {line}: resolution {v:?} is not a positive number"
                        )));
                    }
                }
            }
            "size" => {
                let v = rest_of_line(&mut pos);
                match v.parse::<usize>() {
                    Ok(s) => size = Some(s),
                    Err(_) => {
                        return Err(err(format!(
                            "header line {line}: size {v:?} is not a node count"
                        )))
                    }
                }
            }
            _ => {
                // liboctomap warns and skips lines with unknown keywords.
                let _ = rest_of_line(&mut pos);
            }
        }
    }
    let id = match id {
        Some(id) if !id.is_empty() => id,
        _ => return Err(err("header has no \"id\" line".into())),
    };
    let resolution = resolution.ok_or_else(|| err("header has no \"res\" line".into()))?;
    let size = size.ok_or_else(|| err("header has no \"size\" line".into()))?;
    // liboctomap's deprecated id "1" means OcTree.
    let id = if id == "1" { "OcTree".to_string() } else { id };
    Ok(Header {
        id,
        size,
        resolution,
        data_offset: pos,
    })
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    name: &'a str,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8]> {
        if self.pos + n > self.bytes.len() {
            return Err(OctreeError::Format {
                source_name: self.name.to_string(),
                message: format!(
                    "truncated data: {what} needs {n} bytes at offset {} but the file has {}",
                    self.pos,
                    self.bytes.len()
                ),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fail(&self, message: String) -> OctreeError {
        OctreeError::Format {
            source_name: self.name.to_string(),
            message,
        }
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| OctreeError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| OctreeError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.flush().map_err(io)
}

impl OcTree {
    // ---- .bt ------------------------------------------------------------------------------

    /// The `.bt` bytes liboctomap's `writeBinary` would produce for this tree (computed on a
    /// max-likelihood, pruned copy; this tree is unchanged).
    pub fn to_bt_bytes(&self) -> Vec<u8> {
        let mut ml = self.clone();
        ml.to_max_likelihood();
        ml.prune();
        let mut out = header(BINARY_FILE_HEADER, &ml).into_bytes();
        if ml.has_root {
            ml.write_bt_node(ROOT, &mut out);
        }
        out
    }

    fn write_bt_node(&self, node: u32, out: &mut Vec<u8>) {
        let mut bits = 0u16;
        for pos in 0..8 {
            if let Some(c) = self.child(node, pos) {
                let code: u16 = if self.has_children(c) {
                    3
                } else if self.is_occupied_log_odds(self.nodes[c as usize].log_odds) {
                    2
                } else {
                    1
                };
                bits |= code << (2 * pos);
            }
        }
        out.push((bits & 0xff) as u8);
        out.push((bits >> 8) as u8);
        for pos in 0..8 {
            if let Some(c) = self.child(node, pos) {
                if self.has_children(c) {
                    self.write_bt_node(c, out);
                }
            }
        }
    }

    /// Writes a `.bt` file (see [`OcTree::to_bt_bytes`]).
    pub fn write_bt(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(path.as_ref(), &self.to_bt_bytes())
    }

    /// Reads a `.bt` file with liboctomap's default parameters.
    pub fn read_bt(path: impl AsRef<Path>) -> Result<OcTree> {
        let path = path.as_ref();
        Self::from_bt_bytes(
            &read_file(path)?,
            &path.display().to_string(),
            OccupancyParams::default(),
        )
    }

    /// Parses `.bt` bytes; `name` labels errors; `params` sets the clamping bounds that free and
    /// occupied leaves take (liboctomap uses the reading tree's parameters too).
    pub fn from_bt_bytes(bytes: &[u8], name: &str, params: OccupancyParams) -> Result<OcTree> {
        let h = parse_header(bytes, BINARY_FILE_HEADER, name)?;
        let mut tree = match h.id.as_str() {
            "ColorOcTree" => OcTree::with_color(h.resolution, params)?,
            _ => OcTree::with_params(h.resolution, params)?,
        };
        if h.size > 0 {
            let mut r = Reader {
                bytes,
                pos: h.data_offset,
                name,
            };
            tree.ensure_root();
            tree.read_bt_node(ROOT, 0, &mut r)?;
        }
        if tree.num_nodes() != h.size {
            return Err(OctreeError::Format {
                source_name: name.to_string(),
                message: format!(
                    "tree size mismatch: header says {} nodes, data holds {}",
                    h.size,
                    tree.num_nodes()
                ),
            });
        }
        Ok(tree)
    }

    fn read_bt_node(&mut self, node: u32, depth: u8, r: &mut Reader<'_>) -> Result<()> {
        let b = r.take(2, "a .bt node")?;
        let bits = u16::from(b[0]) | (u16::from(b[1]) << 8);
        let (min, max) = (self.lo.clamp_min, self.lo.clamp_max);
        self.nodes[node as usize].log_odds = max;
        if bits == 0 {
            return Ok(());
        }
        if depth >= TREE_DEPTH {
            return Err(r.fail(format!(
                "corrupt data: a node at depth {depth} has children (offset {})",
                r.pos - 2
            )));
        }
        let mut inner = [false; 8];
        for (pos, is_inner) in inner.iter_mut().enumerate() {
            let value = match (bits >> (2 * pos)) & 3 {
                1 => min,
                2 => max,
                3 => {
                    *is_inner = true;
                    max
                }
                _ => continue,
            };
            let c = self.create_child(node, pos);
            self.nodes[c as usize].log_odds = value;
        }
        let first = self.nodes[node as usize].children;
        for (pos, is_inner) in inner.iter().enumerate() {
            if *is_inner {
                let c = first + pos as u32;
                self.read_bt_node(c, depth + 1, r)?;
                self.nodes[c as usize].log_odds = self.max_child_log_odds(c);
            }
        }
        Ok(())
    }

    // ---- .ot ------------------------------------------------------------------------------

    /// The `.ot` bytes of this tree (liboctomap's `write`): full log-odds and, for trees with
    /// colour, colours (`id ColorOcTree`).
    pub fn to_ot_bytes(&self) -> Vec<u8> {
        let mut out = header(FILE_HEADER, self).into_bytes();
        out.reserve(self.num_nodes * if self.has_color() { 8 } else { 5 });
        self.for_each_node(|n, _| {
            out.extend_from_slice(&self.nodes[n as usize].log_odds.to_le_bytes());
            if let Some(colors) = &self.colors {
                let c = colors[n as usize];
                out.extend_from_slice(&[c.r, c.g, c.b]);
            }
            let mut mask = 0u8;
            for pos in 0..8 {
                if self.child(n, pos).is_some() {
                    mask |= 1 << pos;
                }
            }
            out.push(mask);
        });
        out
    }

    /// Writes a `.ot` file.
    pub fn write_ot(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(path.as_ref(), &self.to_ot_bytes())
    }

    /// Reads a `.ot` file (`OcTree` or `ColorOcTree`) with liboctomap's default parameters.
    pub fn read_ot(path: impl AsRef<Path>) -> Result<OcTree> {
        let path = path.as_ref();
        Self::from_ot_bytes(
            &read_file(path)?,
            &path.display().to_string(),
            OccupancyParams::default(),
        )
    }

    /// Parses `.ot` bytes; `name` labels errors. `.ot` files carry no sensor model, so
    /// `params` provides it.
    pub fn from_ot_bytes(bytes: &[u8], name: &str, params: OccupancyParams) -> Result<OcTree> {
        let h = parse_header(bytes, FILE_HEADER, name)?;
        let mut tree = match h.id.as_str() {
            "OcTree" => OcTree::with_params(h.resolution, params)?,
            "ColorOcTree" => OcTree::with_color(h.resolution, params)?,
            other => {
                return Err(OctreeError::Format {
                    source_name: name.to_string(),
                    message: format!(
                        "unsupported tree type {other:?} (supported: OcTree, ColorOcTree)"
                    ),
                })
            }
        };
        if h.size > 0 {
            let mut r = Reader {
                bytes,
                pos: h.data_offset,
                name,
            };
            tree.ensure_root();
            // Explicit stack of (node, depth); children are read in order 0..8.
            let mut stack: Vec<(u32, u8)> = vec![(ROOT, 0)];
            while let Some((node, depth)) = stack.pop() {
                tree.read_ot_node(node, depth, &mut r, &mut stack)?;
            }
        }
        if tree.num_nodes() != h.size {
            return Err(OctreeError::Format {
                source_name: name.to_string(),
                message: format!(
                    "tree size mismatch: header says {} nodes, data holds {}",
                    h.size,
                    tree.num_nodes()
                ),
            });
        }
        Ok(tree)
    }

    fn read_ot_node(
        &mut self,
        node: u32,
        depth: u8,
        r: &mut Reader<'_>,
        stack: &mut Vec<(u32, u8)>,
    ) -> Result<()> {
        let offset = r.pos;
        let v = r.take(4, "a node value")?;
        let value = f32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        if value.is_nan() {
            return Err(r.fail(format!(
                "corrupt data: node value at offset {offset} is NaN"
            )));
        }
        self.nodes[node as usize] = Node {
            log_odds: value,
            children: NONE,
        };
        if self.colors.is_some() {
            let c = r.take(3, "a node colour")?;
            let color = Color::new(c[0], c[1], c[2]);
            if let Some(colors) = &mut self.colors {
                colors[node as usize] = color;
            }
        }
        let mask = r.take(1, "a child mask")?[0];
        if mask != 0 && depth >= TREE_DEPTH {
            return Err(r.fail(format!(
                "corrupt data: a node at depth {depth} has children (offset {offset})"
            )));
        }
        for pos in (0..8).rev() {
            if mask & (1 << pos) != 0 {
                let c = self.create_child(node, pos);
                stack.push((c, depth + 1));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn cpp_double_formatting() {
        assert_eq!(format_cpp_double(0.05), "0.05");
        assert_eq!(format_cpp_double(0.1), "0.1");
        assert_eq!(format_cpp_double(1.0), "1");
        assert_eq!(format_cpp_double(0.025), "0.025");
        assert_eq!(format_cpp_double(0.123456789), "0.123457");
        assert_eq!(format_cpp_double(1e-5), "1e-05");
        assert_eq!(format_cpp_double(0.0001), "0.0001");
        assert_eq!(format_cpp_double(1234567.0), "1.23457e+06");
        assert_eq!(format_cpp_double(100000.0), "100000");
    }

    fn sample_tree() -> OcTree {
        let mut tree = OcTree::new(0.05).expect("tree");
        let pts: Vec<Point3<f32>> = (0..200)
            .map(|i| Point3::new(1.0 + 0.01 * (i % 20) as f32, 0.02 * (i / 20) as f32, 0.3))
            .collect();
        tree.insert_scan(&pts, Point3::new(0.0, 0.1, 0.0), None);
        tree
    }

    #[test]
    fn ot_round_trip_is_exact() {
        let tree = sample_tree();
        let bytes = tree.to_ot_bytes();
        let back = OcTree::from_ot_bytes(&bytes, "mem", OccupancyParams::default()).expect("read");
        assert_eq!(back.num_nodes(), tree.num_nodes());
        let a: Vec<_> = tree.leaves().collect();
        let b: Vec<_> = back.leaves().collect();
        assert_eq!(a, b);
        assert_eq!(back.to_ot_bytes(), bytes);
    }

    #[test]
    fn bt_round_trip_keeps_max_likelihood_states() {
        let tree = sample_tree();
        let bytes = tree.to_bt_bytes();
        let back = OcTree::from_bt_bytes(&bytes, "mem", OccupancyParams::default()).expect("read");
        for leaf in tree.leaves() {
            let l = back.search(leaf.center).expect("known");
            assert_eq!(back.is_occupied_log_odds(l), leaf.is_occupied());
        }
        assert_eq!(back.to_bt_bytes(), bytes);
    }

    #[test]
    fn corrupted_files_never_panic() {
        let tree = sample_tree();
        let p = OccupancyParams::default();
        for bytes in [tree.to_bt_bytes(), tree.to_ot_bytes()] {
            let is_bt = bytes.starts_with(BINARY_FILE_HEADER.as_bytes());
            let parse = |b: &[u8]| {
                if is_bt {
                    OcTree::from_bt_bytes(b, "fuzz", p).map(|_| ())
                } else {
                    OcTree::from_ot_bytes(b, "fuzz", p).map(|_| ())
                }
            };
            // Every truncation is an error, never a panic.
            for cut in (0..bytes.len()).step_by(7) {
                assert!(
                    parse(&bytes[..cut]).is_err(),
                    "truncated at {cut} was accepted"
                );
            }
            // Seeded byte flips anywhere: any result but a panic.
            let mut state = 0x1234_5678_9abc_def0u64;
            for _ in 0..300 {
                let mut b = bytes.clone();
                for _ in 0..4 {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    let i = (state % b.len() as u64) as usize;
                    b[i] ^= (state >> 32) as u8 | 1;
                }
                let _ = parse(&b);
            }
        }
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let bytes = sample_tree().to_bt_bytes();
        let msg = |r: Result<OcTree>| r.err().map(|e| e.to_string()).unwrap_or_default();
        let p = OccupancyParams::default();
        let truncated = msg(OcTree::from_bt_bytes(&bytes[..bytes.len() - 3], "t.bt", p));
        assert!(
            truncated.contains("t.bt") && truncated.contains("truncated"),
            "{truncated}"
        );
        let wrong = msg(OcTree::from_bt_bytes(
            b"# Octomap OcTree file\nid OcTree\n",
            "w.bt",
            p,
        ));
        assert!(wrong.contains("wrong header"), "{wrong}");
        let text = String::from_utf8_lossy(&bytes).replace("res 0.05", "res zero");
        let res = msg(OcTree::from_bt_bytes(text.as_bytes(), "r.bt", p));
        assert!(
            res.contains("header line 6") && res.contains("resolution"),
            "{res}"
        );
        let neg = String::from_utf8_lossy(&bytes).replace("res 0.05", "res -1");
        assert!(msg(OcTree::from_bt_bytes(neg.as_bytes(), "n.bt", p)).contains("resolution"));
        let ot = sample_tree().to_ot_bytes();
        let t = msg(OcTree::from_ot_bytes(&ot[..ot.len() - 1], "t.ot", p));
        assert!(t.contains("truncated"), "{t}");
        let other = String::from_utf8_lossy(&ot).replacen("id OcTree", "id OcTreeStamped", 1);
        assert!(msg(OcTree::from_ot_bytes(other.as_bytes(), "s.ot", p))
            .contains("unsupported tree type"));
        let nodata = msg(OcTree::from_ot_bytes(
            b"# Octomap OcTree file\nid OcTree\nres 0.1\n",
            "h.ot",
            p,
        ));
        assert!(nodata.contains("no \"data\""), "{nodata}");
    }
}
