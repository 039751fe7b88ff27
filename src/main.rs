//! The `sg-slam` command-line interface.
fn main() {
    println!("sg-slam: work in progress");
}
