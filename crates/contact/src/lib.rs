//! Penalty particle-to-surface contact (placeholder).
