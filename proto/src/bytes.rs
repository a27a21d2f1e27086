//! The messages as the bytes that travel: over shared memory iceoryx2 copies these bytes;
//! between hosts (Zenoh, DESIGN.md §12) they are the payload, byte for byte the same.

use crate::{Request, Response, StreamSample};

/// A payload whose length is not the message's size: it was cut, padded, or is another
/// message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WrongSize {
    /// The message type expected.
    pub what: &'static str,
    /// Its size.
    pub expected: usize,
    /// The payload's length.
    pub got: usize,
}

impl std::fmt::Display for WrongSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: expected {} bytes, got {}",
            self.what, self.expected, self.got
        )
    }
}

impl std::error::Error for WrongSize {}

mod sealed {
    pub trait Sealed {}
}

/// A message of the contract that can be sent as its raw bytes (native byte order, the
/// layout of `LAYOUT.md`). Implemented only for [`Request`], [`Response`] and
/// [`StreamSample`]: every field of them, nested ones included, is an integer, a float or a
/// byte array, so every byte pattern is a value (possibly an invalid one, which the
/// receiver's validation refuses, as over shared memory).
pub trait WireBytes: Copy + sealed::Sealed {
    /// The type's name in [`WrongSize`].
    const NAME: &'static str;

    /// The message's bytes.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: `Self` is one of the `#[repr(C)]` messages, which have no implicit
        // padding (LAYOUT.md, checked by `tests/layout.rs`): every byte is initialised.
        unsafe {
            std::slice::from_raw_parts(std::ptr::from_ref(self).cast::<u8>(), size_of::<Self>())
        }
    }

    /// The message in `bytes`, which must be exactly its size (any alignment).
    fn from_bytes(bytes: &[u8]) -> Result<Self, WrongSize> {
        if bytes.len() != size_of::<Self>() {
            return Err(WrongSize {
                what: Self::NAME,
                expected: size_of::<Self>(),
                got: bytes.len(),
            });
        }
        // SAFETY: the length was checked; every byte pattern is a value of `Self` (see the
        // trait's docs); `read_unaligned` needs no alignment.
        Ok(unsafe { bytes.as_ptr().cast::<Self>().read_unaligned() })
    }
}

macro_rules! wire_bytes {
    ($($t:ident),*) => {$(
        impl sealed::Sealed for $t {}
        impl WireBytes for $t {
            const NAME: &'static str = stringify!($t);
        }
    )*};
}
wire_bytes!(Request, Response, StreamSample);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{WireName, WireState};

    #[test]
    fn a_request_survives_its_bytes_and_a_short_payload_is_refused() {
        let memory = WireName::new("arm").unwrap_or_else(|_| WireName::zeroed());
        let here = WireState::six(7, 3, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0.0; 6]);
        let r = Request::predict(42, memory, here);
        let back = Request::from_bytes(r.as_bytes());
        assert_eq!(back, Ok(r));
        let short = Request::from_bytes(&r.as_bytes()[1..]);
        assert_eq!(
            short,
            Err(WrongSize {
                what: "Request",
                expected: size_of::<Request>(),
                got: size_of::<Request>() - 1
            })
        );
        assert!(Response::from_bytes(r.as_bytes()).is_err());
    }
}
