//! Prints the memory layout of the telemetry sample as JSON: every field's offset, size and Rust
//! type, the structures' sizes and alignments, the iceoryx2 type name. For subscribers in other
//! languages (`examples/subscribers/python/check_layout.py --layout FILE` compares its ctypes
//! mirror against it).
//!
//! ```sh
//! cargo run -p lathe-telemetry --example sample_layout > layout.json
//! ```

fn main() {
    let layout = lathe_telemetry::layout::sample_layout();
    match serde_json::to_string_pretty(&layout) {
        Ok(text) => println!("{text}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
