//! The durability tests' harness: the real `gimbald` binary started on a store (a temporary
//! data directory, or a fresh database on the PostgreSQL server named by
//! `GIMBALD_TEST_DATABASE_URL`), killed with SIGKILL or stopped with SIGTERM, and restarted;
//! a small JSON client; and an oracle, an in-memory server of the same library that replays
//! what a client saw acknowledged, to say what a session must look like after a restart.

use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

/// Where a server keeps its sessions.
#[derive(Debug, Clone)]
pub enum Backend {
    /// A data directory (SQLite).
    Dir(PathBuf),
    /// A PostgreSQL database URL.
    Postgres(String),
}

/// A fresh temporary directory (removed by the test when it passes).
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gimbald-{tag}-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The PostgreSQL server of the run, if one is given: `GIMBALD_TEST_DATABASE_URL` names a
/// database the tests may create databases from (e.g. `postgres://postgres@127.0.0.1:5433/postgres`).
pub fn postgres_url() -> Option<String> {
    match std::env::var("GIMBALD_TEST_DATABASE_URL") {
        Ok(u) if !u.is_empty() => Some(u),
        _ => {
            eprintln!(
                "skipped: no PostgreSQL server given. Set GIMBALD_TEST_DATABASE_URL to a \
                 database URL the tests may CREATE DATABASE from (see .ci/run) to run this test"
            );
            None
        }
    }
}

/// A new, empty database on the test server; its URL.
pub async fn fresh_database(admin_url: &str) -> String {
    let (client, conn) = tokio_postgres::connect(admin_url, tokio_postgres::NoTls)
        .await
        .expect("connect to GIMBALD_TEST_DATABASE_URL");
    tokio::spawn(conn);
    let name = format!("gimbald_test_{}", uuid::Uuid::new_v4().simple());
    client
        .batch_execute(&format!("CREATE DATABASE {name}"))
        .await
        .unwrap();
    // Replace the database part of the URL (after the last '/', before any '?').
    let (base, query) = match admin_url.split_once('?') {
        Some((b, q)) => (b, format!("?{q}")),
        None => (admin_url, String::new()),
    };
    let cut = base.rfind('/').expect("a database URL has a path");
    format!("{}/{name}{query}", &base[..cut])
}

/// A free loopback port (bound then released; the server binds it right after).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Pass among a server's flags to keep authentication on (the harness turns it off otherwise).
pub const WITH_AUTH: &str = "<with-auth>";

/// Run the binary with `args` (a command such as `token list`); its exit code and stdout.
pub fn run_command(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gimbald"))
        .args(args)
        .env_remove("GIMBALD_DATA_DIR")
        .env_remove("GIMBALD_DATABASE_URL")
        .output()
        .expect("run gimbald");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A running gimbald process.
pub struct Server {
    child: Option<Child>,
    /// Its address.
    pub addr: SocketAddr,
    /// Its store.
    pub backend: Backend,
    log: PathBuf,
    extra: Vec<String>,
    client: reqwest::Client,
}

/// How a server start ended.
pub enum Started {
    /// Serving.
    Up(Server),
    /// Exited before serving: its exit code and what it printed.
    Exited(Option<i32>, String),
}

impl Server {
    /// Start the binary on `backend` (extra flags appended) and wait until it serves.
    pub async fn start(backend: &Backend, extra: &[&str]) -> Server {
        match Self::try_start(backend, extra).await {
            Started::Up(s) => s,
            Started::Exited(code, out) => panic!("gimbald exited ({code:?}) at start:\n{out}"),
        }
    }

    /// Start the binary; it may refuse to.
    pub async fn try_start(backend: &Backend, extra: &[&str]) -> Started {
        let port = free_port();
        let addr: SocketAddr = ([127, 0, 0, 1], port).into();
        let log = std::env::temp_dir().join(format!("gimbald-log-{}", uuid::Uuid::new_v4()));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gimbald"));
        cmd.arg("--listen").arg(addr.to_string());
        match backend {
            Backend::Dir(d) => cmd.arg("--data-dir").arg(d),
            Backend::Postgres(u) => cmd.arg("--database-url").arg(u),
        };
        // Authentication is tested in tests/api (tenants), by the contract run and by the
        // token-command test (which asks for it with WITH_AUTH).
        let with_auth = extra.contains(&WITH_AUTH);
        if !with_auth {
            cmd.arg("--no-auth");
        }
        cmd.args(extra.iter().filter(|a| **a != WITH_AUTH))
            .env("GIMBALD_LOG", "gimbald=info")
            .env_remove("GIMBALD_DATA_DIR")
            .env_remove("GIMBALD_DATABASE_URL")
            .env_remove("GIMBALD_EPHEMERAL")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&log).unwrap())
            .stderr(std::fs::File::options().append(true).open(&log).unwrap());
        let mut child = cmd.spawn().expect("spawn gimbald");
        let client = reqwest::Client::builder()
            .timeout(Duration::from_secs(30))
            .build()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                let out = std::fs::read_to_string(&log).unwrap_or_default();
                return Started::Exited(status.code(), out);
            }
            if let Ok(r) = client.get(format!("http://{addr}/healthz")).send().await
                && r.status() == StatusCode::OK
            {
                break;
            }
            assert!(Instant::now() < deadline, "gimbald did not start");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        Started::Up(Server {
            child: Some(child),
            addr,
            backend: backend.clone(),
            log,
            extra: extra.iter().map(|s| s.to_string()).collect(),
            client,
        })
    }

    /// SIGKILL: no chance to flush or checkpoint anything.
    pub fn kill9(&mut self) {
        let mut c = self.child.take().expect("running");
        c.kill().unwrap();
        c.wait().unwrap();
    }

    /// SIGTERM, then wait for the process to exit (it checkpoints and closes the store).
    pub fn sigterm(&mut self) -> std::process::ExitStatus {
        let mut c = self.child.take().expect("running");
        let ok = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        c.wait().unwrap()
    }

    /// Start again on the same store with the same flags.
    pub async fn restart(&self) -> Server {
        assert!(self.child.is_none(), "stop it first");
        let extra: Vec<&str> = self.extra.iter().map(String::as_str).collect();
        Server::start(&self.backend, &extra).await
    }

    /// What the process printed so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// A client for it.
    pub fn client(&self) -> Api {
        Api {
            base: format!("http://{}", self.addr),
            client: self.client.clone(),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A JSON client of one server.
#[derive(Clone)]
pub struct Api {
    /// `http://addr`.
    pub base: String,
    client: reqwest::Client,
}

/// A reply, or the transport error of a request that got none (the server died).
pub type Outcome = Result<(StatusCode, Value, reqwest::header::HeaderMap), String>;

impl Api {
    /// An API client of an in-process server.
    pub fn at(addr: SocketAddr) -> Api {
        Api {
            base: format!("http://{addr}"),
            client: reqwest::Client::new(),
        }
    }

    /// Send a request; JSON body in and out.
    pub async fn send(&self, method: Method, path: &str, body: Option<&Value>) -> Outcome {
        let mut rb = self.client.request(method, format!("{}{path}", self.base));
        if let Some(b) = body {
            rb = rb.json(b);
        }
        let r = rb.send().await.map_err(|e| e.to_string())?;
        let status = r.status();
        let headers = r.headers().clone();
        let text = r.text().await.map_err(|e| e.to_string())?;
        Ok((
            status,
            serde_json::from_str(&text).unwrap_or(Value::Null),
            headers,
        ))
    }

    /// GET, expecting 200.
    pub async fn get(&self, path: &str) -> Value {
        let (s, v, _) = self.send(Method::GET, path, None).await.unwrap();
        assert_eq!(s, StatusCode::OK, "GET {path}: {v}");
        v
    }

    /// Create a session, expecting 201; the created session.
    pub async fn create(&self, body: &Value) -> Value {
        let (s, v, _) = self
            .send(Method::POST, "/v1/sessions", Some(body))
            .await
            .unwrap();
        assert_eq!(s, StatusCode::CREATED, "{v}");
        v
    }
}

/// A mutation a client sends to its session.
#[derive(Debug, Clone)]
pub enum Mutation {
    Step(Value),
    Controller(Value),
    Reference(Value),
    Delete,
}

impl Mutation {
    /// Send it to session `id`.
    pub async fn send(&self, api: &Api, id: &str) -> Outcome {
        let p = format!("/v1/sessions/{id}");
        match self {
            Mutation::Step(b) => api.send(Method::POST, &format!("{p}/step"), Some(b)).await,
            Mutation::Controller(b) => {
                api.send(Method::PUT, &format!("{p}/controller"), Some(b))
                    .await
            }
            Mutation::Reference(b) => {
                api.send(Method::PUT, &format!("{p}/reference"), Some(b))
                    .await
            }
            Mutation::Delete => api.send(Method::DELETE, &p, None).await,
        }
    }
}

/// A session's state with what legitimately differs after a restore removed (`restored`).
pub fn comparable(state: &Value) -> Value {
    let mut s = state.clone();
    if let Some(o) = s.as_object_mut() {
        o.remove("restored");
    }
    s
}

/// The state a mutation's acknowledgement reports.
pub fn acked_state(m: &Mutation, body: &Value) -> Option<Value> {
    match m {
        Mutation::Step(_) | Mutation::Controller(_) | Mutation::Reference(_) => {
            Some(body["state"].clone())
        }
        Mutation::Delete => None,
    }
}

/// An in-memory server of the same library: replays creations and mutations to say what a
/// session must be.
pub struct Oracle {
    pub api: Api,
    _stop: tokio::sync::oneshot::Sender<()>,
}

impl Oracle {
    pub async fn start() -> Oracle {
        let settings = gimbald::server::Settings {
            max_sessions: 100_000,
            auth: false,
            ..Default::default()
        };
        let app = gimbald::server::Application::build(&settings)
            .await
            .expect("oracle");
        let addr = app.local_addr().unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        tokio::spawn(app.run_until_stopped(async move {
            let _ = rx.await;
        }));
        Oracle {
            api: Api::at(addr),
            _stop: tx,
        }
    }

    /// A session created from `request` with `seed`, then `mutations` applied; its id.
    pub async fn replay(&self, request: &Value, seed: u64, mutations: &[Mutation]) -> String {
        let mut body = request.clone();
        body["seed"] = json!(seed);
        let v = self.api.create(&body).await;
        let id = v["id"].as_str().unwrap().to_string();
        for m in mutations {
            let (s, v, _) = m.send(&self.api, &id).await.unwrap();
            assert!(s.is_success(), "the oracle refused {m:?}: {v}");
        }
        id
    }
}

/// Remove a test directory.
pub fn remove(dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
}

/// A small deterministic generator (splitmix64), so every run makes the same choices.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}
