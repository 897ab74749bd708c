//! Who is calling: bearer tokens, each belonging to a tenant (optionally an admin), kept hashed.
//!
//! A token is `gmb_` followed by 64 hex digits (244 random bits from the OS generator); only its
//! SHA-256 is stored (a fast hash is the right one for a random secret of this size: there is
//! nothing to brute-force). Its id, shown in listings and used to revoke it, is the first 8 hex
//! digits. The [`Keyring`] is the server's in-memory copy of the live tokens, replaced whole
//! whenever the store is read again.

use std::collections::HashMap;
use std::sync::RwLock;

use sha2::{Digest, Sha256};

/// Who a request acts for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// The tenant: it owns the sessions it creates and sees only those. Shared, so that the
    /// copies a request makes (the keyring's answer, the handler's, the access line's) do not
    /// each allocate.
    pub tenant: std::sync::Arc<str>,
    /// Admins see and act on every tenant's sessions.
    pub admin: bool,
}

impl Principal {
    /// The principal of every request when authentication is off.
    pub fn anonymous() -> Self {
        Self {
            tenant: DEFAULT_TENANT.into(),
            admin: true,
        }
    }

    /// True when this principal may act on a session owned by `owner`.
    pub fn may_use(&self, owner: &str) -> bool {
        self.admin || &*self.tenant == owner
    }
}

/// The tenant of sessions created with authentication off, and of the first admin token.
pub const DEFAULT_TENANT: &str = "default";

/// A stored token (never the secret itself).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenRecord {
    /// Public id: the first 8 hex digits of the secret.
    pub id: String,
    /// Owning tenant.
    pub tenant: String,
    /// Admin token.
    pub admin: bool,
    /// SHA-256 of the secret, hex.
    pub hash: String,
    /// Creation time, ms since the Unix epoch.
    pub created: i64,
    /// Revocation time, ms since the Unix epoch (`None`: live).
    pub revoked: Option<i64>,
}

/// A new token: its secret (shown once) and its record.
pub fn new_token(tenant: &str, admin: bool, created: i64) -> (String, TokenRecord) {
    let (a, b) = (uuid::Uuid::new_v4(), uuid::Uuid::new_v4());
    let secret = format!("gmb_{}{}", a.simple(), b.simple());
    let record = TokenRecord {
        id: secret[4..12].to_string(),
        tenant: tenant.to_string(),
        admin,
        hash: hash(&secret),
        created,
        revoked: None,
    };
    (secret, record)
}

/// SHA-256 of a secret, hex.
pub fn hash(secret: &str) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    // Every request's token is hashed: one allocation, no formatting machinery per byte.
    let mut out = String::with_capacity(64);
    for b in Sha256::digest(secret.as_bytes()) {
        out.push(HEX[usize::from(b >> 4)] as char);
        out.push(HEX[usize::from(b & 15)] as char);
    }
    out
}

/// A tenant name: 1 to 63 characters of `a-z`, `0-9`, `-`, `_`, starting with a letter or digit.
pub fn valid_tenant(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 63
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_')
        && name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric());
    if ok {
        Ok(())
    } else {
        Err(format!(
            "tenant name {name:?}: 1 to 63 characters of a-z, 0-9, '-', '_', starting with a \
             letter or digit"
        ))
    }
}

/// A token's SHA-256, as the keyring's key.
type TokenDigest = [u8; 32];

/// Hashes a [`TokenDigest`] by its first eight bytes: they are already uniform, so the map
/// needs no hashing of its own (a lookup is one SHA-256, not also a hex string and a SipHash).
/// Only live tokens are ever inserted, so a caller cannot crowd a bucket.
#[derive(Debug, Default, Clone, Copy)]
struct DigestHasher(u64);

impl std::hash::Hasher for DigestHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for (i, b) in bytes.iter().take(8).enumerate() {
            self.0 ^= u64::from(*b) << (8 * i);
        }
    }
    // The array's length prefix carries nothing.
    fn write_usize(&mut self, _: usize) {}
}

type DigestMap = HashMap<TokenDigest, Principal, std::hash::BuildHasherDefault<DigestHasher>>;

/// A stored hash (64 hex digits) as bytes; `None` if it is not one.
fn digest_of_hex(hex: &str) -> Option<TokenDigest> {
    let b = hex.as_bytes();
    if b.len() != 64 {
        return None;
    }
    let nibble = |c: u8| char::from(c).to_digit(16).map(|d| d as u8);
    let mut out = [0u8; 32];
    for (i, o) in out.iter_mut().enumerate() {
        *o = (nibble(b[2 * i])? << 4) | nibble(b[2 * i + 1])?;
    }
    Some(out)
}

/// The live tokens, by hash.
#[derive(Debug, Default)]
pub struct Keyring {
    by_hash: RwLock<DigestMap>,
}

impl Keyring {
    /// Replace the live tokens with the unrevoked ones of `records`.
    pub fn replace(&self, records: &[TokenRecord]) {
        let map = records
            .iter()
            .filter(|r| r.revoked.is_none())
            .filter_map(|r| {
                Some((
                    digest_of_hex(&r.hash)?,
                    Principal {
                        tenant: r.tenant.as_str().into(),
                        admin: r.admin,
                    },
                ))
            })
            .collect();
        *self.by_hash.write().unwrap_or_else(|e| e.into_inner()) = map;
    }

    /// Add one live token.
    pub fn insert(&self, record: &TokenRecord) {
        if record.revoked.is_none()
            && let Some(digest) = digest_of_hex(&record.hash)
        {
            self.by_hash
                .write()
                .unwrap_or_else(|e| e.into_inner())
                .insert(
                    digest,
                    Principal {
                        tenant: record.tenant.as_str().into(),
                        admin: record.admin,
                    },
                );
        }
    }

    /// Who a secret belongs to, if it is live.
    pub fn lookup(&self, secret: &str) -> Option<Principal> {
        if !secret.starts_with("gmb_") || secret.len() != 68 {
            return None;
        }
        self.by_hash
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(&<TokenDigest>::from(Sha256::digest(secret.as_bytes())))
            .cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_found_by_their_secret_only_while_live() {
        let (secret, mut rec) = new_token("lab", false, 0);
        assert_eq!(secret.len(), 68);
        assert_eq!(rec.id, secret[4..12]);
        // SHA-256 of "abc" (FIPS 180-2, appendix B.1).
        assert_eq!(
            hash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let k = Keyring::default();
        k.replace(std::slice::from_ref(&rec));
        assert_eq!(
            k.lookup(&secret),
            Some(Principal {
                tenant: "lab".into(),
                admin: false
            })
        );
        let (other, _) = new_token("lab", false, 0);
        assert_eq!(k.lookup(&other), None);
        rec.revoked = Some(1);
        k.replace(&[rec]);
        assert_eq!(k.lookup(&secret), None);
    }

    #[test]
    fn the_keyring_finds_each_of_many_tokens_and_nothing_else() {
        // The stored hex hash and the digest the lookup computes are the same bytes.
        let abc: TokenDigest = Sha256::digest(b"abc").into();
        assert_eq!(digest_of_hex(&hash("abc")), Some(abc));
        assert_eq!(digest_of_hex("xyz"), None);
        assert_eq!(digest_of_hex(&"g".repeat(64)), None);
        let k = Keyring::default();
        let tokens: Vec<_> = (0..2_000)
            .map(|i| new_token(&format!("t{}", i % 7), i % 3 == 0, 0))
            .collect();
        let (first, rest) = tokens.split_at(1_000);
        k.replace(&first.iter().map(|(_, r)| r.clone()).collect::<Vec<_>>());
        for (_, r) in rest {
            k.insert(r);
        }
        for (secret, r) in &tokens {
            let p = k.lookup(secret).expect("a live token is found");
            assert_eq!((&*p.tenant, p.admin), (r.tenant.as_str(), r.admin));
            // The same hash under another prefix, or one digit changed, is nobody.
            assert_eq!(k.lookup(&secret.replacen("gmb_", "gmx_", 1)), None);
            let mut wrong = secret.clone().into_bytes();
            wrong[40] = if wrong[40] == b'0' { b'1' } else { b'0' };
            assert_eq!(k.lookup(std::str::from_utf8(&wrong).unwrap()), None);
        }
    }

    #[test]
    fn tenant_names_are_checked() {
        assert!(valid_tenant("lab-1").is_ok());
        assert!(valid_tenant("").is_err());
        assert!(valid_tenant("Lab").is_err());
        assert!(valid_tenant("-x").is_err());
        assert!(valid_tenant(&"a".repeat(64)).is_err());
    }
}
