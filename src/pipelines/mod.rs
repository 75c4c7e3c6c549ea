//! The application's pipelines: what a command runs, from its arguments to its outputs, on the
//! numerics of the library modules (identification, the disturbance fit). The commands
//! ([`crate::commands`]) only call them and print; other library modules (commissioning) use
//! them too, so they never depend on the commands.

pub mod disturbance_fit;
pub mod identify;
pub mod lobes;
