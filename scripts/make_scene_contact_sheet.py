"""Write docs/scenes.png: the first 224x224 frame of every scene (paper Appendix B, Fig. "sim scenes").

    .venv/bin/python scripts/make_scene_contact_sheet.py [--out docs/scenes.png] [--seed 0]

Rows: scenes; columns: a static episode and two moving ones (other seeds show the randomization of
lighting, camera jitter, track pose and spawn). The label under each frame names scene and speed.
"""

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
from PIL import Image, ImageDraw

import lerobot_ahead  # noqa: F401
from lerobot_ahead.envs.scenes import SCENES


def first_frame(env_type: str, seed: int, speed_cm_s: float, regime: str) -> np.ndarray:
    spec = SCENES[env_type].spec
    env = gym.make(f"lerobot_ahead/{spec.gym_task}", speed_cm_s=speed_cm_s, regime=regime, disable_env_checker=True)
    observation, _ = env.reset(seed=seed)
    env.close()
    return observation["pixels"]["front"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/scenes.png")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    columns = [(0.0, "constant"), (None, "constant"), (None, None)]
    tile, label_h = 224, 16
    sheet = Image.new("RGB", (tile * len(columns), (tile + label_h) * len(SCENES)), "white")
    draw = ImageDraw.Draw(sheet)
    for row, (env_type, scene) in enumerate(SCENES.items()):
        for col, (speed, regime) in enumerate(columns):
            regime = regime or scene.spec.regimes[-1].value
            speed = float(np.mean(scene.spec.nominal_speed_cm_s)) if speed is None else speed
            frame = first_frame(env_type, args.seed + col, speed, regime)
            x, y = col * tile, row * (tile + label_h)
            sheet.paste(Image.fromarray(frame), (x, y))
            draw.text((x + 4, y + tile + 2), f"{env_type} {speed:g} cm/s {regime}", fill="black")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
