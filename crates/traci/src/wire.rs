//! The TraCI byte layer: typed values, command framing and message framing.
//!
//! Everything is big-endian. A *message* is an `i32` total length (counting itself) followed by
//! commands. A *command* is a `u8` length (counting the length byte and the id) + `u8` id + body;
//! when that exceeds 255 bytes it is written as a `0` byte, an `i32` length (counting the 0, the
//! four length bytes and the id), the id and the body. This module owns the encoding and the
//! decoding of both and of the typed values, and nothing about sockets.

use crate::error::TraciError;

/// Type tags of TraCI values.
pub mod tag {
    pub const POSITION_2D: u8 = 0x01;
    pub const POSITION_3D: u8 = 0x03;
    pub const POSITION_ROADMAP: u8 = 0x04;
    pub const POLYGON: u8 = 0x06;
    pub const UBYTE: u8 = 0x07;
    pub const BYTE: u8 = 0x08;
    pub const INT: u8 = 0x09;
    pub const DOUBLE: u8 = 0x0B;
    pub const STRING: u8 = 0x0C;
    pub const STRING_LIST: u8 = 0x0E;
    pub const COMPOUND: u8 = 0x0F;
    pub const DOUBLE_LIST: u8 = 0x10;
    pub const COLOR: u8 = 0x11;
}

/// A typed TraCI value, as it travels with its type tag.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    UByte(u8),
    Byte(i8),
    Int(i32),
    Double(f64),
    String(String),
    StringList(Vec<String>),
    Compound(Vec<Value>),
    DoubleList(Vec<f64>),
    /// RGBA.
    Color([u8; 4]),
    Position2D(f64, f64),
    Position3D(f64, f64, f64),
    /// Edge id, position on the lane, lane index.
    RoadMap(String, f64, u8),
    Polygon(Vec<(f64, f64)>),
}

impl Value {
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(v) => Some(*v),
            Value::Int(v) => Some(*v as f64),
            _ => None,
        }
    }
    pub fn as_i32(&self) -> Option<i32> {
        match self {
            Value::Int(v) => Some(*v),
            Value::UByte(v) => Some(*v as i32),
            Value::Byte(v) => Some(*v as i32),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }
    pub fn as_string_list(&self) -> Option<&[String]> {
        match self {
            Value::StringList(v) => Some(v),
            _ => None,
        }
    }
    pub fn as_position(&self) -> Option<(f64, f64)> {
        match self {
            Value::Position2D(x, y) => Some((*x, *y)),
            Value::Position3D(x, y, _) => Some((*x, *y)),
            _ => None,
        }
    }
    /// A short name of the value's type, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::UByte(_) => "ubyte",
            Value::Byte(_) => "byte",
            Value::Int(_) => "int",
            Value::Double(_) => "double",
            Value::String(_) => "string",
            Value::StringList(_) => "string list",
            Value::Compound(_) => "compound",
            Value::DoubleList(_) => "double list",
            Value::Color(_) => "colour",
            Value::Position2D(..) => "2D position",
            Value::Position3D(..) => "3D position",
            Value::RoadMap(..) => "road-map position",
            Value::Polygon(_) => "polygon",
        }
    }
}

/// Appends big-endian primitives and typed values to a byte buffer.
#[derive(Debug, Default, Clone)]
pub struct Writer {
    pub buf: Vec<u8>,
}

impl Writer {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.buf.extend_from_slice(&v.to_be_bytes());
        self
    }
    /// An untagged string: `i32` length + UTF-8 bytes.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.i32(s.len() as i32);
        self.buf.extend_from_slice(s.as_bytes());
        self
    }
    /// A tagged value.
    pub fn value(&mut self, v: &Value) -> &mut Self {
        match v {
            Value::UByte(x) => self.u8(tag::UBYTE).u8(*x),
            Value::Byte(x) => self.u8(tag::BYTE).u8(*x as u8),
            Value::Int(x) => self.u8(tag::INT).i32(*x),
            Value::Double(x) => self.u8(tag::DOUBLE).f64(*x),
            Value::String(s) => self.u8(tag::STRING).string(s),
            Value::StringList(l) => {
                self.u8(tag::STRING_LIST).i32(l.len() as i32);
                for s in l {
                    self.string(s);
                }
                self
            }
            Value::Compound(items) => {
                self.u8(tag::COMPOUND).i32(items.len() as i32);
                for item in items {
                    self.value(item);
                }
                self
            }
            Value::DoubleList(l) => {
                self.u8(tag::DOUBLE_LIST).i32(l.len() as i32);
                for x in l {
                    self.f64(*x);
                }
                self
            }
            Value::Color(c) => {
                self.u8(tag::COLOR);
                self.buf.extend_from_slice(c);
                self
            }
            Value::Position2D(x, y) => self.u8(tag::POSITION_2D).f64(*x).f64(*y),
            Value::Position3D(x, y, z) => self.u8(tag::POSITION_3D).f64(*x).f64(*y).f64(*z),
            Value::RoadMap(edge, pos, lane) => self.u8(tag::POSITION_ROADMAP).string(edge).f64(*pos).u8(*lane),
            Value::Polygon(points) => {
                self.u8(tag::POLYGON).u8(points.len() as u8);
                for (x, y) in points {
                    self.f64(*x).f64(*y);
                }
                self
            }
        }
    }
}

/// Frames one command (id + body) with the short or the long length header.
pub fn frame_command(out: &mut Vec<u8>, id: u8, body: &[u8]) {
    let short_len = 2 + body.len();
    if short_len <= 255 {
        out.push(short_len as u8);
    } else {
        out.push(0);
        out.extend_from_slice(&((short_len + 4) as i32).to_be_bytes());
    }
    out.push(id);
    out.extend_from_slice(body);
}

/// Frames a message: `i32` total length (counting itself) + the framed commands.
pub fn frame_message(commands: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(commands.len() + 4);
    out.extend_from_slice(&((commands.len() + 4) as i32).to_be_bytes());
    out.extend_from_slice(commands);
    out
}

/// Reads big-endian primitives and typed values from a received message body.
#[derive(Debug)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    pub fn position(&self) -> usize {
        self.pos
    }
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }
    pub fn is_empty(&self) -> bool {
        self.remaining() == 0
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], TraciError> {
        if self.remaining() < n {
            return Err(TraciError::Protocol(format!(
                "message ends after {} bytes, {} more needed at offset {}",
                self.data.len(),
                n,
                self.pos
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn skip(&mut self, n: usize) -> Result<(), TraciError> {
        self.take(n).map(|_| ())
    }
    pub fn u8(&mut self) -> Result<u8, TraciError> {
        Ok(self.take(1)?[0])
    }
    pub fn i32(&mut self) -> Result<i32, TraciError> {
        Ok(i32::from_be_bytes(self.take(4)?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64, TraciError> {
        Ok(f64::from_be_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn count(&mut self, what: &str) -> Result<usize, TraciError> {
        let n = self.i32()?;
        if n < 0 || n as usize > self.remaining() {
            return Err(TraciError::Protocol(format!("implausible {what} count {n}")));
        }
        Ok(n as usize)
    }
    pub fn string(&mut self) -> Result<String, TraciError> {
        let n = self.count("string length")?;
        let bytes = self.take(n)?;
        String::from_utf8(bytes.to_vec()).map_err(|_| TraciError::Protocol("string is not UTF-8".into()))
    }
    /// Reads a command header; returns (command id, body length).
    pub fn command_header(&mut self) -> Result<(u8, usize), TraciError> {
        let short = self.u8()? as usize;
        let (len, header) = if short == 0 { (self.i32()? as usize, 6) } else { (short, 2) };
        if len < header {
            return Err(TraciError::Protocol(format!("command length {len} below its header")));
        }
        let id = self.u8()?;
        Ok((id, len - header))
    }
    /// A tagged value.
    pub fn value(&mut self) -> Result<Value, TraciError> {
        let t = self.u8()?;
        self.value_of(t)
    }
    /// A value whose tag has already been read.
    pub fn value_of(&mut self, t: u8) -> Result<Value, TraciError> {
        Ok(match t {
            tag::UBYTE => Value::UByte(self.u8()?),
            tag::BYTE => Value::Byte(self.u8()? as i8),
            tag::INT => Value::Int(self.i32()?),
            tag::DOUBLE => Value::Double(self.f64()?),
            tag::STRING => Value::String(self.string()?),
            tag::STRING_LIST => {
                let n = self.count("string list")?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.string()?);
                }
                Value::StringList(v)
            }
            tag::COMPOUND => {
                let n = self.count("compound")?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.value()?);
                }
                Value::Compound(v)
            }
            tag::DOUBLE_LIST => {
                let n = self.count("double list")?;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push(self.f64()?);
                }
                Value::DoubleList(v)
            }
            tag::COLOR => {
                let c = self.take(4)?;
                Value::Color([c[0], c[1], c[2], c[3]])
            }
            tag::POSITION_2D => Value::Position2D(self.f64()?, self.f64()?),
            tag::POSITION_3D => Value::Position3D(self.f64()?, self.f64()?, self.f64()?),
            tag::POSITION_ROADMAP => Value::RoadMap(self.string()?, self.f64()?, self.u8()?),
            tag::POLYGON => {
                let n = self.u8()? as usize;
                let mut v = Vec::with_capacity(n);
                for _ in 0..n {
                    v.push((self.f64()?, self.f64()?));
                }
                Value::Polygon(v)
            }
            other => {
                return Err(TraciError::Protocol(format!(
                    "unknown value type 0x{other:02x} at offset {}",
                    self.pos - 1
                )))
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_command_frame_counts_length_and_id() {
        // simulationStep(0.0): len 1+1+8 = 10, id 0x02, tagged? no: plain double.
        let mut out = Vec::new();
        let mut w = Writer::new();
        w.f64(0.0);
        frame_command(&mut out, 0x02, &w.buf);
        assert_eq!(out, vec![10, 0x02, 0, 0, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn long_command_frame_uses_zero_and_i32_length() {
        let body = vec![0xAAu8; 300];
        let mut out = Vec::new();
        frame_command(&mut out, 0x01, &body);
        // 0, then i32 = 1 + 4 + 1 + 300 = 306 = 0x0132, then id.
        assert_eq!(&out[..6], &[0, 0, 0, 0x01, 0x32, 0x01]);
        assert_eq!(out.len(), 306);
        let mut r = Reader::new(&out);
        assert_eq!(r.command_header().unwrap(), (0x01, 300));
    }

    #[test]
    fn message_length_counts_itself() {
        let msg = frame_message(&[2, 0x00]);
        assert_eq!(msg, vec![0, 0, 0, 6, 2, 0x00]);
    }

    #[test]
    fn typed_values_encode_byte_exact() {
        let mut w = Writer::new();
        w.value(&Value::Double(1.5));
        // 1.5 = 0x3FF8000000000000
        assert_eq!(w.buf, vec![0x0B, 0x3F, 0xF8, 0, 0, 0, 0, 0, 0]);

        let mut w = Writer::new();
        w.value(&Value::Int(-2));
        assert_eq!(w.buf, vec![0x09, 0xFF, 0xFF, 0xFF, 0xFE]);

        let mut w = Writer::new();
        w.value(&Value::String("ego".into()));
        assert_eq!(w.buf, vec![0x0C, 0, 0, 0, 3, b'e', b'g', b'o']);

        let mut w = Writer::new();
        w.value(&Value::StringList(vec!["a".into(), "bc".into()]));
        assert_eq!(w.buf, vec![0x0E, 0, 0, 0, 2, 0, 0, 0, 1, b'a', 0, 0, 0, 2, b'b', b'c']);

        let mut w = Writer::new();
        w.value(&Value::Color([255, 0, 0, 255]));
        assert_eq!(w.buf, vec![0x11, 255, 0, 0, 255]);

        let mut w = Writer::new();
        w.value(&Value::Compound(vec![Value::Byte(-1), Value::UByte(7)]));
        assert_eq!(w.buf, vec![0x0F, 0, 0, 0, 2, 0x08, 0xFF, 0x07, 7]);
    }

    #[test]
    fn typed_values_round_trip() {
        let values = vec![
            Value::UByte(3),
            Value::Byte(-4),
            Value::Int(123456),
            Value::Double(-0.25),
            Value::String("südlich".into()),
            Value::StringList(vec![]),
            Value::Compound(vec![Value::String("r".into()), Value::Int(1)]),
            Value::DoubleList(vec![1.0, 2.0]),
            Value::Color([1, 2, 3, 4]),
            Value::Position2D(10.0, -5.5),
            Value::Position3D(1.0, 2.0, 3.0),
            Value::RoadMap("e1".into(), 12.5, 1),
            Value::Polygon(vec![(0.0, 0.0), (1.0, 1.0)]),
        ];
        let mut w = Writer::new();
        for v in &values {
            w.value(v);
        }
        let mut r = Reader::new(&w.buf);
        for v in &values {
            assert_eq!(&r.value().unwrap(), v);
        }
        assert!(r.is_empty());
    }

    #[test]
    fn truncated_input_is_a_protocol_error() {
        let mut r = Reader::new(&[0x0B, 0x3F]);
        let err = r.value().unwrap_err();
        assert!(matches!(err, TraciError::Protocol(_)), "{err}");
    }

    #[test]
    fn unknown_type_tag_is_named() {
        let mut r = Reader::new(&[0x55]);
        let msg = r.value().unwrap_err().to_string();
        assert!(msg.contains("0x55"), "{msg}");
    }
}
