//! The viewer's routes (src/http/web.rs): pages for browsers only, the 404 problem for other
//! clients as before, assets compressed and cached by build, ETags revalidated. The pages
//! themselves are tested in a browser (tests/browser).

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::TestApp;

const HTML: &str = "text/html,application/xhtml+xml,*/*;q=0.8";

async fn get(app: &TestApp, path: &str, headers: &[(&str, &str)]) -> reqwest::Response {
    let mut req = app.client.get(app.url(path));
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    req.send().await.unwrap()
}

/// The asset prefix `static/<build>` a page names.
fn static_prefix(html: &str) -> String {
    let at = html.find("static/").expect("the page loads assets");
    html[at..at + "static/".len() + 16].to_string()
}

#[tokio::test]
async fn pages_answer_browsers_and_other_clients_get_the_404_problem() {
    let app = TestApp::spawn().await;
    for path in ["/", "/geometry"] {
        let r = get(&app, path, &[("accept", HTML)]).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        let h = r.headers();
        assert!(h["content-type"].to_str().unwrap().starts_with("text/html"));
        assert_eq!(h["cache-control"], "no-cache");
        assert!(
            h["content-security-policy"]
                .to_str()
                .unwrap()
                .contains("default-src 'self'")
        );
        assert!(h.contains_key("etag"));

        let r = get(&app, path, &[("accept", "application/json")]).await;
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "{path}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        let r = get(&app, path, &[]).await;
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "{path} without Accept");
    }
    let id = app
        .create(&json!({"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2}}))
        .await;
    let r = get(&app, &format!("/sessions/{id}"), &[("accept", HTML)]).await;
    assert_eq!(r.status(), StatusCode::OK);
    let body = r.text().await.unwrap();
    assert!(body.contains("data-testid=\"sim-time\""));
    assert!(
        body.contains("../static/"),
        "a page one level down loads ../static/"
    );
    for missing in ["00000000-0000-0000-0000-000000000000", "not-a-uuid"] {
        let r = get(&app, &format!("/sessions/{missing}"), &[("accept", HTML)]).await;
        assert_eq!(r.status(), StatusCode::NOT_FOUND);
        assert!(
            r.headers()["content-type"]
                .to_str()
                .unwrap()
                .starts_with("text/html")
        );
    }
    let r = get(&app, &format!("/sessions/{id}"), &[]).await;
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
}

#[tokio::test]
async fn pages_revalidate_with_their_etag() {
    let app = TestApp::spawn().await;
    let r = get(&app, "/", &[("accept", HTML)]).await;
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    let r = get(&app, "/", &[("accept", HTML), ("if-none-match", &etag)]).await;
    assert_eq!(r.status(), StatusCode::NOT_MODIFIED);
    assert!(r.text().await.unwrap().is_empty());
}

#[tokio::test]
async fn assets_are_compressed_cached_by_build_and_revalidate() {
    let app = TestApp::spawn().await;
    let html = get(&app, "/", &[("accept", HTML)])
        .await
        .text()
        .await
        .unwrap();
    let prefix = static_prefix(&html);
    let css = format!("/{prefix}/css/app.css");

    let plain = get(&app, &css, &[]).await;
    assert_eq!(plain.status(), StatusCode::OK);
    let h = plain.headers().clone();
    assert!(h["content-type"].to_str().unwrap().starts_with("text/css"));
    assert_eq!(h["cache-control"], "public, max-age=31536000, immutable");
    assert_eq!(h["vary"], "accept-encoding");
    assert!(!h.contains_key("content-encoding"));
    let size = plain.bytes().await.unwrap().len();

    for (accept, encoding) in [
        ("gzip, deflate, br", "br"),
        ("gzip", "gzip"),
        ("br;q=0, gzip", "gzip"),
    ] {
        let r = get(&app, &css, &[("accept-encoding", accept)]).await;
        assert_eq!(r.headers()["content-encoding"], encoding, "{accept}");
        let etag = r.headers()["etag"].to_str().unwrap().to_string();
        assert_ne!(etag, h["etag"].to_str().unwrap(), "one ETag per encoding");
        assert!(
            r.bytes().await.unwrap().len() < size,
            "{encoding} is smaller"
        );
        let again = get(
            &app,
            &css,
            &[("accept-encoding", accept), ("if-none-match", &etag)],
        )
        .await;
        assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    }

    // The OpenAPI document among the assets is the service's own.
    let copy = get(&app, &format!("/{prefix}/openapi.json"), &[]).await;
    assert_eq!(
        copy.headers()["cache-control"],
        "public, max-age=31536000, immutable"
    );
    let served = get(&app, "/openapi.json", &[]).await.text().await.unwrap();
    assert_eq!(copy.text().await.unwrap(), served);

    for bad in [
        "/static/0000000000000000/css/app.css".to_string(),
        format!("/{prefix}/no/such/file.js"),
        format!("/{prefix}/../Cargo.toml"),
        format!("/{prefix}/%2e%2e/Cargo.toml"),
        format!("/{prefix}/README.md"),
    ] {
        let r = get(&app, &bad, &[]).await;
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "{bad}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
    }
}
