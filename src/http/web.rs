//! The browser viewer: its HTML pages and static assets, embedded in the binary from `web/` in
//! the repository (so the viewer works offline and needs no build step: the sources are plain
//! ES modules; `web/README.md` describes them).
//!
//! Routes (outside the OpenAPI document, which describes the API only):
//! - `GET /`, `GET /sessions/{id}`, `GET /geometry`, `GET /sweeps`: the pages, for a client whose `Accept`
//!   names `text/html` (a browser); any other client gets the API's 404 problem, as before the
//!   viewer existed. An unknown session id is a 404 page.
//! - `GET /static/{build}/{path}`: the assets. `build` is a hash of every embedded asset, so an
//!   asset URL names exactly one content and is cached for a year (`immutable`); a page is
//!   revalidated on every load (`no-cache` with an `ETag`) and names the current build. Other
//!   builds are 404. `static/{build}/openapi.json` is the service's OpenAPI document among
//!   them (the forms are built from it), so it too travels compressed and cached.
//!
//! Each asset is compressed once per process, on first use (brotli and gzip, kept only where
//! they save a tenth), and served in the best encoding the client accepts, with
//! `Vary: Accept-Encoding` and one `ETag` per encoding; `If-None-Match` gets a 304. Pages carry a Content-Security-Policy that allows
//! only this origin (scripts, styles, images, fetches and the websocket streams).
//!
//! Development: with `GIMBALD_WEB_DIR=web` in the environment the same asset names are read
//! from that directory on every request (uncompressed, `no-cache`), so editing the viewer needs
//! no rebuild. Only names in the embedded table are served, so the variable cannot expose other
//! files.

use std::io::Write;
use std::path::PathBuf;
use std::sync::{LazyLock, OnceLock};

use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use uuid::Uuid;

use super::extract::ApiPath;
use super::state::AppState;
use super::wire::ApiError;

/// One embedded file: its path under `web/` and its bytes.
macro_rules! assets {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/web/", $path)) as &[u8]),)*]
    };
}

/// Every file the viewer serves, by its path under `web/` (a test checks that this is every
/// file there but `README.md`).
const FILES: &[(&str, &[u8])] = assets![
    "index.html",
    "session.html",
    "geometry.html",
    "sweeps.html",
    "notfound.html",
    "icon.svg",
    "css/app.css",
    "js/api.js",
    "js/chart.js",
    "js/dom.js",
    "js/format.js",
    "js/geometry.js",
    "js/gimbal3d.js",
    "js/index.js",
    "js/model.js",
    "js/plots.js",
    "js/presets.js",
    "js/ring.js",
    "js/schemaform.js",
    "js/session.js",
    "js/stream.js",
    "js/sweeps.js",
    "js/theme.js",
    "js/torus3d.js",
    "js/view3d.js",
    "vendor/VERSIONS",
    "vendor/three/LICENSE",
    "vendor/three/three.min.js",
    "vendor/uplot/LICENSE",
    "vendor/uplot/uPlot.min.css",
    "vendor/uplot/uplot.min.js",
];

/// The pages (templates among [`FILES`]): `{{root}}` becomes the relative path from the page to
/// the service root (so the viewer also works behind a proxy that adds a path prefix),
/// `{{static}}` the asset prefix of this build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Page {
    Index,
    Session,
    Geometry,
    Sweeps,
    NotFound,
}

impl Page {
    fn file(self) -> &'static str {
        match self {
            Page::Index => "index.html",
            Page::Session => "session.html",
            Page::Geometry => "geometry.html",
            Page::Sweeps => "sweeps.html",
            Page::NotFound => "notfound.html",
        }
    }

    /// How many path segments below the root the page is served at.
    fn depth(self) -> usize {
        match self {
            Page::Index | Page::Geometry | Page::Sweeps => 0,
            Page::Session | Page::NotFound => 1,
        }
    }
}

/// The Content-Security-Policy of the pages: this origin only. Inline styles are allowed for
/// the `style` attributes the chart libraries set; no inline script is.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; \
                   img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; \
                   base-uri 'self'; form-action 'self'; frame-ancestors 'none'";

/// A representation ready to send: its bytes, and the compressed variants worth having
/// (computed on first use: a few hundred milliseconds for the largest library).
struct Encoded {
    content_type: &'static str,
    identity: Bytes,
    compressed: OnceLock<Compressed>,
    /// Hash of the identity bytes (hex), the stem of every ETag.
    tag: String,
}

#[derive(Default)]
struct Compressed {
    gzip: Option<Bytes>,
    br: Option<Bytes>,
}

/// The embedded assets and the pages rendered for this build.
struct Built {
    /// Hash of every embedded file (hex, 16 digits).
    build: String,
    assets: Vec<(&'static str, Encoded)>,
    pages: Vec<(Page, Encoded)>,
}

static BUILT: LazyLock<Built> = LazyLock::new(build);

/// The build id: a hash of every embedded file's path and bytes.
fn build_id() -> String {
    let mut h = Fnv::new();
    for (path, bytes) in FILES {
        h.write(path.as_bytes());
        h.write(&[0]);
        h.write(bytes);
    }
    // The API document is served among the assets too, so it is part of the build.
    h.write(OPENAPI.get().map_or(&[][..], |s| s.as_bytes()));
    format!("{:016x}", h.finish())
}

/// The OpenAPI document (what `/openapi.json` serves), given to [`router`]: the viewer builds
/// its forms from it, and fetches it as an asset (`static/<build>/openapi.json`), compressed
/// and cached like the others (152 KB, 18 KB gzipped).
static OPENAPI: OnceLock<String> = OnceLock::new();

fn build() -> Built {
    let build = build_id();
    let mut assets: Vec<(&'static str, Encoded)> = FILES
        .iter()
        .map(|(path, bytes)| {
            (
                *path,
                Encoded::new(content_type(path), Bytes::from_static(bytes)),
            )
        })
        .collect();
    if let Some(spec) = OPENAPI.get() {
        assets.push((
            "openapi.json",
            Encoded::new("application/json", Bytes::from(spec.clone())),
        ));
    }
    let pages = [
        Page::Index,
        Page::Session,
        Page::Geometry,
        Page::Sweeps,
        Page::NotFound,
    ]
    .into_iter()
    .map(|p| {
        let html = render(p, embedded(p.file()).unwrap_or_default(), &build);
        (p, Encoded::new("text/html; charset=utf-8", html.into()))
    })
    .collect();
    Built {
        build,
        assets,
        pages,
    }
}

fn embedded(path: &str) -> Option<&'static [u8]> {
    FILES.iter().find(|(p, _)| *p == path).map(|(_, b)| *b)
}

/// A page template with its placeholders filled in.
fn render(page: Page, template: &[u8], build: &str) -> Vec<u8> {
    let root = if page.depth() == 0 {
        "./".to_string()
    } else {
        "../".repeat(page.depth())
    };
    String::from_utf8_lossy(template)
        .replace("{{static}}", &format!("{root}static/{build}"))
        .replace("{{root}}", &root)
        .into_bytes()
}

impl Encoded {
    fn new(content_type: &'static str, identity: Bytes) -> Self {
        let mut h = Fnv::new();
        h.write(&identity);
        Self {
            content_type,
            tag: format!("{:016x}", h.finish()),
            identity,
            compressed: OnceLock::new(),
        }
    }

    /// Uncompressed only (the development directory).
    fn plain(content_type: &'static str, identity: Vec<u8>) -> Self {
        let e = Self::new(content_type, identity.into());
        let _ = e.compressed.set(Compressed::default());
        e
    }

    /// The compressed variants, each kept only when it saves at least a tenth.
    fn compressed(&self) -> &Compressed {
        self.compressed.get_or_init(|| {
            let data = &self.identity;
            if self.content_type.starts_with("image/png") || data.len() <= 256 {
                return Compressed::default();
            }
            let worth = |c: Vec<u8>| (c.len() * 10 < data.len() * 9).then(|| Bytes::from(c));
            Compressed {
                gzip: worth(gzip(data)),
                br: worth(brotli(data)),
            }
        })
    }

    /// Compress on a blocking thread (the first request of an asset), then respond.
    async fn respond_async(
        &'static self,
        req: &HeaderMap,
        cache_control: &'static str,
    ) -> Response {
        if self.compressed.get().is_none() {
            let _ = tokio::task::spawn_blocking(move || {
                self.compressed();
            })
            .await;
        }
        self.respond(req, cache_control)
    }

    /// The response to a request with these headers, cached as `cache_control` says.
    fn respond(&self, req: &HeaderMap, cache_control: &'static str) -> Response {
        let accepts = AcceptEncoding::of(req);
        let c = self.compressed();
        let (body, encoding, etag) = match (&c.br, &c.gzip) {
            (Some(b), _) if accepts.br => (b, Some("br"), format!("\"{}.br\"", self.tag)),
            (_, Some(g)) if accepts.gzip => (g, Some("gzip"), format!("\"{}.gz\"", self.tag)),
            _ => (&self.identity, None, format!("\"{}\"", self.tag)),
        };
        let mut headers = HeaderMap::new();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static(self.content_type),
        );
        headers.insert(
            header::CACHE_CONTROL,
            HeaderValue::from_static(cache_control),
        );
        headers.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
        headers.insert(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        );
        if let Ok(v) = HeaderValue::from_str(&etag) {
            headers.insert(header::ETAG, v);
        }
        if let Some(e) = encoding {
            headers.insert(header::CONTENT_ENCODING, HeaderValue::from_static(e));
        }
        if self.content_type.starts_with("text/html") {
            headers.insert(
                header::CONTENT_SECURITY_POLICY,
                HeaderValue::from_static(CSP),
            );
        }
        if if_none_match(req, &etag) {
            return (StatusCode::NOT_MODIFIED, headers).into_response();
        }
        (StatusCode::OK, headers, body.clone()).into_response()
    }
}

/// Which encodings a request accepts (`Accept-Encoding`, with `q=0` meaning "not").
#[derive(Debug, Default, PartialEq)]
struct AcceptEncoding {
    br: bool,
    gzip: bool,
}

impl AcceptEncoding {
    fn of(req: &HeaderMap) -> Self {
        let mut a = Self::default();
        for value in req.get_all(header::ACCEPT_ENCODING) {
            for item in value.to_str().unwrap_or("").split(',') {
                let mut parts = item.split(';');
                let name = parts.next().unwrap_or("").trim().to_ascii_lowercase();
                let refused = parts.any(|p| {
                    p.trim()
                        .strip_prefix("q=")
                        .and_then(|q| q.trim().parse::<f64>().ok())
                        .is_some_and(|q| q <= 0.0)
                });
                match name.as_str() {
                    "br" => a.br = !refused,
                    "gzip" | "x-gzip" => a.gzip = !refused,
                    "*" if !refused => {
                        a.br = true;
                        a.gzip = true;
                    }
                    _ => {}
                }
            }
        }
        a
    }
}

/// Whether `If-None-Match` names `etag` (or is `*`).
fn if_none_match(req: &HeaderMap, etag: &str) -> bool {
    req.get_all(header::IF_NONE_MATCH).iter().any(|v| {
        v.to_str().unwrap_or("").split(',').any(|t| {
            let t = t.trim();
            t == "*" || t.trim_start_matches("W/") == etag
        })
    })
}

/// Whether the client wants HTML (a browser navigating), from `Accept`.
fn wants_html(req: &HeaderMap) -> bool {
    req.get_all(header::ACCEPT).iter().any(|v| {
        v.to_str().unwrap_or("").split(',').any(|m| {
            let mut parts = m.split(';');
            let media = parts.next().unwrap_or("").trim();
            let refused = parts.any(|p| p.trim() == "q=0" || p.trim() == "q=0.0");
            !refused && (media.eq_ignore_ascii_case("text/html"))
        })
    })
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next().unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "js" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "json" => "application/json",
        _ => "text/plain; charset=utf-8",
    }
}

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    // Writing to a Vec cannot fail.
    let _ = e.write_all(data);
    e.finish().unwrap_or_default()
}

fn brotli(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        // Quality 9 of 11: within a few percent of 11 at a tenth of the time.
        let mut w = brotli::CompressorWriter::new(&mut out, 4096, 9, 22);
        let _ = w.write_all(data);
    }
    out
}

/// FNV-1a, 64 bits: a stable content hash for ETags and the build id (not for security).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// The development directory, if `GIMBALD_WEB_DIR` names one.
fn dev_dir() -> Option<PathBuf> {
    static DIR: LazyLock<Option<PathBuf>> =
        LazyLock::new(|| std::env::var_os("GIMBALD_WEB_DIR").map(PathBuf::from));
    DIR.clone()
}

/// The built table: hashes and page rendering only (compression is per asset, on first use).
fn built() -> &'static Built {
    &BUILT
}

async fn page(page: Page, req: &HeaderMap, status: StatusCode) -> Response {
    let b = built();
    let mut r = if let Some(dir) = dev_dir() {
        let template = std::fs::read(dir.join(page.file())).unwrap_or_default();
        Encoded::plain(
            "text/html; charset=utf-8",
            render(page, &template, &b.build),
        )
        .respond(req, "no-cache")
    } else {
        match b.pages.iter().find(|(p, _)| *p == page) {
            Some((_, e)) => e.respond_async(req, "no-cache").await,
            None => return ApiError::not_found("no such page").into_response(),
        }
    };
    if r.status() == StatusCode::OK {
        *r.status_mut() = status;
    }
    r
}

async fn index(headers: HeaderMap) -> Response {
    if !wants_html(&headers) {
        return ApiError::not_found("no such route").into_response();
    }
    page(Page::Index, &headers, StatusCode::OK).await
}

async fn geometry(headers: HeaderMap) -> Response {
    if !wants_html(&headers) {
        return ApiError::not_found("no such route").into_response();
    }
    page(Page::Geometry, &headers, StatusCode::OK).await
}

async fn sweeps(headers: HeaderMap) -> Response {
    if !wants_html(&headers) {
        return ApiError::not_found("no such route").into_response();
    }
    page(Page::Sweeps, &headers, StatusCode::OK).await
}

async fn session(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> Response {
    if !wants_html(&headers) {
        return ApiError::not_found("no such route").into_response();
    }
    let known = Uuid::parse_str(&id)
        .ok()
        .is_some_and(|id| state.registry.get(id).is_ok());
    if known {
        page(Page::Session, &headers, StatusCode::OK).await
    } else {
        page(Page::NotFound, &headers, StatusCode::NOT_FOUND).await
    }
}

async fn asset(ApiPath((build, path)): ApiPath<(String, String)>, headers: HeaderMap) -> Response {
    let b = built();
    if build != b.build {
        return ApiError::not_found("no such asset in this build").into_response();
    }
    let Some((name, e)) = b.assets.iter().find(|(p, _)| *p == path) else {
        return ApiError::not_found("no such asset").into_response();
    };
    if let Some(dir) = dev_dir().filter(|_| *name != "openapi.json") {
        return match std::fs::read(dir.join(name)) {
            Ok(bytes) => Encoded::plain(e.content_type, bytes).respond(&headers, "no-cache"),
            Err(_) => ApiError::not_found("no such asset").into_response(),
        };
    }
    e.respond_async(&headers, "public, max-age=31536000, immutable")
        .await
}

/// The viewer's routes, to merge into the application router; `openapi` is the service's
/// OpenAPI document (the same in every router of a process: the first one given is kept).
pub fn router(openapi: String) -> Router<AppState> {
    let _ = OPENAPI.set(openapi);
    Router::new()
        .route("/", get(index))
        .route("/geometry", get(geometry))
        .route("/sweeps", get(sweeps))
        .route("/sessions/{id}", get(session))
        .route("/static/{build}/{*path}", get(asset))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(header::HeaderName, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.append(k.clone(), HeaderValue::from_static(v));
        }
        h
    }

    #[test]
    fn every_file_under_web_is_embedded() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("web");
        let mut found = Vec::new();
        let mut stack = vec![root.clone()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    let rel = p.strip_prefix(&root).unwrap().to_string_lossy().to_string();
                    if rel != "README.md" {
                        found.push(rel);
                    }
                }
            }
        }
        found.sort();
        let mut listed: Vec<String> = FILES.iter().map(|(p, _)| p.to_string()).collect();
        listed.sort();
        assert_eq!(found, listed, "FILES in src/http/web.rs must list web/");
    }

    #[test]
    fn pages_name_this_build_and_root() {
        let build = build_id();
        for page in [
            Page::Index,
            Page::Session,
            Page::Geometry,
            Page::Sweeps,
            Page::NotFound,
        ] {
            let html = render(page, embedded(page.file()).unwrap(), &build);
            let html = String::from_utf8(html).unwrap();
            assert!(!html.contains("{{"), "{page:?} has an unfilled placeholder");
            let prefix = if page.depth() == 0 { "./" } else { "../" };
            if page != Page::NotFound {
                assert!(
                    html.contains(&format!("{prefix}static/{build}/")),
                    "{page:?} does not load this build's assets"
                );
            }
        }
    }

    #[test]
    fn accept_encoding_is_parsed_with_q_values() {
        let a = AcceptEncoding::of(&headers(&[(
            header::ACCEPT_ENCODING,
            "gzip, deflate, br;q=0",
        )]));
        assert_eq!(
            a,
            AcceptEncoding {
                br: false,
                gzip: true
            }
        );
        let a = AcceptEncoding::of(&headers(&[(header::ACCEPT_ENCODING, "br;q=0.5, *")]));
        assert!(a.br && a.gzip);
        assert_eq!(
            AcceptEncoding::of(&HeaderMap::new()),
            AcceptEncoding::default()
        );
    }

    #[test]
    fn only_html_clients_get_pages() {
        assert!(wants_html(&headers(&[(
            header::ACCEPT,
            "text/html,application/xhtml+xml,*/*;q=0.8"
        )])));
        assert!(!wants_html(&headers(&[(header::ACCEPT, "*/*")])));
        assert!(!wants_html(&headers(&[(header::ACCEPT, "text/html;q=0")])));
        assert!(!wants_html(&HeaderMap::new()));
    }

    #[test]
    fn compressed_variants_round_trip_and_etags_revalidate() {
        let data = b"the double-gimbal torus ".repeat(200);
        let e = Encoded::new("text/javascript; charset=utf-8", data.clone().into());
        let gz = e.compressed().gzip.as_ref().expect("gzip variant");
        let mut out = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&gz[..]), &mut out).unwrap();
        assert_eq!(out, data);
        let br = e.compressed().br.as_ref().expect("brotli variant");
        let mut out = Vec::new();
        std::io::Read::read_to_end(&mut brotli::Decompressor::new(&br[..], 4096), &mut out)
            .unwrap();
        assert_eq!(out, data);

        let r = e.respond(
            &headers(&[(header::ACCEPT_ENCODING, "gzip, br")]),
            "no-cache",
        );
        assert_eq!(r.headers()[header::CONTENT_ENCODING], "br");
        let etag = r.headers()[header::ETAG].to_str().unwrap().to_string();
        let mut again = headers(&[(header::ACCEPT_ENCODING, "gzip, br")]);
        again.insert(header::IF_NONE_MATCH, HeaderValue::from_str(&etag).unwrap());
        assert_eq!(
            e.respond(&again, "no-cache").status(),
            StatusCode::NOT_MODIFIED
        );
        let plain = e.respond(&HeaderMap::new(), "no-cache");
        assert!(plain.headers().get(header::CONTENT_ENCODING).is_none());
        assert_ne!(plain.headers()[header::ETAG], etag.as_str());
    }
}
