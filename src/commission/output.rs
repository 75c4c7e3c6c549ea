//! What commissioning writes: `plant.toml` (a configuration fragment to `include`, every
//! value with its source, date and uncertainty), `report.json`, and the figures.
