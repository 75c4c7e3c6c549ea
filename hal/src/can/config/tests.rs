use super::*;

#[test]
fn defaults_are_valid() {
    CanConfig::default().validate().expect("default config");
    let fd = CanConfig {
        fd: true,
        ..CanConfig::default()
    };
    fd.validate().expect("default FD config");
}

#[test]
fn default_pdo_ids_follow_the_node_ids() {
    let config = CanConfig {
        probe_node_id: 0x11,
        amplifier_node_id: 0x22,
        ..CanConfig::default()
    };
    assert_eq!(config.effective_tpdo_cob_id(), 0x191);
    assert_eq!(config.effective_rpdo_cob_id(), 0x222);
}

#[test]
fn full_scales_cover_the_requirements() {
    assert!((TpdoLayout::CLASSIC.full_scale_m() - 8.388_607e-3).abs() < 1e-12);
    assert!((RpdoLayout::CLASSIC.full_scale_n() - 655.34).abs() < 1e-9);
    assert!(RpdoLayout::FD.full_scale_n() > 2.1e6);
}

#[test]
fn node_id_zero_is_named() {
    let config = CanConfig {
        probe_node_id: 0,
        ..CanConfig::default()
    };
    let errors = config.validate().unwrap_err();
    assert!(errors.names_key("probe_node_id"), "{errors}");
}

#[test]
fn colliding_ids_are_named() {
    let config = CanConfig {
        tpdo_cob_id: Some(0x080),
        ..CanConfig::default()
    };
    let errors = config.validate().unwrap_err();
    assert!(errors.names_key("tpdo_cob_id"), "{errors}");
}

#[test]
fn overlapping_fields_are_named() {
    let config = CanConfig {
        tpdo_classic: TpdoLayout {
            status_offset_byte: 5,
            ..TpdoLayout::CLASSIC
        },
        ..CanConfig::default()
    };
    let errors = config.validate().unwrap_err();
    assert!(
        errors.names_key("tpdo_classic.status_offset_byte"),
        "{errors}"
    );
}

#[test]
fn too_fine_a_force_lsb_is_named() {
    let config = CanConfig {
        rpdo_classic: RpdoLayout {
            force_lsb_n: 0.01,
            ..RpdoLayout::CLASSIC
        },
        ..CanConfig::default()
    };
    let errors = config.validate().unwrap_err();
    assert!(errors.names_key("rpdo_classic.force_lsb_n"), "{errors}");
    assert!(errors.to_string().contains("327.67"), "{errors}");
}

#[test]
fn short_tpdo_timeout_is_named() {
    let config = CanConfig {
        tpdo_timeout_us: 100,
        ..CanConfig::default()
    };
    let errors = config.validate().unwrap_err();
    assert!(errors.names_key("tpdo_timeout_us"), "{errors}");
}

#[test]
fn talking_without_listening_is_for_an_emulated_bus_only() {
    let unguarded = CanConfig {
        listen_before_talk: false,
        ..CanConfig::default()
    };
    let errors = unguarded.validate().unwrap_err();
    assert!(errors.names_key("listen_before_talk"), "{errors}");
    let test_only = CanConfig {
        emulated_bus: true,
        ..unguarded
    };
    assert_eq!(test_only.validate(), Ok(()));
}
