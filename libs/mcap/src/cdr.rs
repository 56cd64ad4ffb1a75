//! The OMG CDR encoding ROS 2 messages travel in (XCDR1, little-endian, as rmw writes it): a
//! 4-byte encapsulation header, then every primitive aligned to its own size, counted from the
//! end of that header; strings and sequences carry a u32 length (strings count their NUL).

/// Little-endian plain CDR.
const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends one message's CDR bytes to a reused buffer.
pub struct CdrWriter<'a> {
    out: &'a mut Vec<u8>,
}

impl<'a> CdrWriter<'a> {
    /// Clears `out` and writes the encapsulation header.
    pub fn new(out: &'a mut Vec<u8>) -> CdrWriter<'a> {
        out.clear();
        out.extend_from_slice(&ENCAPSULATION);
        CdrWriter { out }
    }

    fn align(&mut self, n: usize) {
        let pos = self.out.len() - ENCAPSULATION.len();
        let pad = (n - pos % n) % n;
        self.out.extend(std::iter::repeat_n(0u8, pad));
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.out.push(v);
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
        self
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.out.extend_from_slice(b);
        self
    }
}

/// Why CDR bytes are not the message they should be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("not little-endian plain CDR (encapsulation {0:02x?})")]
    Encapsulation([u8; 4]),
    #[error("ends at byte {at} inside {what}")]
    Short { what: &'static str, at: usize },
    #[error("{0} is not UTF-8")]
    NotUtf8(&'static str),
}

/// Reads a message's CDR bytes in field order.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    pub fn new(data: &'a [u8]) -> Result<CdrReader<'a>, CdrError> {
        let head: [u8; 4] =
            data.get(..4)
                .and_then(|h| h.try_into().ok())
                .ok_or(CdrError::Short {
                    what: "the encapsulation header",
                    at: data.len(),
                })?;
        if head != ENCAPSULATION {
            return Err(CdrError::Encapsulation(head));
        }
        Ok(CdrReader { data, pos: 4 })
    }

    fn take(&mut self, n: usize, align: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let rel = self.pos - 4;
        let start = self.pos + (align - rel % align) % align;
        let end = start.checked_add(n).filter(|&e| e <= self.data.len());
        let end = end.ok_or(CdrError::Short {
            what,
            at: self.data.len(),
        })?;
        self.pos = end;
        Ok(&self.data[start..end])
    }

    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, 1, what)?[0])
    }

    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        let b = self.take(4, 4, what)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        Ok(self.u32(what)? as i32)
    }

    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        let b = self.take(8, 8, what)?;
        Ok(f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    pub fn string(&mut self, what: &'static str) -> Result<&'a str, CdrError> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, 1, what)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        std::str::from_utf8(b).map_err(|_| CdrError::NotUtf8(what))
    }

    pub fn bytes(&mut self, what: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(what)? as usize;
        self.take(n, 1, what)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_end_of_the_encapsulation_header() {
        let mut buf = Vec::new();
        CdrWriter::new(&mut buf).u8(7).f64(1.5).string("ab").u32(9);
        // header, u8, 7 pad, f64, u32 len 3, "ab\0", 1 pad, u32
        assert_eq!(buf.len(), 4 + 1 + 7 + 8 + 4 + 3 + 1 + 4);
        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert_eq!(r.string("c").unwrap(), "ab");
        assert_eq!(r.u32("d").unwrap(), 9);
        assert!(matches!(r.u32("e"), Err(CdrError::Short { what: "e", .. })));
        assert!(
            CdrReader::new(&[0, 0, 0, 0]).is_err(),
            "big-endian is refused"
        );
    }
}
