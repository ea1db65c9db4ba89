//! The one byte layout of every flow's checkpoint body
//! ([`super::Flow::save_state`]): little-endian 8-byte words, u64 header
//! words and f64 values, each array preceded by its length. The driver frames
//! the body with its own state (serde JSON), a format version and a checksum
//! (`sim::checkpoint`), and refuses a body with a NaN word, which this layout
//! makes a plain scan. The bodies are a few large arrays of floats, which a
//! general binary serde format would lay out the same way.

use super::StateError;

/// Writes a body.
#[derive(Debug, Default)]
pub struct StateWriter(Vec<u8>);

impl StateWriter {
    /// A writer with room for `bytes`.
    pub fn with_capacity(bytes: usize) -> StateWriter {
        StateWriter(Vec::with_capacity(bytes))
    }
    /// Raw bytes (a magic).
    pub fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    pub fn word(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub fn number(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    /// An array: its length, then its values.
    pub fn reals(&mut self, a: &[f64]) {
        self.word(a.len() as u64);
        for &x in a {
            self.number(x);
        }
    }
    pub fn finish(self) -> Vec<u8> {
        self.0
    }
}

/// Reads a body that a [`StateWriter`] wrote, checking lengths as it goes.
#[derive(Debug)]
pub struct StateReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> StateReader<'a> {
    pub fn new(bytes: &'a [u8]) -> StateReader<'a> {
        StateReader { bytes, at: 0 }
    }
    /// Whether the body starts with `magic`; if so, reading goes on after it.
    pub fn magic(&mut self, magic: &[u8]) -> bool {
        let ok = self.bytes.get(self.at..self.at + magic.len()) == Some(magic);
        if ok {
            self.at += magic.len();
        }
        ok
    }
    fn eight(&mut self) -> Result<[u8; 8], StateError> {
        let s = self
            .bytes
            .get(self.at..self.at + 8)
            .ok_or(StateError::Truncated { at: self.at })?;
        self.at += 8;
        Ok(s.try_into().expect("8 bytes"))
    }
    pub fn word(&mut self) -> Result<u64, StateError> {
        Ok(u64::from_le_bytes(self.eight()?))
    }
    pub fn number(&mut self) -> Result<f64, StateError> {
        Ok(f64::from_le_bytes(self.eight()?))
    }
    /// An array of exactly `a.len()` values into `a` (`what` names it in
    /// the error otherwise).
    pub fn reals_into(&mut self, what: &'static str, a: &mut [f64]) -> Result<(), StateError> {
        let n = self.word()?;
        if n != a.len() as u64 {
            return Err(StateError::Size {
                what,
                found: n,
                expected: a.len() as u64,
            });
        }
        for x in a.iter_mut() {
            *x = self.number()?;
        }
        Ok(())
    }
    /// An array of exactly `n` values.
    pub fn reals(&mut self, what: &'static str, n: usize) -> Result<Vec<f64>, StateError> {
        let mut a = vec![0.0; n];
        self.reals_into(what, &mut a)?;
        Ok(a)
    }
    /// Everything not read yet: a body nested in this one, read on by its
    /// own reader.
    pub fn rest(self) -> &'a [u8] {
        &self.bytes[self.at..]
    }
    /// The body must end here.
    pub fn finish(self) -> Result<(), StateError> {
        if self.at != self.bytes.len() {
            return Err(StateError::Size {
                what: "length in bytes",
                found: self.bytes.len() as u64,
                expected: self.at as u64,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_reads_back_and_every_malformation_is_named() {
        let mut w = StateWriter::default();
        w.bytes(b"TEST");
        w.word(7);
        w.number(-0.5);
        w.reals(&[1.0, 2.0]);
        let body = w.finish();
        assert_eq!(body.len(), 4 + 8 + 8 + 8 + 16);
        let mut r = StateReader::new(&body);
        assert!(r.magic(b"TEST"));
        assert_eq!(r.word(), Ok(7));
        assert_eq!(r.number(), Ok(-0.5));
        assert_eq!(r.reals("a", 2), Ok(vec![1.0, 2.0]));
        assert_eq!(r.finish(), Ok(()));

        let mut r = StateReader::new(&body[4..]);
        r.word().unwrap();
        r.number().unwrap();
        assert_eq!(
            r.reals("a", 3),
            Err(StateError::Size {
                what: "a",
                found: 2,
                expected: 3
            })
        );
        let mut r = StateReader::new(&body[..body.len() - 1]);
        assert!(r.magic(b"TEST"));
        r.word().unwrap();
        r.number().unwrap();
        assert_eq!(r.reals("a", 2), Err(StateError::Truncated { at: 36 }));
        let mut r = StateReader::new(&body);
        assert!(!r.magic(b"NOPE"));
        r.magic(b"TEST");
        r.word().unwrap();
        assert!(matches!(
            r.finish(),
            Err(StateError::Size {
                what: "length in bytes",
                ..
            })
        ));
    }
}
