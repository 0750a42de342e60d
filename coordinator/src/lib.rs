//! # coordinator: tiles, passes, assembly and output
//!
//! Cuts the image into tiles ([`tiling`]), drives a job through its phases
//! ([`engine`]: pilot and δ passes for the tree samplers, with the budget
//! search in [`budget`]), places results ([`assemble`]) and writes the EXR
//! ([`output`]), previews and heat maps ([`preview`]). [`render`] is the
//! `render` command end to end; [`local`] renders work items in-process.

// the clap definitions' doc comments are the CLI's help text, where
// `<scene>` is meant literally
#![allow(rustdoc::invalid_html_tags)]

pub mod assemble;
pub mod budget;
pub mod cli;
pub mod config;
pub mod cpu_time;
pub mod distributed;
pub mod engine;
pub mod environment_file;
pub mod job_state;
pub mod journal;
pub mod lease;
pub mod local;
pub mod metrics;
pub mod output;
pub mod preview;
pub mod progress;
pub mod render;
pub mod report;
pub mod result_digest;
pub mod scene_package;
pub mod server;
pub mod service;
pub mod status;
pub mod suite;
pub mod sweep;
pub mod tiling;
pub mod tool_args;
