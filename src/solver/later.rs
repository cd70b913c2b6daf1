//! Fields a solver delivers later: a raster whose device read-back is still in flight.

use super::DeviceError;
use crate::field::{HeightField, RasterSpec};
use crate::scene::RasterMode;

/// A height field that may still be on its way from the device: the GPU backend submits the
/// raster and its read-back and returns at once, so the steps recorded next are not held up;
/// whoever needs the values (the daemon's encoder thread) waits for them, into a buffer of its
/// own or one it lends (a shared-memory sample), so a field is written once where it is read.
pub struct LaterField {
    spec: RasterSpec,
    fill: Fill,
}

/// Writes a field's every cell into the buffer it is given.
type Fill = Box<dyn FnOnce(&mut [f32]) -> Result<(), DeviceError> + Send>;

impl LaterField {
    /// A field of `spec` that `fill` will write, every cell, row-major.
    pub fn new(
        spec: RasterSpec,
        fill: impl FnOnce(&mut [f32]) -> Result<(), DeviceError> + Send + 'static,
    ) -> LaterField {
        LaterField { spec, fill: Box::new(fill) }
    }

    /// A field already on the host.
    pub fn ready(field: HeightField) -> LaterField {
        let spec = RasterSpec {
            origin: field.origin.into(),
            cell: field.cell,
            nx: field.nx,
            ny: field.ny,
            mode: RasterMode::Sum,
            height: crate::field::Height::Depth,
        };
        LaterField::new(spec, move |out| {
            out.copy_from_slice(&field.data);
            Ok(())
        })
    }

    /// The values, waiting for them if they are still in flight; a device that failed to
    /// deliver them is an error, never a field of zeros.
    pub fn wait(self) -> Result<HeightField, DeviceError> {
        let mut data = vec![0.0; self.spec.nx * self.spec.ny];
        let spec = self.spec;
        self.wait_into(&mut data)?;
        Ok(HeightField::new(&spec, data))
    }

    /// Writes the values into `out` (`nx · ny` long), waiting for them if they are in flight.
    /// On an error `out` holds no field: whoever lent it must not publish it.
    ///
    /// # Panics
    /// If `out` has another length: a caller's bug, never input.
    pub fn wait_into(self, out: &mut [f32]) -> Result<(), DeviceError> {
        assert_eq!(out.len(), self.spec.nx * self.spec.ny, "LaterField::wait_into: wrong length");
        (self.fill)(out)
    }
}

impl std::fmt::Debug for LaterField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LaterField").field("spec", &self.spec).finish_non_exhaustive()
    }
}
