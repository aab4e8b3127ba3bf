//! A minimal protobuf decoder (and encoder, for tests and tools) for `tf.train.Example`:
//! `Example { Features features = 1 }`, `Features { map<string, Feature> feature = 1 }`,
//! `Feature { oneof { BytesList bytes_list = 1; FloatList float_list = 2; Int64List int64_list = 3 } }`.
//! Repeated floats and int64s are read both packed and unpacked; unknown fields are skipped.

use std::collections::BTreeMap;

/// One feature's values.
#[derive(Clone, Debug, PartialEq)]
pub enum Feature {
    Bytes(Vec<Vec<u8>>),
    Float(Vec<f32>),
    Int64(Vec<i64>),
}

/// A decoded `tf.train.Example`, features by name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Example {
    pub features: BTreeMap<String, Feature>,
}

/// Why a payload is not a valid `tf.train.Example`.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExampleError {
    #[error("protobuf ends inside {0}")]
    Truncated(&'static str),
    #[error("varint longer than 10 bytes in {0}")]
    BadVarint(&'static str),
    #[error("unsupported protobuf wire type {wire} (field {field}) in {within}")]
    WireType {
        wire: u64,
        field: u64,
        within: &'static str,
    },
    #[error("feature name is not UTF-8")]
    BadKey,
}

struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Cursor<'a> {
    fn new(buf: &'a [u8], what: &'static str) -> Self {
        Self { buf, pos: 0, what }
    }

    fn done(&self) -> bool {
        self.pos >= self.buf.len()
    }

    fn varint(&mut self) -> Result<u64, ExampleError> {
        let mut v = 0u64;
        for i in 0..10 {
            let b = *self
                .buf
                .get(self.pos)
                .ok_or(ExampleError::Truncated(self.what))?;
            self.pos += 1;
            v |= ((b & 0x7F) as u64) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(ExampleError::BadVarint(self.what))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], ExampleError> {
        let end = self
            .pos
            .checked_add(n)
            .ok_or(ExampleError::Truncated(self.what))?;
        let s = self
            .buf
            .get(self.pos..end)
            .ok_or(ExampleError::Truncated(self.what))?;
        self.pos = end;
        Ok(s)
    }

    fn len_delimited(&mut self) -> Result<&'a [u8], ExampleError> {
        let n = self.varint()?;
        self.take(usize::try_from(n).map_err(|_| ExampleError::Truncated(self.what))?)
    }

    /// `(field number, wire type)`.
    fn key(&mut self) -> Result<(u64, u64), ExampleError> {
        let k = self.varint()?;
        Ok((k >> 3, k & 7))
    }

    fn skip(&mut self, field: u64, wire: u64) -> Result<(), ExampleError> {
        match wire {
            0 => self.varint().map(|_| ()),
            1 => self.take(8).map(|_| ()),
            2 => self.len_delimited().map(|_| ()),
            5 => self.take(4).map(|_| ()),
            _ => Err(ExampleError::WireType {
                wire,
                field,
                within: self.what,
            }),
        }
    }
}

fn decode_bytes_list(buf: &[u8]) -> Result<Vec<Vec<u8>>, ExampleError> {
    let mut c = Cursor::new(buf, "BytesList");
    let mut out = Vec::new();
    while !c.done() {
        match c.key()? {
            (1, 2) => out.push(c.len_delimited()?.to_vec()),
            (f, w) => c.skip(f, w)?,
        }
    }
    Ok(out)
}

fn decode_float_list(buf: &[u8]) -> Result<Vec<f32>, ExampleError> {
    let mut c = Cursor::new(buf, "FloatList");
    let mut out = Vec::new();
    while !c.done() {
        match c.key()? {
            (1, 2) => {
                let packed = c.len_delimited()?;
                if packed.len() % 4 != 0 {
                    return Err(ExampleError::Truncated("packed FloatList"));
                }
                out.extend(
                    packed
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
            }
            (1, 5) => {
                let b = c.take(4)?;
                out.push(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            }
            (f, w) => c.skip(f, w)?,
        }
    }
    Ok(out)
}

fn decode_int64_list(buf: &[u8]) -> Result<Vec<i64>, ExampleError> {
    let mut c = Cursor::new(buf, "Int64List");
    let mut out = Vec::new();
    while !c.done() {
        match c.key()? {
            (1, 2) => {
                let mut p = Cursor::new(c.len_delimited()?, "packed Int64List");
                while !p.done() {
                    out.push(p.varint()? as i64);
                }
            }
            (1, 0) => out.push(c.varint()? as i64),
            (f, w) => c.skip(f, w)?,
        }
    }
    Ok(out)
}

fn decode_feature(buf: &[u8]) -> Result<Feature, ExampleError> {
    let mut c = Cursor::new(buf, "Feature");
    // An empty Feature (no kind set) reads as an empty bytes list.
    let mut feature = Feature::Bytes(Vec::new());
    while !c.done() {
        match c.key()? {
            (1, 2) => feature = Feature::Bytes(decode_bytes_list(c.len_delimited()?)?),
            (2, 2) => feature = Feature::Float(decode_float_list(c.len_delimited()?)?),
            (3, 2) => feature = Feature::Int64(decode_int64_list(c.len_delimited()?)?),
            (f, w) => c.skip(f, w)?,
        }
    }
    Ok(feature)
}

fn decode_features(buf: &[u8], out: &mut BTreeMap<String, Feature>) -> Result<(), ExampleError> {
    let mut c = Cursor::new(buf, "Features");
    while !c.done() {
        match c.key()? {
            (1, 2) => {
                let mut e = Cursor::new(c.len_delimited()?, "Features map entry");
                let mut key = String::new();
                let mut value = Feature::Bytes(Vec::new());
                while !e.done() {
                    match e.key()? {
                        (1, 2) => {
                            key = String::from_utf8(e.len_delimited()?.to_vec())
                                .map_err(|_| ExampleError::BadKey)?
                        }
                        (2, 2) => value = decode_feature(e.len_delimited()?)?,
                        (f, w) => e.skip(f, w)?,
                    }
                }
                out.insert(key, value);
            }
            (f, w) => c.skip(f, w)?,
        }
    }
    Ok(())
}

impl Example {
    /// Decodes a serialized `tf.train.Example`.
    pub fn decode(buf: &[u8]) -> Result<Self, ExampleError> {
        let mut c = Cursor::new(buf, "Example");
        let mut features = BTreeMap::new();
        while !c.done() {
            match c.key()? {
                (1, 2) => decode_features(c.len_delimited()?, &mut features)?,
                (f, w) => c.skip(f, w)?,
            }
        }
        Ok(Self { features })
    }

    /// The byte strings of a bytes feature.
    pub fn bytes(&self, name: &str) -> Option<&[Vec<u8>]> {
        match self.features.get(name)? {
            Feature::Bytes(v) => Some(v),
            _ => None,
        }
    }

    pub fn floats(&self, name: &str) -> Option<&[f32]> {
        match self.features.get(name)? {
            Feature::Float(v) => Some(v),
            _ => None,
        }
    }

    pub fn int64s(&self, name: &str) -> Option<&[i64]> {
        match self.features.get(name)? {
            Feature::Int64(v) => Some(v),
            _ => None,
        }
    }

    /// Serializes the example; `packed` selects packed or unpacked repeated scalars.
    pub fn encode(&self, packed: bool) -> Vec<u8> {
        let mut features = Vec::new();
        for (name, feature) in &self.features {
            let mut list = Vec::new();
            let kind = match feature {
                Feature::Bytes(v) => {
                    for b in v {
                        put_len_field(&mut list, 1, b);
                    }
                    1
                }
                Feature::Float(v) => {
                    if packed {
                        let raw: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
                        put_len_field(&mut list, 1, &raw);
                    } else {
                        for f in v {
                            put_varint(&mut list, (1 << 3) | 5);
                            list.extend_from_slice(&f.to_le_bytes());
                        }
                    }
                    2
                }
                Feature::Int64(v) => {
                    if packed {
                        let mut raw = Vec::new();
                        for &i in v {
                            put_varint(&mut raw, i as u64);
                        }
                        put_len_field(&mut list, 1, &raw);
                    } else {
                        for &i in v {
                            put_varint(&mut list, 1 << 3);
                            put_varint(&mut list, i as u64);
                        }
                    }
                    3
                }
            };
            let mut feat = Vec::new();
            put_len_field(&mut feat, kind, &list);
            let mut entry = Vec::new();
            put_len_field(&mut entry, 1, name.as_bytes());
            put_len_field(&mut entry, 2, &feat);
            put_len_field(&mut features, 1, &entry);
        }
        let mut out = Vec::new();
        put_len_field(&mut out, 1, &features);
        out
    }
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7F) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_len_field(out: &mut Vec<u8>, field: u64, data: &[u8]) {
    put_varint(out, (field << 3) | 2);
    put_varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Example {
        let mut features = BTreeMap::new();
        features.insert(
            "steps/language_instruction".into(),
            Feature::Bytes(vec![b"put carrot on plate".to_vec(), vec![]]),
        );
        features.insert("steps/action".into(), Feature::Float(vec![0.5, -1.25, 3.0]));
        features.insert("steps/is_first".into(), Feature::Int64(vec![1, 0, -7, 300]));
        Example { features }
    }

    #[test]
    fn packed_and_unpacked_round_trip() {
        for packed in [true, false] {
            let bytes = sample().encode(packed);
            let back = Example::decode(&bytes).unwrap();
            assert_eq!(back, sample(), "packed = {packed}");
            assert_eq!(back.floats("steps/action").unwrap()[1], -1.25);
            assert_eq!(back.int64s("steps/is_first").unwrap()[2], -7);
        }
    }

    #[test]
    fn hand_written_bytes_decode() {
        // Example{features{feature{key:"a" value{int64_list{value:[150]}}}}} written out by hand,
        // with the int64 unpacked (field 1, varint 150 = 0x96 0x01).
        let bytes = [
            0x0A, 0x0C, 0x0A, 0x0A, 0x0A, 0x01, b'a', 0x12, 0x05, 0x1A, 0x03, 0x08, 0x96, 0x01,
        ];
        let ex = Example::decode(&bytes).unwrap();
        assert_eq!(ex.int64s("a"), Some(&[150i64][..]));
    }

    #[test]
    fn truncated_input_is_an_error() {
        let bytes = sample().encode(true);
        assert!(matches!(
            Example::decode(&bytes[..bytes.len() - 2]),
            Err(ExampleError::Truncated(_))
        ));
    }
}
