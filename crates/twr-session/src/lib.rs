//! Sessions of twr: a TWR run or an offline iteration kept in a folder, resumable,
//! and everything about files that the engine (`twr-engine`) does not know.
//!
//! Modules, each using only those above it in this list (no module imports one that
//! imports it back):
//! - [`error`]: [`SessionError`] (keeping each source) and [`Refusal`];
//! - [`layout`]: every file name and path of a session folder;
//! - [`store`]: reading and writing files (atomic writes, synced files, durable
//!   renames);
//! - [`config`]: the configuration (schema, space resolution, validation, loading, the
//!   record of a configuration and its changes);
//! - [`schema`]: the one Rust type of every file a session writes;
//! - [`integrity`]: SHA-256 checksums, indexes and seals;
//! - [`lock`]: one writer per session folder; [`folder`]: new folders, built beside
//!   their destination and renamed into place;
//! - [`run`]: `twr run` and its resume; [`offline`]: `twr session init | next | status
//!   | undo`.
//!
//! File-system assumptions are stated in [`twr_formats::atomic`] and the user guide's
//! chapter on the session folder format.

pub mod config;
pub mod error;
pub mod folder;
pub mod integrity;
pub mod layout;
pub mod lock;
pub mod offline;
pub mod run;
pub mod schema;
pub mod store;

pub use config::RunConfig;
pub use error::{Refusal, SessionError};
pub use lock::SessionLock;
pub use run::SessionOptions;
pub use schema::{RunInfo, Summary};
