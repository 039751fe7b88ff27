//! The two wire formats of ROS messages, written and read by one [`Writer`] / [`Reader`] pair
//! that a message's field-by-field code drives.
//!
//! - **ROS 1** (`Flavor::Ros1`): little endian, no padding; a string is a `u32` byte length
//!   and the bytes (no terminator); a variable-length array is a `u32` element count and the
//!   elements; a fixed-length array is just the elements; `time`/`duration` are two 32-bit
//!   words; `std_msgs/Header` starts with a `uint32 seq`.
//! - **CDR** (`Flavor::Cdr`, ROS 2 / DDS, XCDR1 little endian): the payload starts with the
//!   4-byte encapsulation header `00 01 00 00`; every primitive is aligned to its own size
//!   (at most 8), measured from the end of the encapsulation header; a string is an aligned
//!   `u32` length *including* a terminating NUL, the bytes and the NUL; sequences are an
//!   aligned `u32` count and the elements; `std_msgs/Header` has no `seq`.

use crate::error::{Result, RosError};

/// Which wire format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavor {
    /// ROS 1 serialisation (topics, bags).
    Ros1,
    /// ROS 2 CDR (XCDR1, little endian) with its encapsulation header.
    Cdr,
}

/// The CDR encapsulation header for little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Serialises fields in one [`Flavor`].
#[derive(Debug, Clone)]
pub struct Writer {
    flavor: Flavor,
    buf: Vec<u8>,
    origin: usize,
}

impl Writer {
    /// An empty message in `flavor` (CDR starts with the encapsulation header).
    pub fn new(flavor: Flavor) -> Self {
        Self::with_capacity(flavor, 64)
    }

    /// As [`Writer::new`] with room for `capacity` bytes.
    pub fn with_capacity(flavor: Flavor, capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        if flavor == Flavor::Cdr {
            buf.extend_from_slice(&CDR_LE_HEADER);
        }
        let origin = buf.len();
        Self {
            flavor,
            buf,
            origin,
        }
    }

    /// The wire format.
    pub fn flavor(&self) -> Flavor {
        self.flavor
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        if self.flavor == Flavor::Cdr {
            let pos = self.buf.len() - self.origin;
            let pad = (n - pos % n) % n;
            self.buf.resize(self.buf.len() + pad, 0);
        }
    }

    /// `uint8` / `byte` / `char`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// `int8`.
    pub fn i8(&mut self, v: i8) {
        self.buf.push(v as u8);
    }

    /// `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `string` (UTF-8).
    pub fn string(&mut self, s: &str) {
        match self.flavor {
            Flavor::Ros1 => {
                self.u32(s.len() as u32);
                self.buf.extend_from_slice(s.as_bytes());
            }
            Flavor::Cdr => {
                self.u32(s.len() as u32 + 1);
                self.buf.extend_from_slice(s.as_bytes());
                self.buf.push(0);
            }
        }
    }

    /// The element count of a variable-length array.
    pub fn seq_len(&mut self, n: usize) {
        self.u32(n as u32);
    }

    /// `uint8[]` (count and bytes).
    pub fn bytes(&mut self, data: &[u8]) {
        self.seq_len(data.len());
        self.buf.extend_from_slice(data);
    }

    /// `int8[]` (count and bytes).
    pub fn i8s(&mut self, data: &[i8]) {
        self.seq_len(data.len());
        self.buf.extend(data.iter().map(|&v| v as u8));
    }

    /// `float64[]` (count and values).
    pub fn f64s(&mut self, data: &[f64]) {
        self.seq_len(data.len());
        for &v in data {
            self.f64(v);
        }
    }

    /// `float64[N]` (values only).
    pub fn f64_array(&mut self, data: &[f64]) {
        for &v in data {
            self.f64(v);
        }
    }

    /// `time` (ROS 1) / `builtin_interfaces/Time` (ROS 2); same 8 bytes in both.
    pub fn time(&mut self, t: crate::msg::Time) {
        self.i32(t.sec);
        self.u32(t.nanosec);
    }
}

/// Deserialises fields in one [`Flavor`]; every read is bounds-checked.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    flavor: Flavor,
    data: &'a [u8],
    pos: usize,
    origin: usize,
}

impl<'a> Reader<'a> {
    /// Reads `data` in `flavor` (CDR: checks and skips the encapsulation header).
    pub fn new(flavor: Flavor, data: &'a [u8]) -> Result<Self> {
        let origin = match flavor {
            Flavor::Ros1 => 0,
            Flavor::Cdr => {
                if data.len() < 4 {
                    return Err(RosError::Malformed(
                        "CDR payload shorter than its 4-byte encapsulation header".into(),
                    ));
                }
                if data[0..2] != CDR_LE_HEADER[0..2] {
                    return Err(RosError::Malformed(format!(
                        "CDR encapsulation {:02x} {:02x} is not little-endian plain CDR (00 01)",
                        data[0], data[1]
                    )));
                }
                4
            }
        };
        Ok(Self {
            flavor,
            data,
            pos: origin,
            origin,
        })
    }

    /// The wire format.
    pub fn flavor(&self) -> Flavor {
        self.flavor
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    fn align(&mut self, n: usize) {
        if self.flavor == Flavor::Cdr {
            let rel = self.pos - self.origin;
            self.pos = (self.pos + (n - rel % n) % n).min(self.data.len());
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        if self.remaining() < n {
            return Err(RosError::Malformed(format!(
                "message truncated reading {what}: needs {n} bytes at offset {}, {} left",
                self.pos,
                self.remaining()
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        self.align(N);
        let mut b = [0u8; N];
        b.copy_from_slice(self.take(N, what)?);
        Ok(b)
    }

    /// `uint8`.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1, "uint8")?[0])
    }

    /// `int8`.
    pub fn i8(&mut self) -> Result<i8> {
        Ok(self.take(1, "int8")?[0] as i8)
    }

    /// `bool`.
    pub fn bool(&mut self) -> Result<bool> {
        Ok(self.take(1, "bool")?[0] != 0)
    }

    /// `uint32`.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>("uint32")?))
    }

    /// `int32`.
    pub fn i32(&mut self) -> Result<i32> {
        Ok(i32::from_le_bytes(self.fixed::<4>("int32")?))
    }

    /// `float32`.
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.fixed::<4>("float32")?))
    }

    /// `float64`.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.fixed::<8>("float64")?))
    }

    /// `string` (must be UTF-8).
    pub fn string(&mut self) -> Result<String> {
        let n = self.u32()? as usize;
        let raw = self.take(n, "string")?;
        let raw = match self.flavor {
            Flavor::Ros1 => raw,
            Flavor::Cdr => match raw.split_last() {
                Some((0, rest)) => rest,
                Some(_) => {
                    return Err(RosError::Malformed(
                        "CDR string without its terminating NUL".into(),
                    ))
                }
                None => raw,
            },
        };
        String::from_utf8(raw.to_vec())
            .map_err(|_| RosError::Malformed("string is not valid UTF-8".into()))
    }

    /// The element count of a variable-length array, checked against the bytes left
    /// (each element is at least `min_element_bytes` long).
    pub fn seq_len(&mut self, min_element_bytes: usize) -> Result<usize> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_element_bytes.max(1)) > self.remaining() && min_element_bytes > 0 {
            return Err(RosError::Malformed(format!(
                "array of {n} elements does not fit in the {} bytes left",
                self.remaining()
            )));
        }
        Ok(n)
    }

    /// `uint8[]`.
    pub fn bytes(&mut self) -> Result<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n, "uint8[]")
    }

    /// `float64[]`.
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        let n = self.seq_len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    /// `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// `time` / `builtin_interfaces/Time`.
    pub fn time(&mut self) -> Result<crate::msg::Time> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        Ok(crate::msg::Time { sec, nanosec })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_the_end_of_the_encapsulation_header() {
        let mut w = Writer::new(Flavor::Cdr);
        w.u8(7);
        w.f64(1.0);
        w.string("ab");
        w.u32(5);
        let b = w.into_bytes();
        let mut expected = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        expected.extend_from_slice(&1.0f64.to_le_bytes());
        expected.extend_from_slice(&[3, 0, 0, 0, b'a', b'b', 0, 0]);
        expected.extend_from_slice(&[5, 0, 0, 0]);
        assert_eq!(b, expected);
        let mut r = Reader::new(Flavor::Cdr, &b).expect("header");
        assert_eq!(r.u8().expect("u8"), 7);
        assert_eq!(r.f64().expect("f64"), 1.0);
        assert_eq!(r.string().expect("string"), "ab");
        assert_eq!(r.u32().expect("u32"), 5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn ros1_has_no_padding_and_no_terminator() {
        let mut w = Writer::new(Flavor::Ros1);
        w.u8(7);
        w.f64(1.0);
        w.string("ab");
        let b = w.into_bytes();
        let mut expected = vec![7];
        expected.extend_from_slice(&1.0f64.to_le_bytes());
        expected.extend_from_slice(&[2, 0, 0, 0, b'a', b'b']);
        assert_eq!(b, expected);
    }

    #[test]
    fn truncated_and_oversized_inputs_are_errors() {
        let mut r = Reader::new(Flavor::Ros1, &[1, 0]).expect("ros1");
        assert!(matches!(r.u32(), Err(RosError::Malformed(_))));
        let mut r = Reader::new(Flavor::Ros1, &[255, 255, 255, 255, 1]).expect("ros1");
        assert!(matches!(r.bytes(), Err(RosError::Malformed(_))));
        assert!(Reader::new(Flavor::Cdr, &[0, 1]).is_err());
        assert!(Reader::new(Flavor::Cdr, &[1, 0, 0, 0]).is_err());
    }
}
