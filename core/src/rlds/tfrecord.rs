//! TFRecord framing: `u64 length (LE)`, `u32 masked crc32c(length)`, payload, `u32 masked crc32c(payload)`.
//! The checksum is CRC-32C (Castagnoli) from the `crc32c` crate. A record's length is checked
//! against [`MAX_RECORD_BYTES`] and, when the file's size is known ([`TfRecordReader::with_len`]),
//! against the bytes left in the file before anything is allocated; the payload is then read in
//! 1 MiB pieces.

use std::io::{Read, Write};

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TfRecordError {
    #[error("record {index} at byte {offset}: cannot read: {source}")]
    Io {
        index: usize,
        offset: u64,
        source: std::io::Error,
    },
    #[error("record {index} at byte {offset}: file ends inside the record ({what})")]
    Truncated {
        index: usize,
        offset: u64,
        what: &'static str,
    },
    #[error("record {index} at byte {offset}: {what} checksum mismatch (stored {stored:#010x}, computed {computed:#010x}); the file is corrupt or not a TFRecord")]
    Checksum {
        index: usize,
        offset: u64,
        what: &'static str,
        stored: u32,
        computed: u32,
    },
    #[error("record {index} at byte {offset}: length {length} is implausibly large (limit {MAX_RECORD_BYTES} bytes)")]
    TooLong {
        index: usize,
        offset: u64,
        length: u64,
    },
    #[error("record {index} at byte {offset}: length {length} runs past the end of the file ({left} bytes left after the header)")]
    PastEnd {
        index: usize,
        offset: u64,
        length: u64,
        left: u64,
    },
}

/// CRC-32C (Castagnoli) of `data`, from the `crc32c` crate.
pub fn crc32c(data: &[u8]) -> u32 {
    ::crc32c::crc32c(data)
}

/// TFRecord's masked CRC: rotate right by 15 and add a constant.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

/// Records larger than this are rejected as corrupt (256 MiB; an RLDS episode is a few MiB).
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// The payload is read in pieces of at most this size, so memory follows the bytes actually
/// present, never the length field alone.
const READ_CHUNK_BYTES: usize = 1 << 20;

/// Reads records one by one, checking both checksums.
pub struct TfRecordReader<R: Read> {
    reader: R,
    index: usize,
    offset: u64,
    failed: bool,
    /// Total length of the input, when known.
    len: Option<u64>,
}

impl<R: Read> TfRecordReader<R> {
    pub fn new(reader: R) -> Self {
        Self {
            reader,
            index: 0,
            offset: 0,
            failed: false,
            len: None,
        }
    }

    /// A reader over an input of `len` bytes (a file's size): lengths past the end are errors
    /// before any allocation.
    pub fn with_len(reader: R, len: u64) -> Self {
        Self {
            len: Some(len),
            ..Self::new(reader)
        }
    }

    /// Fills `buf`; `Ok(false)` on a clean end of file before the first byte.
    fn read_exact_or_eof(
        &mut self,
        buf: &mut [u8],
        what: &'static str,
        eof_ok: bool,
    ) -> Result<bool, TfRecordError> {
        let mut filled = 0;
        while filled < buf.len() {
            match self.reader.read(&mut buf[filled..]) {
                Ok(0) => {
                    if filled == 0 && eof_ok {
                        return Ok(false);
                    }
                    return Err(TfRecordError::Truncated {
                        index: self.index,
                        offset: self.offset,
                        what,
                    });
                }
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(TfRecordError::Io {
                        index: self.index,
                        offset: self.offset,
                        source,
                    })
                }
            }
        }
        Ok(true)
    }

    /// The next record's payload; `None` at the end of the file.
    pub fn next_record(&mut self) -> Result<Option<Vec<u8>>, TfRecordError> {
        let mut header = [0u8; 12];
        if !self.read_exact_or_eof(&mut header, "length header", true)? {
            return Ok(None);
        }
        let (len_bytes, crc_bytes) = header.split_at(8);
        let length = u64::from_le_bytes(len_bytes.try_into().unwrap_or([0; 8]));
        let stored = u32::from_le_bytes(crc_bytes.try_into().unwrap_or([0; 4]));
        let computed = masked_crc32c(len_bytes);
        if stored != computed {
            return Err(TfRecordError::Checksum {
                index: self.index,
                offset: self.offset,
                what: "length",
                stored,
                computed,
            });
        }
        if length > MAX_RECORD_BYTES {
            return Err(TfRecordError::TooLong {
                index: self.index,
                offset: self.offset,
                length,
            });
        }
        if let Some(total) = self.len {
            let left = total.saturating_sub(self.offset + 12);
            if length.saturating_add(4) > left {
                return Err(TfRecordError::PastEnd {
                    index: self.index,
                    offset: self.offset,
                    length,
                    left,
                });
            }
        }
        let mut payload = Vec::new();
        let mut chunk = vec![0u8; READ_CHUNK_BYTES.min(length as usize)];
        let mut remaining = length as usize;
        while remaining > 0 {
            let n = remaining.min(chunk.len());
            self.read_exact_or_eof(&mut chunk[..n], "payload", false)?;
            payload.extend_from_slice(&chunk[..n]);
            remaining -= n;
        }
        let mut footer = [0u8; 4];
        self.read_exact_or_eof(&mut footer, "payload checksum", false)?;
        let stored = u32::from_le_bytes(footer);
        let computed = masked_crc32c(&payload);
        if stored != computed {
            return Err(TfRecordError::Checksum {
                index: self.index,
                offset: self.offset,
                what: "payload",
                stored,
                computed,
            });
        }
        self.index += 1;
        self.offset += 16 + length;
        Ok(Some(payload))
    }
}

impl<R: Read> Iterator for TfRecordReader<R> {
    type Item = Result<Vec<u8>, TfRecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let r = self.next_record().transpose();
        if matches!(r, Some(Err(_))) {
            self.failed = true;
        }
        r
    }
}

/// Writes one record with its checksums.
pub fn write_record(w: &mut impl Write, payload: &[u8]) -> std::io::Result<()> {
    let len = (payload.len() as u64).to_le_bytes();
    w.write_all(&len)?;
    w.write_all(&masked_crc32c(&len).to_le_bytes())?;
    w.write_all(payload)?;
    w.write_all(&masked_crc32c(payload).to_le_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_known_vectors() {
        // RFC 3720 B.4 test vectors and the classic check value.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
    }

    #[test]
    fn a_huge_length_field_allocates_nothing() {
        // 16 bytes claiming a 200 MiB payload: without the file size the reader fails when the
        // bytes run out, having allocated one 1 MiB piece; with it, before reading at all.
        let len = (200u64 << 20).to_le_bytes();
        let mut buf = len.to_vec();
        buf.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
        buf.extend_from_slice(&[0; 4]);
        let e = TfRecordReader::new(&buf[..]).next().unwrap().unwrap_err();
        assert!(
            matches!(
                e,
                TfRecordError::Truncated {
                    what: "payload",
                    ..
                }
            ),
            "{e}"
        );
        let e = TfRecordReader::with_len(&buf[..], buf.len() as u64)
            .next()
            .unwrap()
            .unwrap_err();
        assert!(matches!(e, TfRecordError::PastEnd { left: 4, .. }), "{e}");
        let len = u64::MAX.to_le_bytes();
        let mut buf = len.to_vec();
        buf.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
        let e = TfRecordReader::new(&buf[..]).next().unwrap().unwrap_err();
        assert!(matches!(e, TfRecordError::TooLong { .. }), "{e}");
    }

    #[test]
    fn records_round_trip_and_corruption_is_detected() {
        let mut buf = Vec::new();
        write_record(&mut buf, b"hello").unwrap();
        write_record(&mut buf, b"").unwrap();
        write_record(&mut buf, &[7u8; 1000]).unwrap();
        let recs: Vec<Vec<u8>> = TfRecordReader::new(&buf[..])
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(recs, vec![b"hello".to_vec(), vec![], vec![7u8; 1000]]);

        let mut bad = buf.clone();
        bad[14] ^= 1; // inside the first payload
        let err = TfRecordReader::new(&bad[..]).next().unwrap().unwrap_err();
        assert!(
            matches!(
                err,
                TfRecordError::Checksum {
                    what: "payload",
                    index: 0,
                    ..
                }
            ),
            "{err}"
        );

        let mut bad = buf.clone();
        bad[0] ^= 1; // the length
        assert!(matches!(
            TfRecordReader::new(&bad[..]).next().unwrap(),
            Err(TfRecordError::Checksum { what: "length", .. })
        ));

        let truncated = &buf[..buf.len() - 3];
        let results: Vec<_> = TfRecordReader::new(truncated).collect();
        assert_eq!(results.len(), 3);
        assert!(matches!(
            results[2],
            Err(TfRecordError::Truncated { index: 2, .. })
        ));
    }
}
