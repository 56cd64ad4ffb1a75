//! The link's event loop: discovery on a tick, propagation on every wake (a local sample, a
//! carrier signal), counts and hops of every carried topic.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use pixelnav_bus::{BusError, EventLoop, Flow, Node, Source, Task, Wake};
use pixelnav_supervisor::config::{LinkSettings, PipelineConfig};
use pixelnav_types::{monotonic_ns, topics};

use crate::delay::Delayed;
use crate::host::HostSender;
use crate::wake::forward_wakes;
use crate::watch::{self, TopicCounts, Watch};
use crate::{LinkArgs, LinkReport, drops, zenoh_config};

type ZenohLink = Link<ipc::Service, Tunnel<Delayed<ZenohCarrier>>>;

struct LinkTask<'w> {
    link: ZenohLink,
    watches: &'w [Watch],
    counts: Vec<TopicCounts>,
    outbound: usize,
    /// One per in topic, in order.
    wakers: Vec<pixelnav_bus::Waker>,
    discovery_period: Duration,
    last_discovery: Option<Instant>,
    failed_propagations: u64,
    arrived: u64,
    pipeline: String,
    settings: &'w LinkSettings,
    /// Whether the carrier's drops are counted (see [`drops`]).
    counted: bool,
    host: HostSender,
}

impl LinkTask<'_> {
    fn cycle(&mut self) -> Result<(), BusError> {
        let due = self
            .last_discovery
            .is_none_or(|t| t.elapsed() >= self.discovery_period);
        if due {
            self.last_discovery = Some(Instant::now());
            self.link
                .discover()
                .map_err(|e| BusError::new("link", format!("discovery failed: {e}")))?;
        }
        if self.link.propagate().is_err() {
            // iceoryx2 names the bridge once per failure; counted here, the next cycle retries.
            self.failed_propagations += 1;
        }
        let now = monotonic_ns();
        for (i, (w, c)) in self.watches.iter().zip(&mut self.counts).enumerate() {
            let before = c.samples;
            w.drain(c, now, i >= self.outbound)?;
            if i >= self.outbound && c.samples > before {
                self.arrived += c.samples - before;
                // The bridged notification may have been delivered before its sample: a reader
                // woken then found nothing and would sleep until the next one. Wake it again.
                // (The link bridges this notification back to the peer too, whose readers of
                // the topic then wake once for nothing: cheap next to the sample.)
                self.wakers[i - self.outbound].wake()?;
            }
        }
        Ok(())
    }
}

impl LinkTask<'_> {
    /// What the link saw so far, per topic.
    fn report(&self) -> Result<LinkReport> {
        let topics = (self.watches.iter().zip(&self.counts).enumerate())
            .map(|(i, (w, c))| w.report(c, i >= self.outbound))
            .collect();
        Ok(LinkReport {
            pipeline: self.pipeline.clone(),
            domain: pixelnav_bus::domain()?.map(str::to_string),
            listen: self.settings.listen.clone(),
            connect: self.settings.connect.clone(),
            inbox_drops: (self.counted && drops::warnings_heard()).then(drops::inbox_drops),
            failed_propagations: self.failed_propagations,
            topics,
        })
    }
}

impl Task for LinkTask<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, _wake: Wake) -> Result<Flow> {
        self.cycle()?;
        if self.host.due() {
            let link = self.report()?;
            self.host.send(link)?;
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.arrived
    }
}

pub fn run(a: LinkArgs) -> Result<()> {
    let vars = pixelnav_supervisor::parse_vars(&a.set)?;
    let (pipeline, link) = PipelineConfig::load_link(&a.config, &vars)?;
    let settings: LinkSettings = link.ok_or_else(|| {
        anyhow!(
            "{}: no [link] section: a link needs out = [...] and/or in = [...] topics and its endpoints",
            a.config.display()
        )
    })?;
    let counted = drops::install();
    let node = Node::open(&pipeline, "link")?;
    drops::hear_warnings();

    // Out first, then in: `LinkTask::outbound` splits them.
    let watches = (settings.out.iter().chain(&settings.inbound))
        .map(|t| watch::open(node.bus(), t))
        .collect::<Result<Vec<_>, _>>()?;
    let stop = Arc::new(AtomicBool::new(false));
    // The host reports go both ways on every link, unasked.
    let host = HostSender::open(node.bus(), stop.clone())?;
    let carried: Vec<String> = (settings.topics().chain([topics::HOST.name]))
        .map(|t| node.bus().pipeline().service_name(t))
        .collect();

    let iox = pixelnav_bus::iceoryx2_config()?;
    let link_node = NodeBuilder::new()
        .name(&NodeName::new("link-bridge").map_err(|e| anyhow!("{e:?}"))?)
        .config(iox)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("cannot create the link's iceoryx2 node: {e:?}"))?;
    let carrier = ZenohCarrier::create(zenoh_config::build(&settings)?).map_err(|e| {
        anyhow!(
            "{}: [link] cannot open zenoh on listen {:?} / connect {:?}: {e}",
            a.config.display(),
            settings.listen,
            settings.connect
        )
    })?;
    let delay = Duration::from_secs_f64(settings.inject_delay_ms / 1e3);
    let carrier = Delayed::new(carrier, delay);
    let mut link: ZenohLink = Link::new(link_node, Tunnel::new(carrier, iox))
        .with_filter(move |name| carried.iter().any(|c| c.as_str() == name.as_str()));
    let failed = Arc::new(Mutex::new(None));
    let wake_fd = forward_wakes(
        link.listener()
            .map_err(|e| anyhow!("cannot listen to the link: {e:?}"))?,
        stop.clone(),
        failed.clone(),
    )?;

    eprintln!(
        "link: pipeline {} (domain {}): out [{}], in [{}]; listen {:?}, connect {:?}",
        pipeline,
        pixelnav_bus::domain()?.unwrap_or("-"),
        settings.out.join(", "),
        settings.inbound.join(", "),
        settings.listen,
        settings.connect
    );
    if !delay.is_zero() {
        eprintln!(
            "link: fault injection: everything from the peer is held {} ms ([link] inject_delay_ms)",
            settings.inject_delay_ms
        );
    }
    let mut task = LinkTask {
        link,
        counts: watches.iter().map(|_| TopicCounts::default()).collect(),
        watches: &watches,
        outbound: settings.out.len(),
        wakers: (settings.inbound.iter())
            .map(|t| node.bus().waker(t))
            .collect::<Result<_, _>>()?,
        discovery_period: Duration::from_millis(settings.discovery_period_ms),
        last_discovery: None,
        failed_propagations: 0,
        arrived: 0,
        pipeline: pipeline.to_string(),
        settings: &settings,
        counted,
        host,
    };
    let sources: Vec<&dyn Source> = watches.iter().map(|w| w.source()).collect();
    // A held frame falls due without a wake-up: with a delay injected the loop looks often.
    let tick = match delay.is_zero() {
        true => Duration::from_millis(settings.discovery_period_ms),
        false => Duration::from_millis(settings.discovery_period_ms.min(5)),
    };
    let event_loop = EventLoop::new().tick(tick).fd(wake_fd);
    let result = node.run(event_loop, &sources, &mut task);
    stop.store(true, Ordering::Relaxed);
    // The loop's own error first: a report that cannot be made must not hide it.
    result?;
    if let Some(why) = failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(anyhow!("link: {why}"));
    }

    let report = task.report()?;
    for line in report.summary_lines() {
        eprintln!("link: {line}");
    }
    if let Some(path) = &a.report_out {
        let json = serde_json::to_vec_pretty(&report)?;
        pixelnav_files::write_atomically(path, &json)?;
    }
    Ok(())
}
