//! The HTTP service against a real server on 127.0.0.1:0, and the router against openapi.yaml.
//!
//! Every response a test receives is checked against the schema openapi.yaml gives for its
//! route, method, status and content type (`support::openapi`), so the spec cannot drift from
//! what the server sends. One file per concern, the harness in `support`:
//! - `contract`: routes and operations against the spec, every endpoint once, the checker;
//! - `diagnose`: bad input to /diagnose and /simulate;
//! - `auth`: the admin token's scheme and the rate limit on wrong tokens;
//! - `chain`: another acquisition chain, filtered (diagnosed) or not (refused);
//! - `admin`: the token, retraining, jobs, the registry, activation, named models, hot swap;
//! - `datasets`: uploads of labelled recordings and a model trained on them;
//! - `gearbox`: a described gearbox through /simulate, a retrain with it, GET /model;
//! - `disk`: the model directory at startup: corrupt bundled files, copied versions, stale temps;
//! - `lifecycle`: startup, readiness, shutdown and drain, admission (503 at the caps);
//! - `plausible`: values no sensor reports, glitch spikes, a seeded sweep of odd records;
//! - `speed`: the shaft speed omitted, given off, or from a tachometer; no mesh line refused;
//! - `connections`: slow clients, the connection cap and its reserve, body timeouts.

mod admin;
mod auth;
mod chain;
mod connections;
mod contract;
mod dashboard;
mod datasets;
mod diagnose;
mod disk;
mod gearbox;
mod healthy_only;
mod lifecycle;
mod plausible;
mod replicas;
mod speed;
mod support;
