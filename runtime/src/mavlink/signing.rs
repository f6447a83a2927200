//! MAVLink 2 message signing keys (<https://mavlink.io/en/guide/message_signing.html>).
//!
//! A key file holds the 32-byte secret either as 64 hexadecimal digits (whitespace around them
//! is ignored) or as exactly 32 raw bytes. The signature arithmetic is the `mavlink` crate's
//! ([`mavlink::SigningData`]): SHA-256 over key, header, payload, CRC, link id and timestamp, a
//! per-stream timestamp that must increase (replays are rejected).
//!
//! Refused, as ssh refuses a private key: a key file readable or writable by group or others
//! (Unix mode bits `0o077`; `chmod 600 FILE`), and an all-zero secret (an unset key).

use std::path::{Path, PathBuf};

/// A signing secret, the link id our signatures carry, and the link ids accepted on incoming
/// frames (a 256-bit set; all by default).
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey {
    pub secret: [u8; 32],
    pub link_id: u8,
    pub accepted_link_ids: [u64; 4],
}

/// Every link id accepted.
pub const ANY_LINK_ID: [u64; 4] = [u64::MAX; 4];

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey {{ secret: <32 bytes>, link_id: {} }}", self.link_id)
    }
}

/// A key file that could not be used.
#[derive(Debug, thiserror::Error)]
#[error("signing key file {}: {reason}", path.display())]
pub struct KeyFileError {
    pub path: PathBuf,
    pub reason: String,
}

impl SigningKey {
    /// Reads a key file (64 hex digits or 32 raw bytes).
    pub fn load(path: &Path, link_id: u8) -> Result<SigningKey, KeyFileError> {
        let err = |reason: String| KeyFileError { path: path.to_path_buf(), reason };
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read: {e}")))?;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(err(format!(
                    "readable or writable by group or others (mode {mode:o}): `chmod 600 {}`",
                    path.display()
                )));
            }
        }
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        SigningKey::parse(&bytes, link_id).map_err(err)
    }

    /// Parses a key file's contents.
    pub fn parse(bytes: &[u8], link_id: u8) -> Result<SigningKey, String> {
        let text = std::str::from_utf8(bytes).ok().map(str::trim);
        let secret = match text {
            Some(t) if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) => {
                std::array::from_fn(|i| u8::from_str_radix(&t[2 * i..2 * i + 2], 16).unwrap_or(0))
            }
            _ if bytes.len() == 32 => std::array::from_fn(|i| bytes[i]),
            _ => {
                return Err(format!("expected 64 hexadecimal digits or 32 raw bytes, found {} bytes", bytes.len()));
            }
        };
        if secret == [0u8; 32] {
            return Err("the secret is all zero (an unset key): generate one, e.g. `openssl rand -hex 32`".into());
        }
        Ok(SigningKey { secret, link_id, accepted_link_ids: ANY_LINK_ID })
    }

    /// Restricts incoming frames to signatures with these link ids (the configured links; the
    /// MAVLink signing spec lets a receiver keep one timestamp per link, so an unknown link id
    /// is a stranger's stream). An empty list accepts every link id.
    pub fn accepting_link_ids(mut self, ids: &[u8]) -> SigningKey {
        if !ids.is_empty() {
            self.accepted_link_ids = [0; 4];
            for &id in ids {
                self.accepted_link_ids[usize::from(id / 64)] |= 1 << (id % 64);
            }
        }
        self
    }

    /// Whether an incoming signature's link id is accepted.
    pub fn accepts_link_id(&self, id: u8) -> bool {
        self.accepted_link_ids[usize::from(id / 64)] & (1 << (id % 64)) != 0
    }

    /// The crate's signing state: sign what we send, accept only valid signatures.
    pub fn signing_data(&self) -> mavlink::SigningData {
        mavlink::SigningData::from_config(mavlink::SigningConfig::new(self.secret, self.link_id, true, false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_and_raw_key_files_parse_and_others_are_refused() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n";
        let k = SigningKey::parse(hex.as_bytes(), 3).unwrap();
        assert_eq!(k.secret[1], 0x11);
        assert_eq!(k.secret[31], 0xff);
        assert_eq!(SigningKey::parse(&[7u8; 32], 0).unwrap().secret, [7u8; 32]);
        assert!(SigningKey::parse(b"short", 0).unwrap_err().contains("5 bytes"));
        assert!(SigningKey::parse(&[0u8; 32], 0).unwrap_err().contains("all zero"));
        assert!(SigningKey::parse("0".repeat(64).as_bytes(), 0).unwrap_err().contains("all zero"));
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_readable_by_others_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let f = std::env::temp_dir().join(format!("windmpc-key-mode-{}", std::process::id()));
        std::fs::write(&f, "42".repeat(32)).unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = SigningKey::load(&f, 0).unwrap_err().to_string();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(SigningKey::load(&f, 0).unwrap().secret, [0x42; 32]);
        let _ = std::fs::remove_file(&f);
    }
}
