//! The PSoC link on a pseudo-terminal (filled in below).
