//! The server's credentials: the live tokens (from the store, read again every 2 s so tokens made
//! or revoked by `gimbald token` take effect), the in-memory tokens of a server without a
//! store, and single-use stream tickets.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::auth::{Keyring, Principal, TokenRecord};
use crate::store::Store;

/// How long a stream ticket stays valid.
pub const TICKET_TTL: Duration = Duration::from_secs(30);
/// Most unused tickets kept (older ones are dropped first).
const MAX_TICKETS: usize = 10_000;
/// How often the server reads the tokens again (new and revoked tokens take effect within it).
pub const TOKEN_REFRESH: Duration = Duration::from_secs(2);

/// The server's authentication state.
#[derive(Debug)]
pub struct Auth {
    /// `false`: every request is [`Principal::anonymous`].
    pub enabled: bool,
    /// Live tokens.
    pub keyring: Keyring,
    /// Where tokens are kept (`None`: in memory only, ephemeral servers).
    pub store: Option<Arc<Store>>,
    tickets: Mutex<HashMap<String, (Principal, Instant)>>,
    /// The tokens of a server without a store.
    memory: Mutex<Vec<TokenRecord>>,
}

impl Auth {
    /// Authentication on or off, with tokens kept in `store`.
    pub fn new(enabled: bool, store: Option<Arc<Store>>) -> Self {
        Self {
            enabled,
            keyring: Keyring::default(),
            store,
            tickets: Mutex::new(HashMap::new()),
            memory: Mutex::new(Vec::new()),
        }
    }

    /// Keep a new token (in the store, or in memory without one) and make it live.
    pub async fn add(&self, record: TokenRecord) -> Result<(), crate::session::StoreError> {
        match &self.store {
            Some(s) => s.add_token(record.clone()).await?,
            None => self
                .memory
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(record.clone()),
        }
        self.keyring.insert(&record);
        Ok(())
    }

    /// Every token, revoked ones included.
    pub async fn all(&self) -> Result<Vec<TokenRecord>, crate::session::StoreError> {
        match &self.store {
            Some(s) => s.tokens().await,
            None => Ok(self
                .memory
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone()),
        }
    }

    /// Revoke a token by id (at once on this server); whether a live one had it.
    pub async fn revoke(&self, id: &str) -> Result<bool, crate::session::StoreError> {
        let found = match &self.store {
            Some(s) => s.revoke_token(id).await?,
            None => {
                let mut m = self.memory.lock().unwrap_or_else(|e| e.into_inner());
                let hit = m.iter_mut().find(|r| r.id == id && r.revoked.is_none());
                let found = hit.is_some();
                if let Some(r) = hit {
                    r.revoked = Some(crate::store::schema::now_ms());
                }
                found
            }
        };
        let records = self.all().await?;
        self.keyring.replace(&records);
        Ok(found)
    }

    /// A single-use stream ticket for `who`.
    pub fn issue_ticket(&self, who: Principal) -> String {
        let ticket = uuid::Uuid::new_v4().simple().to_string();
        let mut t = self.tickets.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        t.retain(|_, (_, at)| now.duration_since(*at) < TICKET_TTL);
        if t.len() >= MAX_TICKETS
            && let Some(oldest) = t
                .iter()
                .min_by_key(|(_, (_, at))| *at)
                .map(|(k, _)| k.clone())
        {
            t.remove(&oldest);
        }
        t.insert(ticket.clone(), (who, now));
        ticket
    }

    /// Use a ticket up: its principal if it is valid.
    pub fn redeem(&self, ticket: &str) -> Option<Principal> {
        let mut t = self.tickets.lock().unwrap_or_else(|e| e.into_inner());
        let (who, at) = t.remove(ticket)?;
        (at.elapsed() < TICKET_TTL).then_some(who)
    }

    /// Read the tokens again.
    pub async fn refresh(&self) -> Result<(), crate::session::StoreError> {
        let records = self.all().await?;
        self.keyring.replace(&records);
        Ok(())
    }
}

/// Keep the keyring in step with the store (tokens created or revoked by `gimbald token`).
pub fn spawn_refresh(auth: Arc<Auth>, mut shutdown: tokio::sync::watch::Receiver<bool>) {
    if auth.store.is_none() || !auth.enabled {
        return;
    }
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(TOKEN_REFRESH);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = shutdown.wait_for(|s| *s) => return,
            }
            if let Err(e) = auth.refresh().await {
                tracing::warn!("cannot read the tokens again: {e}");
            }
        }
    });
}
