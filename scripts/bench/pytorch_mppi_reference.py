"""The reference for `pixelnav bench mppi`: the same control problem solved by pytorch-mppi on CPU.

Same K, T, dt, noise, temperature, limits, unicycle dynamics (Euler, as the paper's eq. 4, with the
acceleration limits carried in the state) and the same cost: w_sg * pixel distance of the
projected position to the subgoal pixel (projection clamped to the image), the pre-weighted
obstacle grid read at the position, and u^T Q u.

Reads a JSON problem description (argv[1]) and the grid as raw float32 (argv[2]); prints one JSON
object with per-step timings in microseconds.
"""
import json
import sys
import time

import numpy as np
import torch
from pytorch_mppi import MPPI


def main():
    spec = json.load(open(sys.argv[1]))
    grid = np.fromfile(sys.argv[2], dtype=np.float32).reshape(spec["grid"]["ny"], spec["grid"]["nx"])
    torch.set_num_threads(int(spec.get("threads", 1)))
    g = torch.from_numpy(grid)
    cam, lim, w = spec["camera"], spec["limits"], spec["weights"]
    dt = spec["dt"]
    x0g, y0g, inv_cell = spec["grid"]["x0"], spec["grid"]["y0"], 1.0 / spec["grid"]["cell"]
    nx_g, ny_g = spec["grid"]["nx"], spec["grid"]["ny"]
    us, vs = spec["subgoal"]

    def dynamics(state, action):
        x, y, th, vp, wp = state.unbind(-1)
        v = torch.minimum(torch.maximum(action[:, 0], vp - lim["a_max"] * dt), vp + lim["a_max"] * dt)
        v = v.clamp(lim["v_min"], lim["v_max"])
        om = torch.minimum(torch.maximum(action[:, 1], wp - lim["alpha_max"] * dt), wp + lim["alpha_max"] * dt)
        om = om.clamp(-lim["w_max"], lim["w_max"])
        x = x + v * torch.cos(th) * dt
        y = y + v * torch.sin(th) * dt
        th = th + om * dt
        return torch.stack([x, y, th, v, om], dim=-1)

    def running_cost(state, action):
        x, y, _, v, om = state.unbind(-1)
        depth = (x - cam["offset"]).clamp(min=w["min_depth"])
        u = (cam["cx"] - cam["fx"] * y / depth).clamp(0, cam["width"])
        vv = (cam["cy"] + cam["fy"] * cam["h"] / depth).clamp(0, cam["height"])
        q_sg = torch.sqrt((u - us) ** 2 + (vv - vs) ** 2)
        i = ((x - x0g) * inv_cell).clamp(0, nx_g - 1).long()
        j = ((y - y0g) * inv_cell).clamp(0, ny_g - 1).long()
        obst = g[j, i]
        return w["w_sg"] * q_sg + obst + w["q_v"] * v * v + w["q_w"] * om * om

    sigma = torch.diag(torch.tensor([spec["noise_v"] ** 2, spec["noise_w"] ** 2]))
    ctrl = MPPI(
        dynamics,
        running_cost,
        5,
        sigma,
        num_samples=spec["samples"],
        horizon=spec["horizon"],
        device="cpu",
        lambda_=spec["temperature"],
        u_min=torch.tensor([lim["v_min"], -lim["w_max"]]),
        u_max=torch.tensor([lim["v_max"], lim["w_max"]]),
    )
    state = torch.zeros(5)
    times = []
    for k in range(spec["warmup"] + spec["steps"]):
        t = time.perf_counter()
        a = ctrl.command(state)
        dt_us = (time.perf_counter() - t) * 1e6
        if k >= spec["warmup"]:
            times.append(dt_us)
    times = np.array(times)
    print(json.dumps({
        "p50_us": float(np.percentile(times, 50)),
        "p99_us": float(np.percentile(times, 99)),
        "max_us": float(times.max()),
        "count": int(len(times)),
        "last_action": [float(a[0]), float(a[1])],
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }))


if __name__ == "__main__":
    main()
