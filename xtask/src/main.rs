//! Repository automation (`cargo xtask reproduce`).

fn main() {}
