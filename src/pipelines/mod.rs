//! The application's pipelines: what a command runs, from its arguments to its outputs, on the
//! numerics of the library modules. The commands ([`crate::commands`]) only call them and print.

pub mod identify;
