//! Byte planes: a lossless reordering of a checkpoint's bytes that compresses better.
//!
//! The bundled checkpoints are embedded in the binary, and on the web the binary is the download
//! (brotli-compressed by the server). In an array of 16-bit floats the high bytes (sign, exponent)
//! repeat a lot and the low bytes (mantissa) are close to random; interleaved, the compressor sees
//! neither pattern well. Storing byte 0 of every element, then byte 1 of every element, ... (one
//! "plane" per byte of an element) lets it: two planes for the f16 flow checkpoint, four for the
//! f32 refiner (`scripts/build-web.sh` prints the compressed sizes). [`join`] restores the original
//! bytes exactly, so the model loads and computes the same as from the file.
//!
//! For a safetensors file only the tensor data is split; the header (8 bytes of length, then JSON)
//! stays in front, unchanged, so [`join_safetensors`] can find where the data starts. This file is
//! also compiled into the build scripts (`core/build.rs`, `app/build.rs`), so it uses `std` only.

/// `bytes[..offset]` unchanged, then plane 0 (the bytes at `offset + i` with `i % planes == 0`),
/// plane 1, and so on. `planes` of 0 or 1, or an offset past the end, copy the bytes.
pub fn split(bytes: &[u8], offset: usize, planes: usize) -> Vec<u8> {
    let offset = offset.min(bytes.len());
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&bytes[..offset]);
    let data = &bytes[offset..];
    for p in 0..planes.max(1) {
        out.extend(data.iter().skip(p).step_by(planes.max(1)));
    }
    out
}

/// The inverse of [`split`] with the same `offset` and `planes`.
pub fn join(planar: &[u8], offset: usize, planes: usize) -> Vec<u8> {
    let offset = offset.min(planar.len());
    let planes = planes.max(1);
    let mut out = planar.to_vec();
    let data = &planar[offset..];
    let n = data.len();
    let mut start = 0;
    for p in 0..planes {
        // Plane p holds the elements at p, p + planes, ... of the data.
        let len = if p < n { (n - p).div_ceil(planes) } else { 0 };
        for (j, &b) in data[start..start + len].iter().enumerate() {
            out[offset + p + j * planes] = b;
        }
        start += len;
    }
    out
}

/// Where a safetensors file's tensor data starts (8 + the header's length), if the file is long
/// enough to hold its header.
pub fn safetensors_data_offset(bytes: &[u8]) -> Option<usize> {
    let len: [u8; 8] = bytes.get(..8)?.try_into().ok()?;
    let offset = usize::try_from(u64::from_le_bytes(len))
        .ok()?
        .checked_add(8)?;
    (offset <= bytes.len()).then_some(offset)
}

/// [`split`] of a safetensors file's tensor data (the header stays in front). A file without a
/// valid header is split from its start.
pub fn split_safetensors(bytes: &[u8], planes: usize) -> Vec<u8> {
    split(bytes, safetensors_data_offset(bytes).unwrap_or(0), planes)
}

/// The inverse of [`split_safetensors`].
pub fn join_safetensors(planar: &[u8], planes: usize) -> Vec<u8> {
    join(planar, safetensors_data_offset(planar).unwrap_or(0), planes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(n: usize, seed: u32) -> Vec<u8> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1664525).wrapping_add(1013904223);
                (x >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn join_restores_every_split() {
        for n in [0, 1, 2, 3, 7, 8, 100, 1001] {
            let b = bytes(n, n as u32 + 1);
            for planes in 0..6 {
                for offset in [0, 1, 5, n, n + 3] {
                    let s = split(&b, offset, planes);
                    assert_eq!(s.len(), b.len());
                    assert_eq!(
                        join(&s, offset, planes),
                        b,
                        "n {n} planes {planes} offset {offset}"
                    );
                }
            }
        }
    }

    #[test]
    fn planes_group_the_bytes_of_each_element() {
        // Two header bytes, then three 16-bit elements (lo, hi).
        let b = [9, 9, 1, 0x10, 2, 0x20, 3, 0x30];
        assert_eq!(split(&b, 2, 2), vec![9, 9, 1, 2, 3, 0x10, 0x20, 0x30]);
        assert_eq!(split(&b, 2, 1), b.to_vec());
    }

    #[test]
    fn safetensors_header_stays_in_front() {
        let header = br#"{"a":{"dtype":"F16","shape":[2],"data_offsets":[0,4]}}"#;
        let mut file = (header.len() as u64).to_le_bytes().to_vec();
        file.extend_from_slice(header);
        file.extend_from_slice(&[1, 0xa, 2, 0xb]);
        assert_eq!(safetensors_data_offset(&file), Some(8 + header.len()));
        let s = split_safetensors(&file, 2);
        assert_eq!(&s[..8 + header.len()], &file[..8 + header.len()]);
        assert_eq!(&s[8 + header.len()..], &[1, 2, 0xa, 0xb]);
        assert_eq!(join_safetensors(&s, 2), file);
        // A header length past the end is not a header.
        assert_eq!(safetensors_data_offset(&[255; 8]), None);
        assert_eq!(safetensors_data_offset(&[1, 2]), None);
    }
}
