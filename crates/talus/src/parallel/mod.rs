//! Parallel plumbing: what lets threads share the engine's arrays and split its stages while
//! every sum keeps one order ([`cells`], [`pieces`], [`buffers`], [`team`]), and the huge-page
//! allocator for large systems ([`pages`]).

pub(crate) mod buffers;
pub(crate) mod cells;
pub mod pages;
pub(crate) mod pieces;
pub(crate) mod team;

pub(crate) use buffers::Buffers;
pub(crate) use cells::Shared;
pub(crate) use pieces::{on_pieces, Chunks};
pub(crate) use team::{Runs, Team};
