//! HTTP API tests: one binary, one real server per test (see `helpers`), only the wire API.

mod admission;
mod auth;
mod control;
mod docs;
mod edges;
mod foxglove;
mod geometry;
mod helpers;
mod openapi;
mod operations;
mod problems;
mod quotas;
mod sessions;
mod stream;
mod sweeps;
mod web;
