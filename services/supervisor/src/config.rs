//! config/pipeline.toml: the services of a pipeline and how to keep them running.

use std::collections::BTreeMap;
use std::path::Path;

use pixelnav_config::{ConfigError, FieldError, check};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    OnFailure,
    Always,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Backoff {
    pub initial_s: f64,
    pub factor: f64,
    pub max_s: f64,
    /// A run this long resets the backoff.
    pub reset_after_s: f64,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff {
            initial_s: 0.1,
            factor: 2.0,
            max_s: 5.0,
            reset_after_s: 10.0,
        }
    }
}

/// "At most `restarts` restarts in `window_s` seconds" (Erlang/OTP, systemd StartLimitBurst).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Intensity {
    pub restarts: usize,
    pub window_s: f64,
}

impl Default for Intensity {
    fn default() -> Self {
        Intensity {
            restarts: 5,
            window_s: 30.0,
        }
    }
}

/// What the pipeline does when this service ends for good.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OnExit {
    /// Nothing: the rest keeps running.
    #[default]
    Continue,
    /// A clean exit (0) of this service ends the pipeline cleanly (e.g. an evaluation episode).
    StopPipeline,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceDef {
    pub name: String,
    /// The stage this service serves (what `pixelnav swap <stage>` names); default: its name.
    #[serde(default)]
    pub stage: Option<String>,
    /// Program: a name next to the supervisor's own executable, on PATH, or a path.
    pub command: String,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default = "default_restart")]
    pub restart: RestartPolicy,
    #[serde(default)]
    pub backoff: Backoff,
    #[serde(default)]
    pub intensity: Intensity,
    /// An exit with this code is a permanent failure: no restart (like s6's 125).
    #[serde(default = "default_permanent")]
    pub permanent_failure_exit_code: i32,
    /// Time to the first READY heartbeat.
    #[serde(default = "default_ready")]
    pub ready_timeout_s: f64,
    /// A running service silent for this long is hung: killed and restarted (0 = no check).
    #[serde(default = "default_liveness")]
    pub liveness_timeout_s: f64,
    /// When a critical service fails for good, the pipeline safe-stops.
    #[serde(default = "default_true")]
    pub critical: bool,
    #[serde(default)]
    pub on_exit: OnExit,
    /// CPUs the service runs on (e.g. [1]: a chain of light stages on one CPU wakes each other
    /// sooner); empty: wherever the kernel puts it.
    #[serde(default)]
    pub cpus: Vec<usize>,
}

fn default_restart() -> RestartPolicy {
    RestartPolicy::OnFailure
}
fn default_permanent() -> i32 {
    125
}
fn default_ready() -> f64 {
    30.0
}
fn default_liveness() -> f64 {
    3.0
}
fn default_true() -> bool {
    true
}

impl ServiceDef {
    pub fn stage(&self) -> &str {
        self.stage.as_deref().unwrap_or(&self.name)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSettings {
    /// Grace between SIGTERM and SIGKILL when stopping a service.
    pub stop_timeout_s: f64,
    /// Lines of each service's stderr kept for error reports.
    pub stderr_lines: usize,
    /// If set, the CPU wake-up latency (PM QoS, microseconds) is capped at this while the
    /// pipeline runs: faster wake-ups of blocked services for more idle power (0 = idle CPUs
    /// poll). Needs write access to /dev/cpu_dma_latency. Unset: the host's setting.
    pub cpu_wakeup_latency_us: Option<u32>,
    /// The iceoryx2 instance this pipeline runs in, as if on a host of its own (the supervisor
    /// and every service it starts; tools join it with `PIXELNAV_DOMAIN`). Unset: the
    /// supervisor's own `PIXELNAV_DOMAIN`, else the computer's one instance.
    pub domain: Option<String>,
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        SupervisorSettings {
            stop_timeout_s: 3.0,
            stderr_lines: 20,
            cpu_wakeup_latency_us: None,
            domain: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    /// Namespace of every topic of this pipeline.
    pub pipeline: String,
    /// `{name}` in commands, args and env values is replaced by these values.
    #[serde(default)]
    pub vars: BTreeMap<String, String>,
    #[serde(default)]
    pub supervisor: SupervisorSettings,
    /// The topics that leave and enter this host when the pipeline is split across hosts (read by
    /// `pixelnav service link`; unset: a pipeline on one host).
    #[serde(default)]
    pub link: Option<LinkSettings>,
    /// Services in start order (stopped in reverse).
    #[serde(rename = "service")]
    pub services: Vec<ServiceDef>,
}

/// How this host joins the other hosts of its pipeline: which topics cross, over which zenoh
/// endpoints. Zenoh runs with multicast scouting off: the hosts find each other only through
/// these endpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSettings {
    /// Topics published on this host that services on the peer read.
    #[serde(default)]
    pub out: Vec<String>,
    /// Topics published on the peer that services on this host read.
    #[serde(default, rename = "in")]
    pub inbound: Vec<String>,
    /// Zenoh endpoints this host listens on (e.g. "tcp/0.0.0.0:7447").
    #[serde(default)]
    pub listen: Vec<String>,
    /// Zenoh endpoints of the peer this host connects to (e.g. "tcp/192.168.1.20:7447").
    #[serde(default)]
    pub connect: Vec<String>,
    /// How often the link looks for services that appeared or went on either side.
    #[serde(default = "default_discovery_ms")]
    pub discovery_period_ms: u64,
    /// Fault injection for tests (0 = off): every frame from the peer is held this long before
    /// it enters this host, as on a slow network.
    #[serde(default)]
    pub inject_delay_ms: f64,
}

fn default_discovery_ms() -> u64 {
    100
}

/// The transports a zenoh endpoint may name.
const ENDPOINT_SCHEMES: [&str; 7] = [
    "tcp/",
    "udp/",
    "tls/",
    "quic/",
    "unixsock-stream/",
    "ws/",
    "vsock/",
];

impl LinkSettings {
    /// Every topic the link carries, out first.
    pub fn topics(&self) -> impl Iterator<Item = &str> {
        self.out.iter().chain(&self.inbound).map(String::as_str)
    }

    /// Substitutes the endpoints' variables and checks the section.
    fn resolve(&mut self, vars: &BTreeMap<String, String>) -> Result<(), FieldError> {
        for e in self.listen.iter_mut() {
            *e = substitute(e, vars, "link.listen")?;
        }
        for e in self.connect.iter_mut() {
            *e = substitute(e, vars, "link.connect")?;
        }
        self.check()
    }

    fn check(&self) -> Result<(), FieldError> {
        let mut seen = std::collections::HashSet::new();
        for (field, topics) in [("link.out", &self.out), ("link.in", &self.inbound)] {
            for t in topics {
                check(
                    pixelnav_types::topics::DATA_TOPICS.contains(&t.as_str()),
                    field,
                    format!(
                        "{t:?} is not a topic a link carries (one of {})",
                        pixelnav_types::topics::DATA_TOPICS.join(", ")
                    ),
                )?;
                check(
                    seen.insert(t.clone()),
                    field,
                    format!("{t:?} is named twice (a topic leaves or enters, not both)"),
                )?;
            }
        }
        check(
            !self.out.is_empty() || !self.inbound.is_empty(),
            "link",
            "names no topic: set out = [...] and/or in = [...]",
        )?;
        check(
            !self.listen.is_empty() || !self.connect.is_empty(),
            "link",
            "names no endpoint: set listen = [...] and/or connect = [...] (multicast scouting is off)",
        )?;
        for (field, endpoints) in [
            ("link.listen", &self.listen),
            ("link.connect", &self.connect),
        ] {
            for e in endpoints {
                // A socket path names no port.
                let addressed = e.contains(':') || e.starts_with("unixsock-stream/");
                check(
                    ENDPOINT_SCHEMES.iter().any(|s| e.starts_with(s)) && addressed,
                    field,
                    format!(
                        "{e:?} is not a zenoh endpoint (like \"tcp/192.168.1.20:7447\"; transports: {})",
                        ENDPOINT_SCHEMES.join(" ")
                    ),
                )?;
            }
        }
        check(
            (1..=10_000).contains(&self.discovery_period_ms),
            "link.discovery_period_ms",
            "must be 1 to 10000",
        )?;
        check(
            self.inject_delay_ms.is_finite() && (0.0..=60_000.0).contains(&self.inject_delay_ms),
            "link.inject_delay_ms",
            "must be 0 (off) to 60000",
        )
    }
}

/// The variable that names the pipeline file itself (`{pipeline_file}`).
const PIPELINE_FILE_VAR: &str = "pipeline_file";

/// `s` with every `{name}` replaced by the variable `name`; an unknown or unclosed one is an
/// error of `field`.
fn substitute(s: &str, vars: &BTreeMap<String, String>, field: &str) -> Result<String, FieldError> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find('{') {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find('}')
            .ok_or_else(|| FieldError::new(field, format!("unclosed '{{' in {s:?}")))?;
        let key = &rest[i + 1..i + end];
        let val = vars.get(key).ok_or_else(|| {
            FieldError::new(field, format!("unknown variable {{{key}}} in {s:?}"))
        })?;
        out.push_str(val);
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

impl PipelineConfig {
    /// The pipeline name and the `[link]` section of the file at `path`, its variables
    /// substituted, with nothing else of the file resolved: the link reads its own section, and
    /// variables only the services use (given to the supervisor with `--set`) are not its own.
    pub fn load_link(
        path: &Path,
        overrides: &BTreeMap<String, String>,
    ) -> Result<(String, Option<LinkSettings>), ConfigError> {
        let mut cfg: PipelineConfig = pixelnav_config::load(path)?;
        cfg.vars
            .extend(overrides.iter().map(|(k, v)| (k.clone(), v.clone())));
        if let Some(p) = overrides.get("pipeline") {
            cfg.pipeline = p.clone();
        }
        cfg.vars
            .entry(PIPELINE_FILE_VAR.into())
            .or_insert_with(|| path.display().to_string());
        let bad = |e: FieldError| ConfigError::new(path, e.to_string());
        pixelnav_types::PipelineName::new(&cfg.pipeline)
            .map_err(|e| bad(FieldError::new("pipeline", e.to_string())))?;
        cfg.vars.insert("pipeline".into(), cfg.pipeline.clone());
        if let Some(link) = &mut cfg.link {
            link.resolve(&cfg.vars).map_err(bad)?;
        }
        Ok((cfg.pipeline, cfg.link))
    }

    pub fn load(
        path: &Path,
        overrides: &BTreeMap<String, String>,
    ) -> Result<PipelineConfig, ConfigError> {
        let mut cfg: PipelineConfig = pixelnav_config::load(path)?;
        // The file itself, for services that read a section of it (the link reads [link]); only
        // while substituting, so that the pipeline written out again reads back the same.
        let implied = !cfg.vars.contains_key(PIPELINE_FILE_VAR);
        if implied {
            cfg.vars
                .insert(PIPELINE_FILE_VAR.into(), path.display().to_string());
        }
        cfg.vars
            .extend(overrides.iter().map(|(k, v)| (k.clone(), v.clone())));
        if let Some(p) = overrides.get("pipeline") {
            cfg.pipeline = p.clone();
        }
        cfg.resolve()
            .map_err(|e| ConfigError::new(path, e.to_string()))?;
        if implied && !overrides.contains_key(PIPELINE_FILE_VAR) {
            cfg.vars.remove(PIPELINE_FILE_VAR);
        }
        Ok(cfg)
    }

    /// Substitutes variables and checks names and limits.
    pub fn resolve(&mut self) -> Result<(), FieldError> {
        pixelnav_types::PipelineName::new(&self.pipeline)
            .map_err(|e| FieldError::new("pipeline", e.to_string()))?;
        if let Some(d) = &self.supervisor.domain {
            pixelnav_bus::check_domain(d).map_err(|e| FieldError::new("supervisor.domain", e))?;
        }
        let mut vars = self.vars.clone();
        vars.insert("pipeline".into(), self.pipeline.clone());
        let subst = |s: &str, field: &str| substitute(s, &vars, field);
        if let Some(link) = &mut self.link {
            link.resolve(&vars)?;
        }
        let mut names = std::collections::HashSet::new();
        for (i, s) in self.services.iter_mut().enumerate() {
            let f = format!("service[{i}] ({})", s.name);
            let field = |key: &str| format!("{f}.{key}");
            check(
                !s.name.is_empty() && names.insert(s.name.clone()),
                &field("name"),
                "names must be unique and non-empty",
            )?;
            s.command = subst(&s.command, &field("command"))?;
            for a in s.args.iter_mut() {
                *a = subst(a, &field("args"))?;
            }
            for v in s.env.values_mut() {
                *v = subst(v, &field("env"))?;
            }
            let b = &s.backoff;
            check(
                b.initial_s >= 0.0 && b.factor >= 1.0 && b.max_s >= b.initial_s,
                &field("backoff"),
                "need initial_s >= 0, factor >= 1, max_s >= initial_s",
            )?;
            check(
                s.intensity.restarts > 0 && s.intensity.window_s > 0.0,
                &field("intensity"),
                "restarts and window_s must be positive",
            )?;
            if !s.cpus.is_empty() {
                pixelnav_host_tuning::CpuSet::new(&s.cpus)
                    .map_err(|e| FieldError::new(field("cpus"), e.to_string()))?;
            }
            check(
                s.ready_timeout_s > 0.0 && s.liveness_timeout_s >= 0.0,
                &f,
                "ready_timeout_s must be positive, liveness_timeout_s >= 0",
            )?;
        }
        check(
            !self.services.is_empty(),
            "service",
            "no [[service]] entries",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Why `resolve` refuses this pipeline file.
    fn refused(text: &str) -> String {
        let mut bad: PipelineConfig = pixelnav_config::parse("p.toml", text).unwrap();
        bad.resolve().unwrap_err().to_string()
    }

    #[test]
    fn variables_are_substituted_and_errors_name_the_field() {
        let text = r#"
pipeline = "p1"
vars = { world = "w.toml" }
[[service]]
name = "sim"
command = "pixelnav"
args = ["service", "sim", "--pipeline", "{pipeline}", "--world", "{world}"]
"#;
        let mut c: PipelineConfig = pixelnav_config::parse("p.toml", text).unwrap();
        c.resolve().unwrap();
        assert_eq!(c.services[0].args[3], "p1");
        assert_eq!(c.services[0].args[5], "w.toml");
        assert_eq!(c.services[0].restart, RestartPolicy::OnFailure);
        let e = refused(&text.replace("{world}", "{nope}"));
        assert!(
            e.contains("service[0] (sim).args") && e.contains("{nope}"),
            "{e}"
        );
    }

    #[test]
    fn a_link_section_is_substituted_and_checked_by_field() {
        let text = r#"
pipeline = "p1"
vars = { peer = "tcp/10.0.0.2:7447" }
[link]
out = ["frame"]
in = ["mask"]
connect = ["{peer}"]
[[service]]
name = "link"
command = "pixelnav"
"#;
        let mut c: PipelineConfig = pixelnav_config::parse("p.toml", text).unwrap();
        c.resolve().unwrap();
        let link = c.link.as_ref().unwrap();
        assert_eq!(link.connect, ["tcp/10.0.0.2:7447"]);
        assert_eq!(link.topics().collect::<Vec<_>>(), ["frame", "mask"]);
        assert_eq!(link.discovery_period_ms, 100);
        for (bad, field, why) in [
            (
                r#"in = ["masks"]"#,
                "link.in",
                "\"masks\" is not a topic a link carries",
            ),
            (r#"in = ["frame"]"#, "link.in", "named twice"),
            (
                r#"in = ["heartbeat"]"#,
                "link.in",
                "not a topic a link carries",
            ),
        ] {
            let e = refused(&text.replace(r#"in = ["mask"]"#, bad));
            assert!(e.contains(field) && e.contains(why), "{bad}: {e}");
        }
        let e = refused(&text.replace(r#"connect = ["{peer}"]"#, ""));
        assert!(e.contains("link") && e.contains("names no endpoint"), "{e}");
        let e = refused(&text.replace("tcp/10.0.0.2:7447", "10.0.0.2:7447"));
        assert!(
            e.contains("link.connect") && e.contains("not a zenoh endpoint"),
            "{e}"
        );
        let mut unix: PipelineConfig = pixelnav_config::parse(
            "p.toml",
            &text.replace("tcp/10.0.0.2:7447", "unixsock-stream//tmp/peer.sock"),
        )
        .unwrap();
        unix.resolve().unwrap();
        let e = refused(&text.replace("[link]", "[link]\ndiscovery_period_ms = 0"));
        assert!(e.contains("link.discovery_period_ms"), "{e}");
        assert_eq!(link.inject_delay_ms, 0.0);
        let e = refused(&text.replace("[link]", "[link]\ninject_delay_ms = -5.0"));
        assert!(e.contains("link.inject_delay_ms"), "{e}");
    }

    #[test]
    fn a_service_pinned_to_a_cpu_that_is_not_online_is_refused_by_field() {
        let text = r#"
pipeline = "p1"
[[service]]
name = "relay"
command = "sleep"
cpus = [CPUS]
"#;
        let mut ok: PipelineConfig =
            pixelnav_config::parse("p.toml", &text.replace("CPUS", "0")).unwrap();
        ok.resolve().unwrap();
        assert_eq!(ok.services[0].cpus, vec![0]);
        let e = refused(&text.replace("CPUS", "4096"));
        assert!(
            e.contains("service[0] (relay).cpus") && e.contains("CPU 4096 is not online"),
            "{e}"
        );
    }
}
