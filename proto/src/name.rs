//! [`WireName`]: a memory name as it travels in a message, and its validation.

use core::fmt;
use core::str::FromStr;

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::service_name::ServiceNameError;

/// The longest memory name, in bytes (all ASCII, so also in characters).
pub const NAME_MAX_LEN: usize = 48;

/// Capacity of [`WireName::bytes`]; the bytes past `len` are zero.
pub const NAME_CAPACITY: usize = 60;

/// Why a string or a [`WireName`] is not a valid memory name.
///
/// A memory name is 1 to [`NAME_MAX_LEN`] characters from `[A-Za-z0-9_-]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameError {
    /// The name is empty.
    Empty,
    /// The name is longer than [`NAME_MAX_LEN`] bytes.
    TooLong {
        /// Its length in bytes (for a [`WireName`]: its `len` field).
        len: usize,
    },
    /// A byte outside `[A-Za-z0-9_-]`.
    InvalidByte {
        /// Position of the byte.
        index: usize,
        /// The byte (the first byte of a multi-byte character).
        byte: u8,
    },
    /// A [`WireName`] has a nonzero byte after its `len` bytes.
    NonZeroPadding {
        /// Position of the first nonzero byte.
        index: usize,
    },
    /// iceoryx2 refused the service name built from the memory name (not expected for a
    /// valid memory name; kept so that the conversion never panics).
    ServiceName(ServiceNameError),
}

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NameError::Empty => f.write_str("memory name is empty"),
            NameError::TooLong { len } => write!(
                f,
                "memory name is {len} bytes long, at most {NAME_MAX_LEN} are allowed"
            ),
            NameError::InvalidByte { index, byte } => write!(
                f,
                "memory name has byte 0x{byte:02x} at position {index}; only A-Z, a-z, 0-9, '_' and '-' are allowed"
            ),
            NameError::NonZeroPadding { index } => write!(
                f,
                "memory name has a nonzero byte at position {index}, after its length"
            ),
            NameError::ServiceName(e) => write!(f, "invalid iceoryx2 service name: {e}"),
        }
    }
}

impl std::error::Error for NameError {}

const fn is_name_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'-'
}

/// Checks that `name` is a valid memory name: 1 to [`NAME_MAX_LEN`] characters from
/// `[A-Za-z0-9_-]`.
pub fn validate_name(name: &str) -> Result<(), NameError> {
    validate_bytes(name.as_bytes())
}

fn validate_bytes(bytes: &[u8]) -> Result<(), NameError> {
    if bytes.is_empty() {
        return Err(NameError::Empty);
    }
    if bytes.len() > NAME_MAX_LEN {
        return Err(NameError::TooLong { len: bytes.len() });
    }
    match bytes.iter().position(|&b| !is_name_byte(b)) {
        Some(index) => Err(NameError::InvalidByte {
            index,
            byte: bytes[index],
        }),
        None => Ok(()),
    }
}

/// A memory name on the wire (64 bytes): `len` bytes of ASCII `[A-Za-z0-9_-]` in `bytes`,
/// the rest zero.
///
/// Built only through [`WireName::new`] it is always valid; read from the wire it may hold
/// anything, so [`WireName::as_str`] validates again and never panics. A valid `WireName` is
/// canonical (zero padding), so byte-wise equality is name equality.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, ZeroCopySend)]
#[type_name("sdm::v3::WireName")]
pub struct WireName {
    /// Number of used bytes in `bytes`, 1..=48 (0 = no name).
    pub len: u32,
    /// The name's ASCII bytes, then zeros.
    pub bytes: [u8; NAME_CAPACITY],
}

impl WireName {
    /// The empty name (`len` 0), used where a request names no memory.
    pub const EMPTY: WireName = WireName {
        len: 0,
        bytes: [0; NAME_CAPACITY],
    };

    /// All zeros: the same as [`WireName::EMPTY`].
    pub const fn zeroed() -> Self {
        Self::EMPTY
    }

    /// Validates `name` and stores it.
    pub fn new(name: &str) -> Result<Self, NameError> {
        validate_name(name)?;
        let mut out = Self::EMPTY;
        out.bytes[..name.len()].copy_from_slice(name.as_bytes());
        // At most NAME_MAX_LEN (48), so this never truncates.
        out.len = u32::try_from(name.len()).map_err(|_| NameError::TooLong { len: name.len() })?;
        Ok(out)
    }

    /// The name, after checking that it is valid and canonical (never panics, whatever the
    /// bytes are).
    pub fn as_str(&self) -> Result<&str, NameError> {
        let len = usize::try_from(self.len).unwrap_or(usize::MAX);
        if len > NAME_MAX_LEN {
            return Err(NameError::TooLong { len });
        }
        let used = &self.bytes[..len];
        validate_bytes(used)?;
        if let Some(pos) = self.bytes[len..].iter().position(|&b| b != 0) {
            return Err(NameError::NonZeroPadding { index: len + pos });
        }
        // All bytes are ASCII here, so this cannot fail; map the impossible error anyway.
        core::str::from_utf8(used).map_err(|e| NameError::InvalidByte {
            index: e.valid_up_to(),
            byte: used.get(e.valid_up_to()).copied().unwrap_or(0),
        })
    }

    /// `true` when `len` is 0 (no name given).
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl Default for WireName {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl fmt::Display for WireName {
    /// The name, or `<invalid name: …>` for garbage.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.as_str() {
            Ok(s) => f.write_str(s),
            Err(e) => write!(f, "<invalid name: {e}>"),
        }
    }
}

impl TryFrom<&str> for WireName {
    type Error = NameError;

    fn try_from(value: &str) -> Result<Self, NameError> {
        Self::new(value)
    }
}

impl FromStr for WireName {
    type Err = NameError;

    fn from_str(s: &str) -> Result<Self, NameError> {
        Self::new(s)
    }
}
