//! One integration-test binary with a module per concern.

mod common;

mod bank;
mod models;
mod realtime;
mod scenarios;
mod cli;
