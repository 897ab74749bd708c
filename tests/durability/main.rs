//! Durability against the real binary and real stores: crash (SIGKILL, SIGTERM) and restart
//! tests with 64 concurrent writers, stores that fail underneath (full, unreachable), and the
//! data directory's lock, corrupt and foreign files, and schema migrations. The PostgreSQL tests
//! run when `GIMBALD_TEST_DATABASE_URL` names a server (`.ci/run` starts one), and say how to
//! run them when it does not.

mod crash;
mod files;
mod harness;
mod storage;

/// Tests that start servers take turns: each drives 64 clients on a 2-core machine, and one
/// stops the shared PostgreSQL server.
pub static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
