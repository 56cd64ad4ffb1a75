//! `pixelnav bench graph`: building a graph of 100k nodes (grid index against brute force on a
//! subset, in the same run) and localizing one descriptor against 100k nodes (i8 index against a
//! plain f32 scan).

use std::time::Instant;

use anyhow::Result;
use pixelnav_graph::build::{build_edges, mean_step, node_directions, wrap};
use pixelnav_latency::{LatencyRecorder, LatencySummary};
use pixelnav_localizer::NodeIndex;
use serde_json::json;

#[derive(clap::Args)]
pub struct GraphBenchArgs {
    #[arg(long)]
    json: bool,
    #[arg(long, default_value_t = 100_000)]
    nodes: usize,
    /// Global descriptor length (the shipped configuration pools 128 channels over 2x2 regions).
    #[arg(long, default_value_t = 512)]
    dim: usize,
    #[arg(long, default_value_t = 200)]
    queries: usize,
}

fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed | 1;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A long taught route: a random walk with smooth turns, about 0.25 m between images.
fn trajectory(n: usize) -> Vec<[f64; 2]> {
    let mut r = rng(3);
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    (0..n)
        .map(|_| {
            th += 0.3 * (r() - 0.5);
            x += 0.25 * th.cos();
            y += 0.25 * th.sin();
            [x, y]
        })
        .collect()
}

pub fn run(a: GraphBenchArgs) -> Result<()> {
    let (rho, phi_max) = (3.0, 45f64.to_radians());
    let z = trajectory(a.nodes);
    let t = Instant::now();
    let mu = mean_step(&z).unwrap_or(1.0);
    let zn: Vec<[f64; 2]> = z.iter().map(|p| [p[0] / mu, p[1] / mu]).collect();
    let phi = node_directions(&zn);
    let edges = build_edges(&zn, &phi, rho, phi_max);
    let build_s = t.elapsed().as_secs_f64();

    // Reference: every pair, on a subset small enough to finish.
    let sub = a.nodes.min(10_000);
    let t = Instant::now();
    let mut brute = 0usize;
    for i in 0..sub {
        for j in i + 1..sub {
            let d2 = (zn[i][0] - zn[j][0]).powi(2) + (zn[i][1] - zn[j][1]).powi(2);
            if d2 < rho * rho && wrap(phi[i] - phi[j]).abs() < phi_max {
                brute += 1;
            }
        }
    }
    let brute_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let grid_sub = build_edges(&zn[..sub], &phi[..sub], rho, phi_max).len();
    let grid_sub_s = t.elapsed().as_secs_f64();
    assert_eq!(grid_sub, brute, "grid and brute force agree");

    // Localization: score one descriptor against every node.
    let mut r = rng(9);
    let mut globals = vec![0f32; a.nodes * a.dim];
    for g in globals.chunks_mut(a.dim) {
        g.iter_mut().for_each(|v| *v = r() as f32);
        pixelnav_geometry::normalize_l2(g);
    }
    let index = NodeIndex::new(&globals, a.dim);
    let (mut fast, mut plain) = (LatencyRecorder::new(), LatencyRecorder::new());
    for q in 0..a.queries {
        let query = &globals[(q * 7919 % a.nodes) * a.dim..][..a.dim];
        let t = Instant::now();
        let s = index.scores(query);
        let best = s.iter().copied().fold(f32::MIN, f32::max);
        std::hint::black_box(best);
        fast.record_ns(t.elapsed().as_nanos() as u64);
        if q < 20 {
            let t = Instant::now();
            let best = globals
                .chunks_exact(a.dim)
                .map(|g| g.iter().zip(query).map(|(x, y)| x * y).sum::<f32>())
                .fold(f32::MIN, f32::max);
            std::hint::black_box(best);
            plain.record_ns(t.elapsed().as_nanos() as u64);
        }
    }
    let (fs, ps) = (fast.summary(), plain.summary());
    let report = json!({
        "nodes": a.nodes, "edges": edges.len(), "build_s": build_s,
        "subset": sub, "grid_subset_s": grid_sub_s, "brute_force_subset_s": brute_s,
        "build_speedup_on_subset": brute_s / grid_sub_s.max(1e-9),
        "descriptor_dim": a.dim, "localize": fs, "plain_f32_scan": ps,
        "localize_speedup_p50": ps.p50_us / fs.p50_us.max(1e-3),
    });
    if a.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "graph build: {} nodes, {} edges in {:.3} s (grid index)",
        a.nodes,
        edges.len(),
        build_s
    );
    println!(
        "  on {sub} nodes: grid {:.4} s, every pair {:.3} s: {:.0}x",
        grid_sub_s,
        brute_s,
        brute_s / grid_sub_s.max(1e-9)
    );
    println!(
        "localize one {}-d descriptor against {} nodes:",
        a.dim, a.nodes
    );
    println!("{:<22} {}", "", LatencySummary::header());
    println!("{:<22} {}", "i8 index", fs.row());
    println!("{:<22} {}", "plain f32 scan", ps.row());
    println!("  {:.1}x faster at p50", ps.p50_us / fs.p50_us.max(1e-3));
    Ok(())
}
