//! The embedded default: one SQLite file in the data directory, in WAL mode with
//! `synchronous = FULL` (a commit is on disk, WAL fsynced, before it is acknowledged), written
//! by one thread that group-commits whatever is queued.

use std::path::{Path, PathBuf};

use rusqlite::{Connection, OptionalExtension, Transaction, params};
use tokio::sync::{mpsc, oneshot};

use super::group::{Control, Pending, Request, TokenOp, TokenReply, acknowledge, drain, observe};
use super::open::{Loaded, OpenError, assemble};
use super::schema::{self, KEY_CLEAN, KEY_VERSION, MIGRATIONS};
use crate::auth::TokenRecord;
use crate::session::{Entry, StoreError};

/// Name of the database file in the data directory.
pub const FILE_NAME: &str = "gimbald.sqlite3";

/// `PRAGMA application_id` of a gimbald store ("GDM1"), so a foreign SQLite file is told apart.
const APPLICATION_ID: i32 = 0x4744_4D31;

/// Open the database at `path`, read it, and start its writer thread on `requests`.
pub(super) async fn start(
    path: PathBuf,
    max_bytes: Option<u64>,
    serve: bool,
    requests: mpsc::UnboundedReceiver<Request>,
) -> Result<Loaded, OpenError> {
    let (tx, rx) = oneshot::channel();
    std::thread::Builder::new()
        .name("gimbald-sqlite".into())
        .spawn(move || match open(&path, max_bytes, serve) {
            Err(e) => {
                let _ = tx.send(Err(e));
            }
            Ok((conn, loaded)) => {
                let _ = tx.send(Ok(loaded));
                let checkpointer = if serve {
                    Checkpointer::start(&path)
                } else {
                    None
                };
                writer(conn, requests, checkpointer);
            }
        })
        .map_err(|e| OpenError::Io(format!("cannot start the store's writer: {e}")))?;
    rx.await
        .map_err(|_| OpenError::Io("the store's writer stopped while opening".into()))?
}

fn store_error(e: rusqlite::Error) -> StoreError {
    StoreError(format!("SQLite: {e}"))
}

/// Open, check and migrate the database; when `serve`, read its sessions and mark it open.
fn open(
    path: &Path,
    max_bytes: Option<u64>,
    serve: bool,
) -> Result<(Connection, Loaded), OpenError> {
    let shown = path.display();
    let unusable = |e: rusqlite::Error| {
        OpenError::Incompatible(format!(
            "{shown} is not a usable SQLite database (corrupt, or not a database): {e}; move it \
             away to start with an empty store, or restore it from a backup"
        ))
    };
    let conn =
        Connection::open(path).map_err(|e| OpenError::Io(format!("cannot open {shown}: {e}")))?;
    conn.busy_timeout(std::time::Duration::from_secs(5))
        .map_err(unusable)?;
    let app: i32 = conn
        .query_row("PRAGMA application_id", [], |r| r.get(0))
        .map_err(unusable)?;
    let tables: i64 = conn
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table'",
            [],
            |r| r.get(0),
        )
        .map_err(unusable)?;
    if app != APPLICATION_ID && (app != 0 || tables > 0) {
        return Err(OpenError::Incompatible(format!(
            "{shown} is a SQLite database of another application (application_id {app:#x}, \
             {tables} tables), not a gimbald store; give another --data-dir"
        )));
    }
    let check: String = conn
        .query_row("PRAGMA quick_check", [], |r| r.get(0))
        .map_err(unusable)?;
    if check != "ok" {
        return Err(OpenError::Incompatible(format!(
            "{shown} is corrupt (quick_check: {check}); restore it from a backup"
        )));
    }
    let mode: String = conn
        .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
        .map_err(unusable)?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(OpenError::Io(format!(
            "{shown}: cannot use WAL mode (got {mode})"
        )));
    }
    // FULL: the WAL is fsynced at every commit, so an acknowledged write survives power loss
    // (NORMAL would survive a process crash only). The WAL file is cut back to 4 MiB after a
    // checkpoint, so its size stays bounded.
    conn.execute_batch(
        "PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON; PRAGMA journal_size_limit = 4194304;",
    )
    .map_err(unusable)?;
    if let Some(max) = max_bytes {
        let page: i64 = conn
            .query_row("PRAGMA page_size", [], |r| r.get(0))
            .map_err(unusable)?;
        let pages = (max / page.max(512) as u64).max(1);
        let set: i64 = conn
            .query_row(&format!("PRAGMA max_page_count = {pages}"), [], |r| {
                r.get(0)
            })
            .map_err(unusable)?;
        if set as u64 > pages {
            return Err(OpenError::Incompatible(format!(
                "{shown} already holds {set} pages of {page} bytes, more than --max-store-mb                  allows; raise it"
            )));
        }
    }
    let mut conn = conn;
    migrate(&mut conn).map_err(|e| match e {
        Migration::Refused(m) => OpenError::Incompatible(format!("{shown}: {m}")),
        Migration::Sql(e) => unusable(e),
    })?;
    if !serve {
        return Ok((conn, Loaded::default()));
    }
    let loaded = load(&conn).map_err(|e| match e {
        Load::Sql(e) => unusable(e),
        Load::Rows(e) => e,
    })?;
    set_meta(&conn, KEY_CLEAN, "0").map_err(unusable)?;
    Ok((conn, loaded))
}

enum Migration {
    Refused(String),
    Sql(rusqlite::Error),
}

fn migrate(conn: &mut Connection) -> Result<(), Migration> {
    let has_meta: bool = conn
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'gimbald_meta'",
            [],
            |r| r.get::<_, i64>(0),
        )
        .map_err(Migration::Sql)?
        > 0;
    let found = if has_meta {
        conn.query_row(
            "SELECT value FROM gimbald_meta WHERE key = ?1",
            [KEY_VERSION],
            |r| r.get::<_, String>(0),
        )
        .optional()
        .map_err(Migration::Sql)?
        .map(|v| v.parse::<i64>().unwrap_or(-1))
    } else {
        None
    };
    for k in schema::plan(found).map_err(Migration::Refused)? {
        let tx = conn.transaction().map_err(Migration::Sql)?;
        tx.execute_batch(MIGRATIONS[k]).map_err(Migration::Sql)?;
        tx.execute(
            "INSERT INTO gimbald_meta (key, value) VALUES (?1, ?2)
             ON CONFLICT (key) DO UPDATE SET value = excluded.value",
            params![KEY_VERSION, (k + 1).to_string()],
        )
        .map_err(Migration::Sql)?;
        tx.execute_batch(&format!("PRAGMA application_id = {APPLICATION_ID}"))
            .map_err(Migration::Sql)?;
        tx.commit().map_err(Migration::Sql)?;
    }
    Ok(())
}

enum Load {
    Sql(rusqlite::Error),
    Rows(OpenError),
}

fn load(conn: &Connection) -> Result<Loaded, Load> {
    let sessions = conn
        .prepare(schema::SELECT_SESSIONS)
        .and_then(|mut s| {
            s.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                .collect::<Result<Vec<(String, String, String)>, _>>()
        })
        .map_err(Load::Sql)?;
    let records = conn
        .prepare(schema::SELECT_RECORDS)
        .and_then(|mut s| {
            s.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))?
                .collect::<Result<Vec<(String, i64, i64, String)>, _>>()
        })
        .map_err(Load::Sql)?;
    let clean = conn
        .query_row(
            "SELECT value FROM gimbald_meta WHERE key = ?1",
            [KEY_CLEAN],
            |r| r.get::<_, String>(0),
        )
        .optional()
        .map_err(Load::Sql)?
        .is_some_and(|v| v == "1");
    Ok(Loaded {
        sessions: assemble(sessions, records).map_err(Load::Rows)?,
        clean,
    })
}

fn set_meta(conn: &Connection, key: &str, value: &str) -> Result<(), rusqlite::Error> {
    conn.execute(
        "INSERT INTO gimbald_meta (key, value) VALUES (?1, ?2)
         ON CONFLICT (key) DO UPDATE SET value = excluded.value",
        params![key, value],
    )
    .map(|_| ())
}

/// How often the WAL is copied back into the database file.
const CHECKPOINT_EVERY: std::time::Duration = std::time::Duration::from_millis(500);

/// A thread with its own connection that checkpoints the WAL into the database file every
/// [`CHECKPOINT_EVERY`] (passive: it never blocks the writer), so commits never pay for a
/// checkpoint themselves (SQLite's automatic checkpoint, run inside the commit that crosses
/// 1,000 pages, is turned off on the writer's connection).
struct Checkpointer {
    stop: std::sync::mpsc::Sender<()>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Checkpointer {
    fn start(path: &Path) -> Option<Checkpointer> {
        let conn = Connection::open(path).ok()?;
        let (stop, stopped) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("gimbald-sqlite-checkpoint".into())
            .spawn(move || {
                while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
                    stopped.recv_timeout(CHECKPOINT_EVERY)
                {
                    if let Err(e) = conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))
                    {
                        tracing::warn!("WAL checkpoint failed: {e}");
                    }
                }
            })
            .ok()?;
        Some(Checkpointer {
            stop,
            thread: Some(thread),
        })
    }

    /// Stop and wait (its connection closes, so the writer's close is the last one).
    fn finish(mut self) {
        let _ = self.stop.send(());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The writer thread: each turn commits every write waiting, in one transaction.
fn writer(
    mut conn: Connection,
    mut requests: mpsc::UnboundedReceiver<Request>,
    checkpointer: Option<Checkpointer>,
) {
    if checkpointer.is_some()
        && let Err(e) = conn.execute_batch("PRAGMA wal_autocheckpoint = 0")
    {
        tracing::warn!("cannot move WAL checkpoints off the write path: {e}");
    }
    let mut checkpointer = checkpointer;
    while let Some(first) = requests.blocking_recv() {
        let (group, close) = drain(first, &mut requests);
        if !group.is_empty() {
            let t0 = std::time::Instant::now();
            let outcome = commit(&mut conn, &group);
            observe(t0, group.len(), outcome.is_ok());
            if let Err(e) = &outcome {
                tracing::warn!("store write of {} entries failed: {e}", group.len());
            }
            acknowledge(group, &outcome);
        }
        if let Some(Control::Tokens((op, reply))) = close {
            let _ = reply.send(tokens(&mut conn, op));
            continue;
        }
        if let Some(Control::Close(clean, done)) = close {
            if let Some(c) = checkpointer.take() {
                c.finish();
            }
            let r = if clean {
                set_meta(&conn, KEY_CLEAN, "1").map_err(store_error)
            } else {
                Ok(())
            };
            // Closing checkpoints the WAL into the database file and removes it, so a stopped
            // store is one self-contained file (to copy, back up or move).
            let closed = conn.close().map_err(|(_, e)| store_error(e));
            let _ = done.send(r.and(closed));
            return;
        }
    }
}

/// A token operation, in its own transaction.
fn tokens(conn: &mut Connection, op: TokenOp) -> Result<TokenReply, StoreError> {
    match op {
        TokenOp::List => {
            let mut s = conn
                .prepare_cached(schema::SELECT_TOKENS)
                .map_err(store_error)?;
            let rows = s
                .query_map([], |r| {
                    Ok(TokenRecord {
                        id: r.get(0)?,
                        tenant: r.get(1)?,
                        admin: r.get::<_, i64>(2)? != 0,
                        hash: r.get(3)?,
                        created: r.get(4)?,
                        revoked: r.get(5)?,
                    })
                })
                .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
                .map_err(store_error)?;
            Ok(TokenReply::List(rows))
        }
        TokenOp::Add(t) => {
            conn.execute(
                "INSERT INTO tokens (id, tenant, admin, hash, created, revoked)
                 VALUES (?1, ?2, ?3, ?4, ?5, NULL)",
                params![t.id, t.tenant, i64::from(t.admin), t.hash, t.created],
            )
            .map_err(store_error)?;
            Ok(TokenReply::Done(true))
        }
        TokenOp::Revoke(id) => {
            let n = conn
                .execute(
                    "UPDATE tokens SET revoked = ?2 WHERE id = ?1 AND revoked IS NULL",
                    params![id, schema::now_ms()],
                )
                .map_err(store_error)?;
            Ok(TokenReply::Done(n > 0))
        }
    }
}

fn commit(conn: &mut Connection, group: &[Pending]) -> Result<(), StoreError> {
    let tx = conn.transaction().map_err(store_error)?;
    for p in group {
        apply(&tx, &p.entry)?;
    }
    tx.commit().map_err(store_error)
}

fn apply(tx: &Transaction<'_>, entry: &Entry) -> Result<(), StoreError> {
    let run = |sql: &str, params: &[&dyn rusqlite::ToSql]| -> Result<usize, StoreError> {
        tx.prepare_cached(sql)
            .and_then(|mut s| s.execute(params))
            .map_err(store_error)
    };
    match entry {
        Entry::Create {
            id,
            tenant,
            request,
        } => {
            run(
                "INSERT INTO sessions (id, created, request, tenant) VALUES (?1, ?2, ?3, ?4)",
                &[
                    &id.to_string(),
                    &schema::now_ms(),
                    &request.to_string(),
                    tenant,
                ],
            )?;
        }
        Entry::Append { id, seq, record } => {
            let op = serde_json::to_string(&record.op).map_err(|e| StoreError(e.to_string()))?;
            run(
                "INSERT INTO records (session_id, seq, advance, op) VALUES (?1, ?2, ?3, ?4)",
                &[
                    &id.to_string(),
                    &(*seq as i64),
                    &(record.advance as i64),
                    &op,
                ],
            )?;
        }
        Entry::Extend { id, seq, advance } => {
            let n = run(
                "UPDATE records SET advance = advance + ?3 WHERE session_id = ?1 AND seq = ?2",
                &[&id.to_string(), &(*seq as i64), &(*advance as i64)],
            )?;
            if n != 1 {
                return Err(StoreError(format!(
                    "session {id}: no record {seq} to extend (the store was changed underneath)"
                )));
            }
        }
        Entry::Delete { id } => {
            let id = id.to_string();
            run("DELETE FROM records WHERE session_id = ?1", &[&id])?;
            run("DELETE FROM sessions WHERE id = ?1", &[&id])?;
        }
    }
    Ok(())
}
