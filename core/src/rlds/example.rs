//! `tf.train.Example` decoding (and encoding, for tests and tools) with `prost`. The three messages
//! of `tensorflow/core/example/{example,feature}.proto` are derived here by hand (no `protoc`):
//! `Example { Features features = 1 }`, `Features { map<string, Feature> feature = 1 }`,
//! `Feature { oneof kind { BytesList bytes_list = 1; FloatList float_list = 2; Int64List int64_list = 3 } }`.
//! Repeated floats and int64s decode both packed and unpacked (prost accepts either); unknown fields
//! are skipped.

use std::collections::BTreeMap;

use prost::Message;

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
    #[error("not a tf.train.Example protobuf: {0}")]
    Protobuf(#[from] prost::DecodeError),
}

/// The wire messages, as in `feature.proto` / `example.proto`.
mod wire {
    use std::collections::HashMap;

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Example {
        #[prost(message, optional, tag = "1")]
        pub features: Option<Features>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Features {
        #[prost(map = "string, message", tag = "1")]
        pub feature: HashMap<String, Feature>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Feature {
        #[prost(oneof = "Kind", tags = "1, 2, 3")]
        pub kind: Option<Kind>,
    }

    #[derive(Clone, PartialEq, prost::Oneof)]
    pub enum Kind {
        #[prost(message, tag = "1")]
        Bytes(BytesList),
        #[prost(message, tag = "2")]
        Float(FloatList),
        #[prost(message, tag = "3")]
        Int64(Int64List),
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct BytesList {
        #[prost(bytes = "vec", repeated, tag = "1")]
        pub value: Vec<Vec<u8>>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct FloatList {
        #[prost(float, repeated, tag = "1")]
        pub value: Vec<f32>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Int64List {
        #[prost(int64, repeated, tag = "1")]
        pub value: Vec<i64>,
    }

    /// The same lists written unpacked (one key per value), as older writers do.
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct FloatListUnpacked {
        #[prost(float, repeated, packed = "false", tag = "1")]
        pub value: Vec<f32>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Int64ListUnpacked {
        #[prost(int64, repeated, packed = "false", tag = "1")]
        pub value: Vec<i64>,
    }
}

impl Example {
    /// Decodes a serialized `tf.train.Example`. A feature with no kind set decodes as empty bytes.
    pub fn decode(buf: &[u8]) -> Result<Self, ExampleError> {
        let ex = wire::Example::decode(buf)?;
        let features = ex
            .features
            .map(|f| f.feature)
            .unwrap_or_default()
            .into_iter()
            .map(|(name, f)| {
                let v = match f.kind {
                    Some(wire::Kind::Bytes(l)) => Feature::Bytes(l.value),
                    Some(wire::Kind::Float(l)) => Feature::Float(l.value),
                    Some(wire::Kind::Int64(l)) => Feature::Int64(l.value),
                    None => Feature::Bytes(Vec::new()),
                };
                (name, v)
            })
            .collect();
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
        let feature = self
            .features
            .iter()
            .map(|(name, f)| {
                let kind = match f {
                    Feature::Bytes(v) => wire::Kind::Bytes(wire::BytesList { value: v.clone() }),
                    Feature::Float(v) => wire::Kind::Float(wire::FloatList { value: v.clone() }),
                    Feature::Int64(v) => wire::Kind::Int64(wire::Int64List { value: v.clone() }),
                };
                (name.clone(), wire::Feature { kind: Some(kind) })
            })
            .collect();
        let ex = wire::Example {
            features: Some(wire::Features { feature }),
        };
        let bytes = ex.encode_to_vec();
        if packed {
            return bytes;
        }
        // Unpacked: re-encode each list with the unpacked message (same field numbers).
        let mut out = Vec::new();
        let mut features = Vec::new();
        for (name, f) in &self.features {
            let list = match f {
                Feature::Bytes(v) => wire::BytesList { value: v.clone() }.encode_to_vec(),
                Feature::Float(v) => wire::FloatListUnpacked { value: v.clone() }.encode_to_vec(),
                Feature::Int64(v) => wire::Int64ListUnpacked { value: v.clone() }.encode_to_vec(),
            };
            let tag = match f {
                Feature::Bytes(_) => 1,
                Feature::Float(_) => 2,
                Feature::Int64(_) => 3,
            };
            let mut feat = Vec::new();
            put_len_field(&mut feat, tag, &list);
            let mut entry = Vec::new();
            put_len_field(&mut entry, 1, name.as_bytes());
            put_len_field(&mut entry, 2, &feat);
            put_len_field(&mut features, 1, &entry);
        }
        put_len_field(&mut out, 1, &features);
        out
    }
}

fn put_len_field(out: &mut Vec<u8>, field: u32, data: &[u8]) {
    prost::encoding::encode_key(field, prost::encoding::WireType::LengthDelimited, out);
    prost::encoding::encode_varint(data.len() as u64, out);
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
            Err(ExampleError::Protobuf(_))
        ));
    }
}
