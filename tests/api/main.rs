//! HTTP API tests: one binary, one real server per test (see `helpers`), only the wire API.

mod control;
mod docs;
mod geometry;
mod helpers;
mod openapi;
mod problems;
mod sessions;
mod stream;
mod web;
