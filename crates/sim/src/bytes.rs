//! Little-endian byte encoding of the simulator's state for [`crate::NavBatch::snapshot`].

use crate::error::{SimError, invalid};

/// Appends values to a byte buffer.
#[derive(Default)]
pub(crate) struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    pub fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }

    pub fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }

    pub fn u64(&mut self, v: u64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f32(&mut self, v: f32) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A length, then the values.
    pub fn f32s(&mut self, values: &[f32]) {
        self.u64(values.len() as u64);
        for &v in values {
            self.f32(v);
        }
    }
}

/// Reads what a [`Writer`] wrote, in the same order; running out is an error, not a panic.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], SimError> {
        if self.bytes.len() < N {
            return invalid("the snapshot is truncated".into());
        }
        let (head, rest) = self.bytes.split_at(N);
        self.bytes = rest;
        Ok(head.try_into().expect("split at N"))
    }

    pub fn u8(&mut self) -> Result<u8, SimError> {
        Ok(self.take::<1>()?[0])
    }

    pub fn bool(&mut self) -> Result<bool, SimError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            other => invalid(format!(
                "the snapshot is corrupt: {other} where a flag belongs"
            )),
        }
    }

    pub fn u64(&mut self) -> Result<u64, SimError> {
        Ok(u64::from_le_bytes(self.take()?))
    }

    pub fn f32(&mut self) -> Result<f32, SimError> {
        Ok(f32::from_le_bytes(self.take()?))
    }

    pub fn f64(&mut self) -> Result<f64, SimError> {
        Ok(f64::from_le_bytes(self.take()?))
    }

    /// A length-prefixed run of f32 that must hold `expected` values.
    pub fn f32s(&mut self, expected: usize, what: &str) -> Result<Vec<f32>, SimError> {
        let n = self.u64()?;
        if n != expected as u64 {
            return invalid(format!(
                "the snapshot's {what} hold {n} values, this env {expected}"
            ));
        }
        (0..expected).map(|_| self.f32()).collect()
    }

    /// Everything was read.
    pub fn finish(self) -> Result<(), SimError> {
        if self.bytes.is_empty() {
            Ok(())
        } else {
            invalid(format!(
                "the snapshot has {} bytes too many",
                self.bytes.len()
            ))
        }
    }
}
