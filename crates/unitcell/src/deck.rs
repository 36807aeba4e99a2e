//! The `[cell]` section of a permeability deck.
