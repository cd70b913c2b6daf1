//! numpy's `.npy` format for little-endian float arrays: written as version 1.0 float32 (what
//! `numpy.load` reads without options), read from versions 1–3 as float32 or float64 (what
//! `numpy.save` writes by default), in C order.

use std::io::Write;

/// Shape and data length disagree, the bytes are not an array this reads, or I/O failed.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The bytes are not a `.npy` array of a kind this reads: what is wrong.
    #[error("npy: {0}")]
    Format(String),
    /// `data.len()` is not the product of `shape`.
    #[error("npy: {len} values do not fill shape {shape:?}")]
    Shape {
        /// Values given.
        len: usize,
        /// Shape given.
        shape: Vec<usize>,
    },
    /// Writing failed.
    #[error("npy: {0}")]
    Io(#[from] std::io::Error),
}

/// Writes `data` (C order) with `shape` as a `<f4` array.
pub fn write_npy_f32(mut out: impl Write, shape: &[usize], data: &[f32]) -> Result<(), NpyError> {
    if shape.iter().product::<usize>() != data.len() {
        return Err(NpyError::Shape { len: data.len(), shape: shape.to_vec() });
    }
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {dims}, }}");
    // Magic (6) + version (2) + header length (2) + header + '\n' is padded to 64 bytes.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    out.write_all(b"\x93NUMPY\x01\x00")?;
    out.write_all(&(header.len() as u16).to_le_bytes())?;
    out.write_all(header.as_bytes())?;
    let mut bytes = Vec::with_capacity(data.len() * 4);
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    out.write_all(&bytes)?;
    Ok(())
}

/// An array read by [`read_npy_f32`]: its shape and its values in C order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Extent of each axis.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values, the last axis fastest.
    pub data: Vec<f32>,
}

/// The value of `key` in a `.npy` header dict (`{'descr': '<f4', …}`): the text after
/// `'key':` up to the next top-level comma.
fn header_value<'a>(header: &'a str, key: &str) -> Result<&'a str, NpyError> {
    let at = header.find(&format!("'{key}':")).ok_or_else(|| NpyError::Format(format!("the header has no '{key}'")))?;
    let rest = header[at + key.len() + 3..].trim_start();
    let end = if rest.starts_with('(') { rest.find(')').map(|e| e + 1) } else { rest.find([',', '}']) };
    Ok(rest[..end.ok_or_else(|| NpyError::Format(format!("'{key}' has no end")))?].trim())
}

/// Reads a `.npy` array of little-endian `<f4` or `<f8` (converted to f32) in C order.
/// Anything else (another dtype, Fortran order, a truncated or overlong body) is refused with
/// what was wrong.
pub fn read_npy_f32(bytes: &[u8]) -> Result<NpyArray, NpyError> {
    let bad = |what: &str| NpyError::Format(what.to_string());
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file (no \\x93NUMPY magic)"));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize, 12),
        v => return Err(NpyError::Format(format!("format version {v} is not one of 1, 2, 3"))),
    };
    let header = bytes.get(start..start + len).ok_or_else(|| bad("the header runs past the end"))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("the header is not text"))?;
    let width = match header_value(header, "descr")?.trim_matches(['\'', '"']) {
        "<f4" => 4,
        "<f8" => 8,
        other => return Err(NpyError::Format(format!("dtype {other} is not little-endian float32 or float64"))),
    };
    if header_value(header, "fortran_order")? != "False" {
        return Err(bad("Fortran order is not read; save the array in C order"));
    }
    let dims = header_value(header, "shape")?.trim_matches(['(', ')']);
    let shape = dims
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>().map_err(|_| NpyError::Format(format!("shape entry {d:?} is not a size"))))
        .collect::<Result<Vec<usize>, _>>()?;
    let count = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).ok_or_else(|| bad("the shape overflows"))?;
    let body = &bytes[start + len..];
    if Some(body.len()) != count.checked_mul(width) {
        return Err(NpyError::Format(format!(
            "shape {shape:?} needs {count} values of {width} bytes, the file holds {} bytes",
            body.len()
        )));
    }
    let data = match width {
        4 => body.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes"))).collect(),
        _ => body.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32).collect(),
    };
    Ok(NpyArray { shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What this module writes it reads back; numpy's own float64 layout (version 1) is
    /// read too, and every malformed file is refused with what is wrong.
    #[test]
    fn arrays_read_back_and_malformed_files_are_refused() {
        let mut buf = Vec::new();
        write_npy_f32(&mut buf, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.5, -5.0]).unwrap();
        let a = read_npy_f32(&buf).unwrap();
        assert_eq!((a.shape, a.data), (vec![2, 3], vec![0.0, 1.0, 2.0, 3.0, 4.5, -5.0]));
        let mut one = Vec::new();
        write_npy_f32(&mut one, &[4], &[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(read_npy_f32(&one).unwrap().shape, vec![4]);

        let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }";
        let mut f8 = b"\x93NUMPY\x01\x00".to_vec();
        f8.extend_from_slice(&(header.len() as u16 + 1).to_le_bytes());
        f8.extend_from_slice(header.as_bytes());
        f8.push(b'\n');
        f8.extend_from_slice(&0.25f64.to_le_bytes());
        f8.extend_from_slice(&(-1.5f64).to_le_bytes());
        assert_eq!(read_npy_f32(&f8).unwrap(), NpyArray { shape: vec![1, 2], data: vec![0.25, -1.5] });

        let refused = |bytes: &[u8], says: &str| {
            let e = read_npy_f32(bytes).expect_err(says).to_string();
            assert!(e.contains(says), "{e:?} should say {says:?}");
        };
        refused(b"PK\x03\x04 not numpy", "magic");
        refused(&buf[..buf.len() - 4], "holds 20 bytes");
        refused(&[&buf[..], &[0u8; 4][..]].concat(), "holds 28 bytes");
        // The same file with one header entry changed (same length, so the layout holds).
        let patched = |from: &str, to: &str| {
            let at = buf.windows(from.len()).position(|w| w == from.as_bytes()).expect("in the header");
            [&buf[..at], to.as_bytes(), &buf[at + from.len()..]].concat()
        };
        refused(&patched("<f4", "<i4"), "dtype <i4");
        refused(&patched("False", "True "), "Fortran order");
        refused(&patched("(2, 3)", "(2, x)"), "\"x\" is not a size");
        refused(&buf[..12], "header runs past the end");
    }

    #[test]
    fn header_is_aligned_and_data_follows() {
        let mut buf = Vec::new();
        write_npy_f32(&mut buf, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let hlen = u16::from_le_bytes([buf[8], buf[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let header = std::str::from_utf8(&buf[10..10 + hlen]).unwrap();
        assert!(header.contains("'shape': (2, 3)") && header.ends_with('\n'));
        assert_eq!(buf.len(), 10 + hlen + 24);
        assert_eq!(f32::from_le_bytes(buf[buf.len() - 4..].try_into().unwrap()), 5.0);
        assert!(write_npy_f32(&mut buf, &[4], &[1.0]).is_err());
    }
}
