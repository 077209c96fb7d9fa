//! Contacts, phases, sequences and generators.
use stride::robotics::contact::*;

#[test]
fn placeholder_compiles() {
    let s = WalkParams::default().build().unwrap();
    assert!(s.phases.len() > 2);
}
