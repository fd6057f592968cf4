//! Canonical, length-prefixed BLAKE3 hashing. Every key and fingerprint of a dataset goes through
//! this encoder, never through `Debug` output, JSON text or `HashMap` order.
//!
//! Encoding: each item is a one-byte type tag, then for variable-length items a little-endian
//! u64 length, then the payload. JSON values are encoded structurally: objects by sorted key,
//! numbers as their exact integer or IEEE-754 bit pattern.

use std::fmt;

use serde_json::Value;

/// A 32-byte BLAKE3 digest, shown as lowercase hex.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Digest(pub [u8; 32]);

impl Digest {
    pub fn to_hex(&self) -> String {
        let mut s = String::with_capacity(64);
        for b in self.0 {
            s.push(char::from_digit(u32::from(b >> 4), 16).unwrap_or('0'));
            s.push(char::from_digit(u32::from(b & 15), 16).unwrap_or('0'));
        }
        s
    }

    pub fn from_hex(hex: &str) -> Option<Self> {
        if hex.len() != 64 {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(hex.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        Some(Self(out))
    }

    /// BLAKE3 of raw bytes (file content hashes).
    pub fn of_bytes(bytes: &[u8]) -> Self {
        Self(*blake3::hash(bytes).as_bytes())
    }

    /// The [`Digest::of_bytes`] of everything fed to a BLAKE3 hasher.
    pub fn of_hasher(hasher: &blake3::Hasher) -> Self {
        Self(*hasher.finalize().as_bytes())
    }
}

impl fmt::Debug for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Digest({})", self.to_hex())
    }
}

impl fmt::Display for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

mod tag {
    pub const DOMAIN: u8 = 0x01;
    pub const BYTES: u8 = 0x02;
    pub const STR: u8 = 0x03;
    pub const U64: u8 = 0x04;
    pub const I64: u8 = 0x05;
    pub const F64: u8 = 0x06;
    pub const BOOL: u8 = 0x07;
    pub const NULL: u8 = 0x08;
    pub const LIST: u8 = 0x09;
    pub const MAP: u8 = 0x0a;
    pub const DIGEST: u8 = 0x0b;
}

/// Builder of canonical hashes. Start with a domain string so that equal payloads of different
/// meaning never collide.
pub struct CanonicalHasher {
    inner: blake3::Hasher,
}

impl CanonicalHasher {
    pub fn new(domain: &str) -> Self {
        let mut h = Self { inner: blake3::Hasher::new() };
        h.prefixed(tag::DOMAIN, domain.as_bytes());
        h
    }

    fn prefixed(&mut self, t: u8, payload: &[u8]) {
        self.inner.update(&[t]);
        self.inner.update(&(payload.len() as u64).to_le_bytes());
        self.inner.update(payload);
    }

    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.prefixed(tag::BYTES, b);
        self
    }

    pub fn str(&mut self, s: &str) -> &mut Self {
        self.prefixed(tag::STR, s.as_bytes());
        self
    }

    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.inner.update(&[tag::U64]);
        self.inner.update(&v.to_le_bytes());
        self
    }

    pub fn i64(&mut self, v: i64) -> &mut Self {
        self.inner.update(&[tag::I64]);
        self.inner.update(&v.to_le_bytes());
        self
    }

    /// Floats by bit pattern, with -0.0 folded to 0.0 so equal values hash equal.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        let v = if v == 0.0 { 0.0 } else { v };
        self.inner.update(&[tag::F64]);
        self.inner.update(&v.to_bits().to_le_bytes());
        self
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.inner.update(&[tag::BOOL, u8::from(v)]);
        self
    }

    pub fn digest(&mut self, d: &Digest) -> &mut Self {
        self.prefixed(tag::DIGEST, &d.0);
        self
    }

    /// Starts a list of `len` items; the caller then adds exactly `len` items.
    pub fn list(&mut self, len: usize) -> &mut Self {
        self.inner.update(&[tag::LIST]);
        self.inner.update(&(len as u64).to_le_bytes());
        self
    }

    /// A JSON value, structurally: objects in sorted key order.
    pub fn json(&mut self, v: &Value) -> &mut Self {
        match v {
            Value::Null => {
                self.inner.update(&[tag::NULL]);
            }
            Value::Bool(b) => {
                self.bool(*b);
            }
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    self.u64(u);
                } else if let Some(i) = n.as_i64() {
                    self.i64(i);
                } else {
                    self.f64(n.as_f64().unwrap_or(f64::NAN));
                }
            }
            Value::String(s) => {
                self.str(s);
            }
            Value::Array(items) => {
                self.list(items.len());
                for item in items {
                    self.json(item);
                }
            }
            Value::Object(map) => {
                let mut keys: Vec<&String> = map.keys().collect();
                keys.sort();
                self.inner.update(&[tag::MAP]);
                self.inner.update(&(keys.len() as u64).to_le_bytes());
                for k in keys {
                    self.str(k);
                    self.json(&map[k]);
                }
            }
        }
        self
    }

    pub fn finish(&self) -> Digest {
        Digest(*self.inner.finalize().as_bytes())
    }
}

/// Canonical hash of one JSON value under a domain.
pub fn hash_json(domain: &str, v: &Value) -> Digest {
    CanonicalHasher::new(domain).json(v).finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn object_key_order_does_not_matter() {
        let a: Value = serde_json::from_str(r#"{"b": 1, "a": [1.5, "x"]}"#).unwrap();
        let b: Value = serde_json::from_str(r#"{"a": [1.5, "x"], "b": 1}"#).unwrap();
        assert_eq!(hash_json("t", &a), hash_json("t", &b));
    }

    #[test]
    fn length_prefixing_separates_concatenations() {
        let ab_c = CanonicalHasher::new("t").str("ab").str("c").finish();
        let a_bc = CanonicalHasher::new("t").str("a").str("bc").finish();
        assert_ne!(ab_c, a_bc);
        assert_ne!(hash_json("t", &json!(["ab", "c"])), hash_json("t", &json!(["a", "bc"])));
    }

    #[test]
    fn types_and_domains_are_distinguished() {
        assert_ne!(hash_json("t", &json!(1)), hash_json("t", &json!(1.0)));
        assert_ne!(hash_json("t", &json!("1")), hash_json("t", &json!(1)));
        assert_ne!(hash_json("a", &json!(1)), hash_json("b", &json!(1)));
        assert_eq!(CanonicalHasher::new("t").f64(0.0).finish(), CanonicalHasher::new("t").f64(-0.0).finish());
    }

    #[test]
    fn hex_round_trip() {
        let d = Digest::of_bytes(b"cofls");
        assert_eq!(Digest::from_hex(&d.to_hex()), Some(d));
        assert_eq!(d.to_hex(), blake3::hash(b"cofls").to_hex().to_string());
        assert_eq!(Digest::from_hex("zz"), None);
    }
}
