//! Validation of the interface name, the bit rates, the node ids and the COB-IDs.

use super::{
    CanConfig, ConfigError, MAX_DATA_BITRATE_BIT_PER_S, MAX_INTERFACE_NAME_LEN, MAX_NODE_ID,
    MAX_NOMINAL_BITRATE_BIT_PER_S, MAX_SYNC_COUNTER_OVERFLOW, push,
};
use crate::can::MAX_STANDARD_ID;

impl CanConfig {
    pub(super) fn check_interface(&self, errors: &mut Vec<ConfigError>) {
        let name = &self.interface;
        let bad_char = name.chars().any(|c| c == '/' || c.is_whitespace());
        if name.is_empty() || name.len() > MAX_INTERFACE_NAME_LEN || bad_char {
            push(
                errors,
                "interface",
                format!(
                    "{name:?} is not a network interface name (1..=15 characters, no '/' or spaces)"
                ),
            );
        }
    }

    pub(super) fn check_bitrates(&self, errors: &mut Vec<ConfigError>) {
        let nominal = self.bitrate_bit_per_s;
        if nominal == 0 || nominal > MAX_NOMINAL_BITRATE_BIT_PER_S {
            push(
                errors,
                "bitrate_bit_per_s",
                format!("{nominal} is outside 1..=1000000 (ISO 11898 nominal bit rate)"),
            );
        }
        let data = self.data_bitrate_bit_per_s;
        if self.fd && (data < nominal || data > MAX_DATA_BITRATE_BIT_PER_S) {
            push(
                errors,
                "data_bitrate_bit_per_s",
                format!(
                    "{data} must lie between bitrate_bit_per_s ({nominal}) and {MAX_DATA_BITRATE_BIT_PER_S}"
                ),
            );
        }
        let load = self.max_bus_load_fraction;
        if !(load > 0.0 && load <= 1.0) {
            push(
                errors,
                "max_bus_load_fraction",
                format!("{load} is outside (0, 1] (0.5 means 50 %)"),
            );
        }
    }

    pub(super) fn check_nodes_and_ids(&self, errors: &mut Vec<ConfigError>) {
        check_node_id(errors, "probe_node_id", self.probe_node_id);
        check_node_id(errors, "amplifier_node_id", self.amplifier_node_id);
        if self.probe_node_id == self.amplifier_node_id {
            push(
                errors,
                "amplifier_node_id",
                format!(
                    "{:#04x} is also probe_node_id: the two nodes need distinct ids",
                    self.amplifier_node_id
                ),
            );
        }
        let overflow = self.sync_counter_overflow;
        if overflow == 1 || overflow > MAX_SYNC_COUNTER_OVERFLOW {
            push(
                errors,
                "sync_counter_overflow",
                format!("{overflow} is neither 0 (no counter) nor 2..=240 (CiA 301 0x1019)"),
            );
        }
        self.check_cob_ids(errors);
    }

    /// Every COB-ID in force, with the key that sets it.
    pub fn cob_ids(&self) -> [(&'static str, u32); 8] {
        let probe = u32::from(self.probe_node_id);
        let amplifier = u32::from(self.amplifier_node_id);
        let emcy = u32::from(self.emcy_cob_id_base);
        let heartbeat = u32::from(self.heartbeat_cob_id_base);
        [
            ("nmt_cob_id", u32::from(self.nmt_cob_id)),
            ("sync_cob_id", u32::from(self.sync_cob_id)),
            ("tpdo_cob_id", self.effective_tpdo_cob_id()),
            ("rpdo_cob_id", self.effective_rpdo_cob_id()),
            ("emcy_cob_id_base (+ probe_node_id)", emcy + probe),
            ("emcy_cob_id_base (+ amplifier_node_id)", emcy + amplifier),
            ("heartbeat_cob_id_base (+ probe_node_id)", heartbeat + probe),
            (
                "heartbeat_cob_id_base (+ amplifier_node_id)",
                heartbeat + amplifier,
            ),
        ]
    }

    pub(super) fn check_cob_ids(&self, errors: &mut Vec<ConfigError>) {
        let ids = self.cob_ids();
        for (i, &(key, id)) in ids.iter().enumerate() {
            if id > MAX_STANDARD_ID {
                push(
                    errors,
                    key,
                    format!("COB-ID {id:#x} does not fit in 11 bits (max 0x7ff)"),
                );
            }
            if let Some(&(other, _)) = ids[..i].iter().find(|&&(_, o)| o == id) {
                push(
                    errors,
                    key,
                    format!(
                        "COB-ID {id:#05x} is also used by {other}: every frame needs its own id"
                    ),
                );
            }
        }
    }
}

fn check_node_id(errors: &mut Vec<ConfigError>, key: &'static str, id: u8) {
    if id == 0 || id > MAX_NODE_ID {
        push(
            errors,
            key,
            format!("{id:#04x} is not a CANopen node id (1..=127)"),
        );
    }
}
