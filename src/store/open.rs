//! What opening a store takes and gives: where it is, why it may fail, what it held.

use std::path::PathBuf;

use crate::session::StoredSession;

/// Where sessions are kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A SQLite database in this directory (created if missing), locked against a second
    /// process; `max_bytes` caps the database's size (writes beyond it fail as on a full disk).
    Dir {
        /// The data directory.
        path: PathBuf,
        /// Largest size of the database, bytes (`None`: as much as the disk holds).
        max_bytes: Option<u64>,
    },
    /// A PostgreSQL database.
    Postgres(String),
}

impl Location {
    /// For logs: the directory, or the database URL without its password.
    pub fn describe(&self) -> String {
        match self {
            Location::Dir { path, .. } => format!("SQLite in {}", path.display()),
            Location::Postgres(url) => format!("PostgreSQL at {}", redact(url)),
        }
    }
}

/// Why a store could not be opened (the server does not start).
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Another process holds the data directory.
    #[error(
        "data directory {dir} is in use by another gimbald (lock held on {lock}); stop it or give \
         another --data-dir"
    )]
    Locked {
        /// The directory.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
    },
    /// The database exists but is not one this version can use.
    #[error("{0}")]
    Incompatible(String),
    /// The database cannot be read or written.
    #[error("{0}")]
    Io(String),
}

/// What a store held when it was opened.
#[derive(Debug, Default)]
pub struct Loaded {
    /// Every session, with its log.
    pub sessions: Vec<StoredSession>,
    /// The last process closed the store cleanly (its running sessions were checkpointed
    /// after their runs stopped).
    pub clean: bool,
}

/// The URL with its password hidden (for logs and errors).
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s + 3 => {
            let creds = &url[s + 3..at];
            match creds.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &creds[..c], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// Rebuild the sessions from rows read in order: sessions by creation, records by (session,
/// seq). Records must be dense from 0; a gap means the database was edited by hand.
pub fn assemble(
    sessions: Vec<(String, String, String)>,
    records: Vec<(String, i64, i64, String)>,
) -> Result<Vec<StoredSession>, OpenError> {
    use std::collections::HashMap;
    let bad = |what: String| OpenError::Incompatible(format!("unreadable store: {what}"));
    let mut out = Vec::with_capacity(sessions.len());
    let mut index = HashMap::new();
    for (id, request, tenant) in sessions {
        let uuid = uuid::Uuid::parse_str(&id).map_err(|e| bad(format!("session id {id}: {e}")))?;
        let request = serde_json::from_str(&request)
            .map_err(|e| bad(format!("session {id}: request: {e}")))?;
        index.insert(id, out.len());
        out.push(StoredSession {
            id: uuid,
            tenant,
            request,
            records: Vec::new(),
        });
    }
    for (id, seq, advance, op) in records {
        let Some(&k) = index.get(&id) else {
            return Err(bad(format!("record of unknown session {id}")));
        };
        let s = &mut out[k];
        if seq != s.records.len() as i64 {
            return Err(bad(format!("session {id}: record {seq} out of order")));
        }
        let op = serde_json::from_str(&op)
            .map_err(|e| bad(format!("session {id}: record {seq}: {e}")))?;
        let advance =
            u64::try_from(advance).map_err(|_| bad(format!("session {id}: negative advance")))?;
        s.records.push(crate::session::Record { advance, op });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::{Op, Record};

    #[test]
    fn assemble_orders_records_and_rejects_gaps() {
        let id = uuid::Uuid::new_v4().to_string();
        let sessions = vec![(
            id.clone(),
            "{\"inertia\":{}}".to_string(),
            "default".to_string(),
        )];
        let records = vec![
            (id.clone(), 0, 5, "{\"op\":\"step\"}".to_string()),
            (id.clone(), 1, 0, "{\"op\":\"pause\"}".to_string()),
        ];
        let out = assemble(sessions.clone(), records).unwrap();
        assert_eq!(
            out[0].records,
            vec![
                Record {
                    advance: 5,
                    op: Op::Step
                },
                Record {
                    advance: 0,
                    op: Op::Pause
                }
            ]
        );
        let gap = vec![(id.clone(), 1, 5, "{\"op\":\"step\"}".to_string())];
        assert!(assemble(sessions.clone(), gap).is_err());
        let orphan = vec![("x".to_string(), 0, 5, "{\"op\":\"step\"}".to_string())];
        assert!(assemble(sessions, orphan).is_err());
    }
}

#[cfg(test)]
mod redact_tests {
    use super::redact;

    #[test]
    fn passwords_are_hidden() {
        assert_eq!(
            redact("postgres://gimbal:secret@db:5432/gimbald"),
            "postgres://gimbal:***@db:5432/gimbald"
        );
        assert_eq!(redact("postgres://db/gimbald"), "postgres://db/gimbald");
        assert_eq!(redact("postgres://gimbal@db/x"), "postgres://gimbal@db/x");
    }
}
