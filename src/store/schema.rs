//! The schema, versioned, and the same for SQLite and PostgreSQL (plain SQL types both take).
//!
//! `sessions` holds each session's creation request (JSON, with its seed) and its tenant;
//! `records` its log,
//! one row per record (`advance` intervals, then `op`, JSON); `tokens` the API tokens (hashed);
//! `gimbald_meta` the schema
//! version and whether the last process stopped cleanly. Migrations run in order at start-up,
//! each in the transaction that records its version; a database of a newer version than this
//! binary knows is refused rather than guessed at.

/// The schema version this binary writes.
pub const VERSION: i64 = 2;

/// Migrations: `MIGRATIONS[k]` takes a database from version `k` to `k + 1`.
pub const MIGRATIONS: &[&str] = &[
    // 1: sessions and their logs.
    "CREATE TABLE gimbald_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
     CREATE TABLE sessions (
         id TEXT PRIMARY KEY,
         created BIGINT NOT NULL,
         request TEXT NOT NULL
     );
     CREATE TABLE records (
         session_id TEXT NOT NULL REFERENCES sessions (id),
         seq BIGINT NOT NULL,
         advance BIGINT NOT NULL,
         op TEXT NOT NULL,
         PRIMARY KEY (session_id, seq)
     );",
    // 2: tenants own sessions (existing ones go to the default tenant); API tokens, hashed.
    "ALTER TABLE sessions ADD COLUMN tenant TEXT NOT NULL DEFAULT 'default';
     CREATE TABLE tokens (
         id TEXT PRIMARY KEY,
         tenant TEXT NOT NULL,
         admin BIGINT NOT NULL,
         hash TEXT NOT NULL UNIQUE,
         created BIGINT NOT NULL,
         revoked BIGINT
     );",
];

/// Read every token.
pub const SELECT_TOKENS: &str =
    "SELECT id, tenant, admin, hash, created, revoked FROM tokens ORDER BY created, id";

/// Meta key of the schema version.
pub const KEY_VERSION: &str = "schema_version";
/// Meta key of the clean-shutdown flag (`"1"` after a clean stop, `"0"` while open).
pub const KEY_CLEAN: &str = "clean_shutdown";

/// Read sessions in creation order.
pub const SELECT_SESSIONS: &str = "SELECT id, request, tenant FROM sessions ORDER BY created, id";
/// Read records in log order.
pub const SELECT_RECORDS: &str =
    "SELECT session_id, seq, advance, op FROM records ORDER BY session_id, seq";

/// What to do with a database at `found` (its `schema_version`, `None` when it has none).
pub fn plan(found: Option<i64>) -> Result<std::ops::Range<usize>, String> {
    let v = found.unwrap_or(0);
    if v > VERSION {
        return Err(format!(
            "the store has schema version {v}, written by a newer gimbald; this one reads up to \
             {VERSION} (upgrade gimbald, or point it at another store)"
        ));
    }
    if v < 0 {
        return Err(format!("the store has an invalid schema version {v}"));
    }
    Ok(v as usize..VERSION as usize)
}

/// Milliseconds since the Unix epoch (the `created` column; only orders listings).
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_runs_missing_migrations_and_refuses_newer_stores() {
        assert_eq!(plan(None).unwrap(), 0..MIGRATIONS.len());
        assert_eq!(
            plan(Some(VERSION)).unwrap(),
            MIGRATIONS.len()..MIGRATIONS.len()
        );
        assert!(plan(Some(VERSION + 1)).is_err());
        assert_eq!(MIGRATIONS.len() as i64, VERSION);
    }
}
