//! The zenoh session of a link: peer mode, explicit endpoints only, and publishers that block
//! rather than drop when the transport is congested (zenoh's default for data is to drop, which
//! would lose frames silently).

use pixelnav_supervisor::config::LinkSettings;

fn insert(cfg: &mut zenoh::Config, key: &str, json5: &str) -> anyhow::Result<()> {
    cfg.insert_json5(key, json5)
        .map_err(|e| anyhow::anyhow!("zenoh config {key} = {json5}: {e}"))
}

pub fn build(settings: &LinkSettings) -> anyhow::Result<zenoh::Config> {
    let mut cfg = zenoh::Config::default();
    insert(&mut cfg, "mode", r#""peer""#)?;
    insert(&mut cfg, "scouting/multicast/enabled", "false")?;
    insert(
        &mut cfg,
        "listen/endpoints",
        &serde_json::to_string(&settings.listen)?,
    )?;
    insert(
        &mut cfg,
        "connect/endpoints",
        &serde_json::to_string(&settings.connect)?,
    )?;
    // A peer that went (a restarted link, a rebooted host) is found again within a second.
    insert(
        &mut cfg,
        "connect/retry",
        "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }",
    )?;
    // The carrier's keys all begin with iox2/.
    insert(
        &mut cfg,
        "qos/publication",
        r#"[{ key_exprs: ["iox2/**"], config: { congestion_control: "block" } }]"#,
    )?;
    Ok(cfg)
}
