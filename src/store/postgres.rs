//! PostgreSQL, for deployments that want a shared, managed database: the same schema and
//! behaviour as the SQLite store. One writer task group-commits the queued writes; when the
//! server goes away, writes fail fast (`storage-unavailable`) and the writer reconnects, at
//! most once a second, when the next write comes. An advisory lock keeps a second gimbald off
//! the same database, as the file lock does for a data directory.

use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_postgres::{Client, NoTls};

use super::group::{Control, Pending, Request, TokenOp, TokenReply, acknowledge, drain};
use super::open::{Loaded, OpenError, assemble};
use super::schema::{self, KEY_CLEAN, KEY_VERSION, MIGRATIONS};
use crate::auth::TokenRecord;
use crate::session::{Entry, StoreError};

/// Key of the advisory lock one gimbald holds on its database ("gimbald" in ASCII).
const LOCK_KEY: i64 = 0x0067_696d_6261_6c64;
/// Longest wait for a connection.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
/// Least time between reconnection attempts.
const RECONNECT_EVERY: Duration = Duration::from_secs(1);

fn store_error(e: tokio_postgres::Error) -> StoreError {
    StoreError(format!("PostgreSQL: {e}"))
}

/// Connect and, when `lock`, take the advisory lock.
async fn connect(url: &str, lock: bool) -> Result<Client, ConnectError> {
    let (client, connection) =
        tokio::time::timeout(CONNECT_TIMEOUT, tokio_postgres::connect(url, NoTls))
            .await
            .map_err(|_| ConnectError::Io(format!("no answer within {CONNECT_TIMEOUT:?}")))?
            .map_err(|e| ConnectError::Io(e.to_string()))?;
    tokio::spawn(async move {
        if let Err(e) = connection.await {
            tracing::warn!("PostgreSQL connection ended: {e}");
        }
    });
    if !lock {
        return Ok(client);
    }
    let locked: bool = client
        .query_one("SELECT pg_try_advisory_lock($1)", &[&LOCK_KEY])
        .await
        .map_err(|e| ConnectError::Io(e.to_string()))?
        .get(0);
    if !locked {
        return Err(ConnectError::Locked);
    }
    Ok(client)
}

enum ConnectError {
    Io(String),
    Locked,
}

/// Connect, migrate, read everything, and start the writer task on `requests`.
pub(super) async fn start(
    url: &str,
    serve: bool,
    requests: mpsc::UnboundedReceiver<Request>,
) -> Result<Loaded, OpenError> {
    let shown = super::open::redact(url);
    let mut client = connect(url, serve).await.map_err(|e| match e {
        ConnectError::Io(e) => {
            OpenError::Io(format!("cannot connect to PostgreSQL at {shown}: {e}"))
        }
        ConnectError::Locked => OpenError::Incompatible(format!(
            "the PostgreSQL database at {shown} is in use by another gimbald (advisory lock \
             {LOCK_KEY:#x} held); stop it or give another database"
        )),
    })?;
    let sql = |e: tokio_postgres::Error| OpenError::Io(format!("PostgreSQL at {shown}: {e}"));
    let has_meta: bool = client
        .query_one("SELECT to_regclass('gimbald_meta') IS NOT NULL", &[])
        .await
        .map_err(sql)?
        .get(0);
    let found = if has_meta {
        client
            .query_opt(
                "SELECT value FROM gimbald_meta WHERE key = $1",
                &[&KEY_VERSION],
            )
            .await
            .map_err(sql)?
            .map(|r| r.get::<_, String>(0).parse::<i64>().unwrap_or(-1))
    } else {
        None
    };
    let plan = schema::plan(found).map_err(|m| OpenError::Incompatible(format!("{shown}: {m}")))?;
    for k in plan {
        let tx = client.transaction().await.map_err(sql)?;
        tx.batch_execute(MIGRATIONS[k]).await.map_err(sql)?;
        tx.execute(
            "INSERT INTO gimbald_meta (key, value) VALUES ($1, $2)
             ON CONFLICT (key) DO UPDATE SET value = EXCLUDED.value",
            &[&KEY_VERSION, &(k + 1).to_string()],
        )
        .await
        .map_err(sql)?;
        tx.commit().await.map_err(sql)?;
    }
    if !serve {
        tokio::spawn(writer(url.to_string(), false, Some(client), requests));
        return Ok(Loaded::default());
    }
    let sessions = client
        .query(schema::SELECT_SESSIONS, &[])
        .await
        .map_err(sql)?
        .into_iter()
        .map(|r| (r.get(0), r.get(1), r.get(2)))
        .collect();
    let records = client
        .query(schema::SELECT_RECORDS, &[])
        .await
        .map_err(sql)?
        .into_iter()
        .map(|r| (r.get(0), r.get(1), r.get(2), r.get(3)))
        .collect();
    let clean = client
        .query_opt(
            "SELECT value FROM gimbald_meta WHERE key = $1",
            &[&KEY_CLEAN],
        )
        .await
        .map_err(sql)?
        .is_some_and(|r| r.get::<_, String>(0) == "1");
    set_meta(&client, KEY_CLEAN, "0").await.map_err(sql)?;
    let loaded = Loaded {
        sessions: assemble(sessions, records)?,
        clean,
    };
    tokio::spawn(writer(url.to_string(), true, Some(client), requests));
    Ok(loaded)
}

async fn set_meta(client: &Client, key: &str, value: &str) -> Result<(), tokio_postgres::Error> {
    client
        .execute(
            "INSERT INTO gimbald_meta (key, value) VALUES ($1, $2)
             ON CONFLICT (key) DO UPDATE SET value = EXCLUDED.value",
            &[&key, &value],
        )
        .await
        .map(|_| ())
}

/// The writer task: each turn commits every write waiting, in one transaction, reconnecting
/// first if the connection was lost.
async fn writer(
    url: String,
    lock: bool,
    mut client: Option<Client>,
    mut requests: mpsc::UnboundedReceiver<Request>,
) {
    let mut last_attempt: Option<Instant> = None;
    while let Some(first) = requests.recv().await {
        let (group, close) = drain(first, &mut requests);
        if client.as_ref().is_some_and(Client::is_closed) {
            client = None;
        }
        if client.is_none() && last_attempt.is_none_or(|t| t.elapsed() >= RECONNECT_EVERY) {
            last_attempt = Some(Instant::now());
            match connect(&url, lock).await {
                Ok(c) => {
                    tracing::info!("reconnected to PostgreSQL");
                    client = Some(c);
                }
                Err(ConnectError::Io(e)) => tracing::warn!("PostgreSQL unreachable: {e}"),
                Err(ConnectError::Locked) => {
                    tracing::error!("another gimbald took the PostgreSQL database's lock")
                }
            }
        }
        if !group.is_empty() {
            let t0 = std::time::Instant::now();
            let outcome = match client.as_mut() {
                Some(c) => commit(c, &group).await,
                None => Err(StoreError(
                    "PostgreSQL is unreachable (reconnecting)".into(),
                )),
            };
            super::group::observe(t0, group.len(), outcome.is_ok());
            if let Err(e) = &outcome {
                tracing::warn!("store write of {} entries failed: {e}", group.len());
            }
            acknowledge(group, &outcome);
        }
        if let Some(Control::Tokens((op, reply))) = close {
            let r = match client.as_mut() {
                Some(c) => tokens(c, op).await,
                None => Err(StoreError("PostgreSQL is unreachable".into())),
            };
            let _ = reply.send(r);
            continue;
        }
        if let Some(Control::Close(clean, done)) = close {
            let r = match &client {
                _ if !clean => Ok(()),
                Some(c) => set_meta(c, KEY_CLEAN, "1").await.map_err(store_error),
                None => Err(StoreError("PostgreSQL is unreachable".into())),
            };
            let _ = done.send(r);
            return;
        }
    }
}

/// A token operation.
async fn tokens(client: &mut Client, op: TokenOp) -> Result<TokenReply, StoreError> {
    match op {
        TokenOp::List => {
            let rows = client
                .query(schema::SELECT_TOKENS, &[])
                .await
                .map_err(store_error)?;
            Ok(TokenReply::List(
                rows.into_iter()
                    .map(|r| TokenRecord {
                        id: r.get(0),
                        tenant: r.get(1),
                        admin: r.get::<_, i64>(2) != 0,
                        hash: r.get(3),
                        created: r.get(4),
                        revoked: r.get(5),
                    })
                    .collect(),
            ))
        }
        TokenOp::Add(t) => {
            client
                .execute(
                    "INSERT INTO tokens (id, tenant, admin, hash, created, revoked)
                     VALUES ($1, $2, $3, $4, $5, NULL)",
                    &[&t.id, &t.tenant, &i64::from(t.admin), &t.hash, &t.created],
                )
                .await
                .map_err(store_error)?;
            Ok(TokenReply::Done(true))
        }
        TokenOp::Revoke(id) => {
            let n = client
                .execute(
                    "UPDATE tokens SET revoked = $2 WHERE id = $1 AND revoked IS NULL",
                    &[&id, &schema::now_ms()],
                )
                .await
                .map_err(store_error)?;
            Ok(TokenReply::Done(n > 0))
        }
    }
}

async fn commit(client: &mut Client, group: &[Pending]) -> Result<(), StoreError> {
    let tx = client.transaction().await.map_err(store_error)?;
    for p in group {
        match &p.entry {
            Entry::Create {
                id,
                tenant,
                request,
            } => {
                tx.execute(
                    "INSERT INTO sessions (id, created, request, tenant) VALUES ($1, $2, $3, $4)",
                    &[
                        &id.to_string(),
                        &schema::now_ms(),
                        &request.to_string(),
                        tenant,
                    ],
                )
                .await
                .map_err(store_error)?;
            }
            Entry::Append { id, seq, record } => {
                let op =
                    serde_json::to_string(&record.op).map_err(|e| StoreError(e.to_string()))?;
                tx.execute(
                    "INSERT INTO records (session_id, seq, advance, op) VALUES ($1, $2, $3, $4)",
                    &[
                        &id.to_string(),
                        &(*seq as i64),
                        &(record.advance as i64),
                        &op,
                    ],
                )
                .await
                .map_err(store_error)?;
            }
            Entry::Extend { id, seq, advance } => {
                let n = tx
                    .execute(
                        "UPDATE records SET advance = advance + $3 WHERE session_id = $1 AND seq = $2",
                        &[&id.to_string(), &(*seq as i64), &(*advance as i64)],
                    )
                    .await
                    .map_err(store_error)?;
                if n != 1 {
                    return Err(StoreError(format!(
                        "session {id}: no record {seq} to extend (the store was changed underneath)"
                    )));
                }
            }
            Entry::Delete { id } => {
                let id = id.to_string();
                tx.execute("DELETE FROM records WHERE session_id = $1", &[&id])
                    .await
                    .map_err(store_error)?;
                tx.execute("DELETE FROM sessions WHERE id = $1", &[&id])
                    .await
                    .map_err(store_error)?;
            }
        }
    }
    tx.commit().await.map_err(store_error)
}
