"""Scripted-expert success per scene, regime and speed (issue target: >= 95% in every cell).

    .venv/bin/python benchmarks/expert_success.py [--episodes 100] [--workers 2] \\
        [--out docs/benchmarks/expert_success.json] [--only dyn_conveyor] [--speeds 0]
        [--action_noise_m 0.01 --action_noise_tau_s 0.5]

Cells: every scene x every regime it has x a speed grid over its range (the static scene at 0 with the
constant regime, the nominal range in 5 cm/s steps, the conveyor's sweep to 40 cm/s), default 158 ms
latency. Episode ``i`` of a cell uses
env seed ``SEED_BASE + i``; these seeds are used for this measurement only. Reports the success rate
with its binomial standard error. Resumable: cells already in the JSON are skipped (``--fresh`` to
redo). Runs cells in parallel processes.

``--action_noise_m`` measures the expert under the DART execution noise that
``lerobot-ahead-sim-record --action_noise_m`` records with (same offset stream per seed, same fade
near the grasp: ``lerobot_ahead/scripts/execution_noise.py``): which noise level still leaves enough
successful demonstrations.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot_ahead.scripts.execution_noise import NoiseSettings

os.environ.setdefault("MUJOCO_GL", "egl")

SEED_BASE = 500_000


def speed_grid(env_type: str) -> list[float]:
    from lerobot_ahead.envs.scenes import SCENES

    spec = SCENES[env_type].spec
    lo, hi = spec.nominal_speed_cm_s
    top = spec.max_speed_cm_s if env_type == "dyn_conveyor" else hi
    speeds = [lo + 5.0 * k for k in range(int((top - lo) // 5) + 1)]
    if speeds[-1] < top:
        speeds.append(top)
    return [0.0, *speeds]


def run_cell(
    env_type: str,
    regime: str,
    speed: float,
    episodes: int,
    noise: NoiseSettings | None = None,
) -> dict:
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401
    from lerobot_ahead.scripts.drivers import ExpertDriver
    from lerobot_ahead.scripts.execution_noise import ExecutionNoise, NoiseSettings

    noise = noise or NoiseSettings()
    cfg = EnvConfig.get_choice_class(env_type)(speed_cm_s=speed, regime=regime)
    driver = ExpertDriver(cfg)
    start, successes, steps, late, late_successes = time.perf_counter(), 0, 0, 0, 0
    searched, found, unfound_rollouts, unfound_touches, unfound_gaps = 0, 0, 0, 0, []
    for i in range(episodes):
        observation, _ = driver.reset(SEED_BASE + i)
        # The rolling-ball expert's plan is late when its simulated reach gets the hand to no point of
        # the ball's path before the ball (a steep incline at speed: the ball crosses the board in about
        # a second); the pick experts always have a reachable plan. (The JSON key keeps its old name.)
        is_late = bool(getattr(driver.expert, "plan_slack_s", math.inf) < 0.0)
        # A plan that fails in a physics copy of the episode starts a search: the ball expert's schedules, the pick
        # expert's re-plans (ball_expert.py, pick_expert.py); "found" when one succeeds in its copy.
        expert = driver.expert
        searched += int(getattr(expert, "search_rollouts", 0) > 0 or getattr(expert, "variants_tried", 0) > 0)
        found += int(getattr(expert, "search_found", False) or getattr(expert, "plan_variant", None) is not None)
        if getattr(expert, "variants_tried", 0) > 0 and expert.plan_variant is None:
            unfound_gaps.append(math.inf)  # a pick re-plan measures no distance
        if getattr(expert, "search_rollouts", 0) > 0 and not expert.search_found:
            unfound_rollouts += expert.search_rollouts  # schedules tried where none stopped the ball
            unfound_touches += expert.search_touches  # ... and under which the gripper touched it at all
            unfound_gaps.append(expert.search_min_gap_m)  # ... and the closest the hand came to it
        offsets = ExecutionNoise(noise, driver.env.control_dt, SEED_BASE + i)
        done = False
        while not done:
            action = offsets.perturb(driver.act(observation), driver.execution_noise_scale)
            observation, _, terminated, truncated, info = driver.step(action)
            done, steps = terminated or truncated, steps + 1
        successes += bool(info["is_success"])
        late += int(is_late)
        late_successes += int(is_late and bool(info["is_success"]))
    driver.close()
    rate = successes / episodes
    return {
        "env": env_type,
        "regime": regime,
        "speed_cm_s": speed,
        "episodes": episodes,
        "successes": successes,
        "pc_success": 100 * rate,
        "stderr": 100 * math.sqrt(rate * (1 - rate) / episodes),
        "latency_ms": cfg.latency_ms,
        "action_noise_m": noise.std_m,
        "action_noise_tau_s": noise.tau_s,
        "action_noise_reach_s": noise.reach_s,
        "late_by_reach_model": late,
        "late_successes": late_successes,
        "searched": searched,
        "search_found": found,
        "search_unfound_rollouts": unfound_rollouts,
        "search_unfound_touches": unfound_touches,
        "search_unfound_min_gap_mm": [round(1000 * gap, 1) if math.isfinite(gap) else None for gap in unfound_gaps],
        "steps": steps,
        "wall_s": time.perf_counter() - start,
    }


def cell_text(row: dict) -> str:
    """Success % ± s.e. (n), plus, where the expert's plan was late by its simulated reach in some episodes,
    how many and the success over the others."""
    text = f"{row['pc_success']:.0f} ± {row['stderr']:.1f} (n={row['episodes']})"
    late = row.get("late_by_reach_model", 0)
    if late:
        on_time, wins = row["episodes"] - late, row["successes"] - row["late_successes"]
        rate = wins / on_time if on_time else 0.0
        spread = 100 * math.sqrt(rate * (1 - rate) / on_time) if on_time else 0.0
        text += f"; late {late} ({row['late_successes']} stopped)"
        text += f"; on time {100 * rate:.0f} ± {spread:.1f} (n={on_time})"
    if row.get("searched", 0):
        text += f"; searched {row['searched']} (found {row['search_found']}"
        if row.get("search_unfound_rollouts", 0) and row["searched"] > row["search_found"]:
            touches, tries = row["search_unfound_touches"], row["search_unfound_rollouts"]
            text += f"; a touch in {touches} of the others' {tries} tries"
            gaps = [gap for gap in row.get("search_unfound_min_gap_mm", []) if gap is not None]
            if gaps:
                text += f", the hand {min(gaps):g}-{max(gaps):g} mm from the ball at closest"
        text += ")"
    return text


def render_markdown(json_path: Path, md_path: Path) -> None:
    """A table per scene: speed rows x regime columns, success % ± binomial standard error."""
    rows = json.loads(json_path.read_text())["results"]
    lines = []
    for env in sorted({r["env"] for r in rows}):
        cells = {(r["speed_cm_s"], r["regime"]): r for r in rows if r["env"] == env}
        regimes = [g for g in ("constant", "accelerate", "decelerate") if any(k[1] == g for k in cells)]
        lines += [f"### {env}", "", "| speed [cm/s] | " + " | ".join(regimes) + " |", "|---" * (len(regimes) + 1) + "|"]
        for speed in sorted({k[0] for k in cells}):
            entries = []
            for g in regimes:
                r = cells.get((speed, g))
                entries.append("—" if r is None else cell_text(r))
            lines.append(f"| {speed:g} | " + " | ".join(entries) + " |")
        lines.append("")
    md_path.write_text("\n".join(lines))
    print(f"wrote {md_path}")


def cell_key(row: dict) -> str:
    noise, reach = row.get("action_noise_m", 0.0), row.get("action_noise_reach_s")
    key = f"{row['env']}|{row['regime']}|{row['speed_cm_s']:g}" + (f"|noise{noise:g}" if noise else "")
    return key + (f"|reach{reach:g}s" if noise and reach is not None else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="docs/benchmarks/expert_success.json")
    parser.add_argument("--only", nargs="*", default=None, help="env types to run (default: all)")
    parser.add_argument("--speeds", type=float, nargs="*", default=None, help="speeds to run (default: the grid)")
    parser.add_argument("--action_noise_m", type=float, default=0.0, help="DART execution noise std (m)")
    parser.add_argument("--action_noise_tau_s", type=float, default=0.5)
    parser.add_argument(
        "--action_noise_reach_s", type=float, default=None, help="noise only for the first seconds (default: always)"
    )
    parser.add_argument("--fresh", action="store_true")
    parser.add_argument("--markdown", default=None, help="only render the JSON's table into this markdown file")
    args = parser.parse_args()
    if args.markdown:
        render_markdown(Path(args.out), Path(args.markdown))
        return

    from lerobot_ahead.envs.scenes import SCENES
    from lerobot_ahead.scripts.execution_noise import NoiseSettings

    out = Path(args.out)
    done = {} if args.fresh or not out.exists() else {cell_key(r): r for r in json.loads(out.read_text())["results"]}
    cells = [
        (e, r.value, s)
        for e, scene in SCENES.items()
        if not args.only or e in args.only
        for r in scene.spec.regimes
        for s in speed_grid(e)
        if (s > 0 or r.value == "constant") and (args.speeds is None or s in args.speeds)
    ]

    def key(cell: tuple[str, str, float]) -> str:
        return cell_key(
            {
                "env": cell[0],
                "regime": cell[1],
                "speed_cm_s": cell[2],
                "action_noise_m": args.action_noise_m,
                "action_noise_reach_s": args.action_noise_reach_s,
            }
        )

    noise = NoiseSettings(args.action_noise_m, args.action_noise_tau_s, args.action_noise_reach_s)
    todo = [c for c in cells if key(c) not in done or done[key(c)]["episodes"] != args.episodes]
    print(f"{len(cells)} cells, {len(todo)} to run, {args.episodes} episodes each")
    out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(run_cell, *c, args.episodes, noise) for c in todo]
        for future in as_completed(futures):
            row = future.result()
            done[cell_key(row)] = row
            print(
                f"{row['env']:<17} {row['regime']:<11} {row['speed_cm_s']:>5g} cm/s  "
                f"noise {row['action_noise_m']:g} m  {row['pc_success']:5.1f} ± {row['stderr']:.1f}%  "
                f"({row['wall_s']:.0f} s)",
                flush=True,
            )
            meta = {"command": "python benchmarks/expert_success.py", "seed_base": SEED_BASE}
            out.write_text(json.dumps({"meta": meta, "results": sorted(done.values(), key=cell_key)}, indent=2))
    print(f"\n{'env':<17} {'regime':<11} {'speed':>6}  success")
    for row in sorted(done.values(), key=lambda r: (r["env"], r["regime"], r["speed_cm_s"])):
        flag = "" if row["pc_success"] >= 95 else "  < 95%"
        print(
            f"{row['env']:<17} {row['regime']:<11} {row['speed_cm_s']:>6g}  {row['pc_success']:5.1f} ± "
            f"{row['stderr']:.1f}%{flag}"
        )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
