//! One Foxglove client: advertising the sessions it may see as they come and go, serving its
//! subscriptions latest-wins, and its service calls and publications.
//!
//! The connection's loop owns every piece of its state (channels, subscriptions, drop counts),
//! so nothing is shared or locked per message. A reader task parses what the client sends;
//! service calls and publications run on their own tasks (a step may wait for a session's step
//! lock) and hand their answers back through a bounded queue. Each subscribed session is a
//! stream of its `watch` of published states: a slow client only ever sees the newest state
//! and counts the ones it skipped (`version` gaps), as the native stream does, and a status
//! message tells it so at most once a second. A send that takes longer than [`SEND_TIMEOUT`]
//! ends the connection; nothing it does slows a simulation or another client.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::ws::Message;
use futures_util::stream::{BoxStream, SelectAll};
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use tokio::sync::{broadcast, mpsc};
use uuid::Uuid;

use super::protocol::{self, Channel, ClientBinary, ClientOp, Level};
use super::services::{self, Context};
use super::topics::{self, SceneClock, Topic};
use crate::http::stream::frame::StateFrame;
use crate::http::stream::{PING_INTERVAL, SEND_TIMEOUT};
use crate::session::{Lifecycle, Published, Session};

/// At most one drop report per this period.
pub const DROP_REPORT_PERIOD: Duration = Duration::from_secs(1);

static SENT: std::sync::LazyLock<metrics::Counter> =
    std::sync::LazyLock::new(|| metrics::counter!("gimbald_foxglove_messages_sent_total"));
static DROPPED: std::sync::LazyLock<metrics::Counter> =
    std::sync::LazyLock::new(|| metrics::counter!("gimbald_foxglove_messages_dropped_total"));

/// What the reader task passes on.
pub(super) enum Inbound {
    Op(ClientOp),
    Publish {
        channel: u32,
        payload: Vec<u8>,
    },
    Call {
        service: u32,
        call: u32,
        encoding: String,
        payload: Vec<u8>,
    },
    Bad(String),
}

/// A session the client was told about.
struct Advertised {
    session: Arc<Session>,
    /// Channel id per topic (in [`Topic::ALL`] order).
    channels: [u32; 4],
    /// Subscription id per topic.
    subs: [Option<u32>; 4],
    /// Whether a stream of its states is in `updates`.
    watched: bool,
    last_version: u64,
    scene: SceneClock,
    next_event: u64,
}

impl Advertised {
    fn subscribed(&self) -> bool {
        self.subs.iter().any(Option::is_some)
    }
}

fn index(t: Topic) -> usize {
    Topic::ALL.iter().position(|x| *x == t).unwrap_or(0)
}

struct Conn<W> {
    tx: W,
    ctx: Context,
    sessions: HashMap<Uuid, Advertised>,
    channels: HashMap<u32, (Uuid, Topic)>,
    subscriptions: HashMap<u32, (Uuid, Topic)>,
    client_channels: HashMap<u32, Uuid>,
    next_channel: u32,
    updates: SelectAll<BoxStream<'static, (Uuid, Arc<Published>)>>,
    clock: u64,
    drops: u64,
    dropped_reported: u64,
    last_report: Option<Instant>,
    answers: mpsc::Sender<Message>,
}

/// Serve one client over `tx`/`rx` until it leaves, stops reading, or the server stops.
pub async fn serve<W, R, E>(tx: W, mut rx: R, ctx: Context)
where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send + 'static,
    E: std::error::Error + Send + 'static,
{
    let (in_tx, mut inbound) = mpsc::channel::<Inbound>(256);
    let reader = tokio::spawn(async move {
        while let Some(msg) = rx.next().await {
            let item = match msg {
                Ok(Message::Text(t)) => match serde_json::from_str::<ClientOp>(t.as_str()) {
                    Ok(op) => Inbound::Op(op),
                    Err(e) => Inbound::Bad(format!("unreadable message: {e}")),
                },
                Ok(Message::Binary(b)) => match protocol::parse_binary(&b) {
                    Ok(ClientBinary::Publish { channel, payload }) => Inbound::Publish {
                        channel,
                        payload: payload.to_vec(),
                    },
                    Ok(ClientBinary::ServiceCall {
                        service,
                        call,
                        encoding,
                        payload,
                    }) => Inbound::Call {
                        service,
                        call,
                        encoding: encoding.to_string(),
                        payload: payload.to_vec(),
                    },
                    Err(e) => Inbound::Bad(e),
                },
                Ok(Message::Close(_)) | Err(_) => return,
                Ok(_) => continue,
            };
            if in_tx.send(item).await.is_err() {
                return;
            }
        }
    });
    let (answers, mut answered) = mpsc::channel::<Message>(64);
    let mut lifecycle = ctx.registry.lifecycle();
    let mut shutdown = ctx.registry.shutdown_signal();
    let mut stopping =
        Box::pin(async move { crate::http::stream::conn::signalled(&mut shutdown).await });
    let mut conn = Conn {
        tx,
        ctx,
        sessions: HashMap::new(),
        channels: HashMap::new(),
        subscriptions: HashMap::new(),
        client_channels: HashMap::new(),
        next_channel: 1,
        updates: SelectAll::new(),
        clock: 0,
        drops: 0,
        dropped_reported: 0,
        last_report: None,
        answers,
    };
    let session_id = Uuid::new_v4().to_string();
    let hello = protocol::server_info(&["time", "services", "clientPublish"], &session_id);
    if !conn.send(hello).await
        || !conn
            .send(protocol::advertise_services(services::advertised()))
            .await
        || !conn.resync(true).await
    {
        reader.abort();
        return;
    }
    let mut ping =
        tokio::time::interval_at(tokio::time::Instant::now() + PING_INTERVAL, PING_INTERVAL);
    let mut report = tokio::time::interval(DROP_REPORT_PERIOD);
    loop {
        let ok = tokio::select! {
            biased;
            _ = &mut stopping => {
                let _ = conn.tx.send(crate::http::stream::frame::close(1001, "server shutting down")).await;
                break;
            }
            m = inbound.recv() => match m {
                Some(m) => conn.inbound(m).await,
                None => break,
            },
            Some(a) = answered.recv() => conn.send(a).await,
            e = lifecycle.recv() => match e {
                Ok(Lifecycle::Added(s)) => conn.added(s).await,
                Ok(Lifecycle::Removed(id)) => conn.removed(id).await,
                Err(broadcast::error::RecvError::Lagged(_)) => conn.resync(false).await,
                Err(broadcast::error::RecvError::Closed) => break,
            },
            Some((id, p)) = conn.updates.next() => conn.update(id, p).await,
            _ = report.tick() => conn.report_drops().await,
            _ = ping.tick() => conn.send(Message::Ping(Vec::new().into())).await,
        };
        if !ok {
            break;
        }
    }
    reader.abort();
}

impl<W: Sink<Message> + Unpin + Send> Conn<W> {
    async fn send(&mut self, m: Message) -> bool {
        matches!(
            tokio::time::timeout(SEND_TIMEOUT, self.tx.send(m)).await,
            Ok(Ok(()))
        )
    }

    async fn status(&mut self, level: Level, message: &str) -> bool {
        self.send(protocol::status(level, message, None)).await
    }

    /// Bring the advertised set in line with the registry (at the start, and after falling
    /// behind its lifecycle events).
    async fn resync(&mut self, first: bool) -> bool {
        let live: Vec<Arc<Session>> = self
            .ctx
            .registry
            .list()
            .into_iter()
            .filter(|s| self.ctx.visible(s))
            .collect();
        let gone: Vec<Uuid> = self
            .sessions
            .keys()
            .filter(|id| !live.iter().any(|s| s.id == **id))
            .copied()
            .collect();
        for id in gone {
            if !self.removed(id).await {
                return false;
            }
        }
        let mut channels = Vec::new();
        for s in live {
            if !self.sessions.contains_key(&s.id) {
                channels.extend(self.adopt(s));
            }
        }
        // One message per 256 sessions keeps each well under a client's size limits; a new
        // client always gets one, if empty.
        if channels.is_empty() {
            return !first || self.send(protocol::advertise(&[])).await;
        }
        for part in channels.chunks(1024) {
            if !self.send(protocol::advertise(part)).await {
                return false;
            }
        }
        true
    }

    /// Take a session on; its channels, to advertise.
    fn adopt(&mut self, s: Arc<Session>) -> Vec<Channel> {
        let mut ids = [0u32; 4];
        let mut out = Vec::with_capacity(4);
        for (k, t) in Topic::ALL.into_iter().enumerate() {
            let id = self.next_channel;
            self.next_channel = self.next_channel.wrapping_add(1).max(1);
            ids[k] = id;
            self.channels.insert(id, (s.id, t));
            out.push(Channel {
                id,
                topic: t.name(&s.id),
                encoding: topics::ENCODING,
                schema_name: t.schema_name(),
                schema: t.schema(),
                schema_encoding: topics::SCHEMA_ENCODING,
            });
        }
        let next_event = s.events_since(u64::MAX).1;
        self.sessions.insert(
            s.id,
            Advertised {
                session: s,
                channels: ids,
                subs: [None; 4],
                watched: false,
                last_version: 0,
                scene: SceneClock::default(),
                next_event,
            },
        );
        out
    }

    async fn added(&mut self, s: Arc<Session>) -> bool {
        if !self.ctx.visible(&s) || self.sessions.contains_key(&s.id) {
            return true;
        }
        let channels = self.adopt(s);
        self.send(protocol::advertise(&channels)).await
    }

    async fn removed(&mut self, id: Uuid) -> bool {
        let Some(a) = self.sessions.remove(&id) else {
            return true;
        };
        for c in a.channels {
            self.channels.remove(&c);
        }
        for s in a.subs.into_iter().flatten() {
            self.subscriptions.remove(&s);
        }
        self.client_channels.retain(|_, s| *s != id);
        self.send(protocol::unadvertise(&a.channels)).await
    }

    async fn inbound(&mut self, m: Inbound) -> bool {
        match m {
            Inbound::Op(ClientOp::Subscribe { subscriptions }) => {
                let mut errors = Vec::new();
                let mut fresh = Vec::new();
                for sub in subscriptions {
                    if self.subscriptions.contains_key(&sub.id) {
                        errors.push(format!("subscription id {} is already in use", sub.id));
                        continue;
                    }
                    let Some(&(sid, topic)) = self.channels.get(&sub.channel_id) else {
                        errors.push(format!("no channel {}", sub.channel_id));
                        continue;
                    };
                    let Some(a) = self.sessions.get_mut(&sid) else {
                        continue;
                    };
                    if let Some(old) = a.subs[index(topic)].replace(sub.id) {
                        self.subscriptions.remove(&old);
                    }
                    self.subscriptions.insert(sub.id, (sid, topic));
                    if !a.watched {
                        a.watched = true;
                        let mut rx = a.session.subscribe();
                        rx.mark_unchanged();
                        self.updates.push(Box::pin(futures_util::stream::unfold(
                            rx,
                            move |mut rx| async move {
                                rx.changed().await.ok()?;
                                let p = rx.borrow_and_update().clone();
                                Some(((sid, p), rx))
                            },
                        )));
                    }
                    fresh.push((sid, topic));
                }
                // The newest state at once on each new subscription, as the native stream does.
                for (sid, topic) in fresh {
                    if !self.initial(sid, topic).await {
                        return false;
                    }
                }
                for e in errors {
                    if !self.status(Level::Error, &e).await {
                        return false;
                    }
                }
                true
            }
            Inbound::Op(ClientOp::Unsubscribe { subscription_ids }) => {
                for id in subscription_ids {
                    if let Some((sid, topic)) = self.subscriptions.remove(&id)
                        && let Some(a) = self.sessions.get_mut(&sid)
                    {
                        a.subs[index(topic)] = None;
                    }
                }
                true
            }
            Inbound::Op(ClientOp::Advertise { channels }) => {
                let mut errors = Vec::new();
                for c in channels {
                    match self.publish_target(&c.topic, &c.encoding) {
                        Ok(sid) => {
                            self.client_channels.insert(c.id, sid);
                        }
                        Err(e) => errors.push(e),
                    }
                }
                for e in errors {
                    if !self.status(Level::Error, &e).await {
                        return false;
                    }
                }
                true
            }
            Inbound::Op(ClientOp::Unadvertise { channel_ids }) => {
                for id in channel_ids {
                    self.client_channels.remove(&id);
                }
                true
            }
            Inbound::Publish { channel, payload } => {
                let Some(sid) = self.client_channels.get(&channel).copied() else {
                    return self
                        .status(
                            Level::Error,
                            &format!("no client channel {channel} is advertised"),
                        )
                        .await;
                };
                let Some(session) = self.sessions.get(&sid).map(|a| a.session.clone()) else {
                    return true;
                };
                let answers = self.answers.clone();
                tokio::spawn(async move {
                    if let Err(e) = services::publish_reference(&session, &payload).await {
                        let _ = answers.send(protocol::status(Level::Error, &e, None)).await;
                    }
                });
                true
            }
            Inbound::Call {
                service,
                call,
                encoding,
                payload,
            } => {
                let ctx = self.ctx.clone();
                let answers = self.answers.clone();
                tokio::spawn(async move {
                    let m = services::call(&ctx, service, call, &encoding, &payload).await;
                    for m in m {
                        let _ = answers.send(m).await;
                    }
                });
                true
            }
            Inbound::Bad(e) => self.status(Level::Error, &e).await,
        }
    }

    /// The session a client may publish a reference to on `topic`.
    fn publish_target(&self, topic: &str, encoding: &str) -> Result<Uuid, String> {
        let id = topic
            .strip_prefix("/sessions/")
            .and_then(|r| r.strip_suffix("/reference"))
            .and_then(|id| Uuid::parse_str(id).ok())
            .ok_or_else(|| {
                format!("clients may publish only on /sessions/{{id}}/reference, not {topic}")
            })?;
        if encoding != topics::ENCODING {
            return Err(format!("{topic}: only json is accepted, not {encoding}"));
        }
        if !self.sessions.contains_key(&id) {
            return Err(format!("{topic}: no such session"));
        }
        Ok(id)
    }

    /// Send the newest state of `sid` on a topic just subscribed.
    async fn initial(&mut self, sid: Uuid, topic: Topic) -> bool {
        let Some(a) = self.sessions.get_mut(&sid) else {
            return true;
        };
        let p = a.session.subscribe().borrow().clone();
        if topic == Topic::Scene {
            a.scene = SceneClock::default();
        }
        if topic == Topic::Events {
            return true;
        }
        a.last_version = a.last_version.max(p.version);
        self.emit(sid, &p, Some(topic)).await
    }

    async fn update(&mut self, sid: Uuid, p: Arc<Published>) -> bool {
        let Some(a) = self.sessions.get_mut(&sid) else {
            return true;
        };
        if !a.subscribed() || p.version <= a.last_version {
            a.last_version = a.last_version.max(p.version);
            return true;
        }
        let skipped = p.version - a.last_version - 1;
        let streams = [Topic::State, Topic::Tf]
            .iter()
            .filter(|t| a.subs[index(**t)].is_some())
            .count() as u64;
        if a.last_version > 0 && skipped > 0 {
            self.drops += skipped * streams;
            DROPPED.increment(skipped * streams);
        }
        a.last_version = p.version;
        self.emit(sid, &p, None).await
    }

    /// Send what the subscriptions of `sid` (or only `only`) show of `p`.
    async fn emit(&mut self, sid: Uuid, p: &Published, only: Option<Topic>) -> bool {
        let Some(a) = self.sessions.get_mut(&sid) else {
            return true;
        };
        let wanted = |t: Topic| only.is_none_or(|o| o == t);
        let sample = StateFrame::of_published(p, &a.session.config.inertia).sample;
        let stamp = topics::nanos(p.t);
        let mut out: Vec<Message> = Vec::with_capacity(5);
        if let Some(sub) = a.subs[index(Topic::State)].filter(|_| wanted(Topic::State)) {
            out.push(protocol::message_data(sub, stamp, &topics::state(&sample)));
        }
        if let Some(sub) = a.subs[index(Topic::Tf)].filter(|_| wanted(Topic::Tf)) {
            let m = topics::tf(p.t, p.state.theta, p.state.phi);
            out.push(protocol::message_data(sub, stamp, &m));
        }
        if let Some(sub) = a.subs[index(Topic::Scene)].filter(|_| wanted(Topic::Scene)) {
            let target = topics::target_of(&sample);
            if a.scene.due(p.t, target) {
                out.push(protocol::message_data(
                    sub,
                    stamp,
                    &topics::scene(p.t, target),
                ));
            }
        }
        if let Some(sub) = a.subs[index(Topic::Events)].filter(|_| only.is_none()) {
            let (events, next) = a.session.events_since(a.next_event);
            a.next_event = next;
            for e in &events {
                out.push(protocol::message_data(
                    sub,
                    topics::nanos(e.t),
                    &topics::event(e),
                ));
            }
        }
        if out.is_empty() {
            return true;
        }
        if stamp > self.clock {
            self.clock = stamp;
            if !self.send(protocol::time(stamp)).await {
                return false;
            }
        }
        for m in out {
            SENT.increment(1);
            if !self.send(m).await {
                return false;
            }
        }
        true
    }

    /// Tell the client how many messages it skipped since the last report.
    async fn report_drops(&mut self) -> bool {
        let new = self.drops - self.dropped_reported;
        if new == 0 {
            return true;
        }
        let due = self
            .last_report
            .is_none_or(|t| t.elapsed() >= DROP_REPORT_PERIOD);
        if !due {
            return true;
        }
        self.dropped_reported = self.drops;
        self.last_report = Some(Instant::now());
        let message = format!(
            "dropped {new} messages since the last report ({} in all): this client reads \
             slower than the sessions publish, so it gets only their newest states",
            self.drops
        );
        self.send(protocol::status(Level::Warning, &message, Some("dropped")))
            .await
    }
}
