//! Input decks: TOML -> validated scene.
//!
//! Data flows one way: [`deck::load`] reads and merges a deck, [`scene::build`] validates it and
//! builds the solver's plain data. Nothing here runs a solver or writes results.

pub mod deck;
pub mod geometry;
pub mod scene;

pub use deck::{load, parse, DeckError, LoadedDeck};
pub use scene::{build, Scene, SphScene};
