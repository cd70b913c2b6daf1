//! numpy's `.npy` format, version 1.0, for little-endian float32 arrays: what
//! `numpy.load` reads without options.

use std::io::Write;

/// Shape and data length disagree.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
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

#[cfg(test)]
mod tests {
    use super::*;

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
