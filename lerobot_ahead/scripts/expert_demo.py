"""`lerobot-ahead-expert-demo`: run the privileged scripted expert in a scene, print its success,
write a video. The README's main job on a fresh clone (paper Appendix B scenes and criteria).

    lerobot-ahead-expert-demo --env.type=dyn_conveyor --episodes=5 --output_dir=outputs/expert_demo

Episode ``i`` uses env seed ``seed + i``. Writes ``<output_dir>/eval_info.json`` (per-episode
success, speed, length; overall success with its standard error) and one mp4 per episode (up to
``max_videos``), like `lerobot-eval` does for a policy.
"""

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig
from lerobot.utils.import_utils import register_third_party_plugins
from lerobot.utils.io_utils import write_video
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_ahead.envs.configs import CAMERA_KEY, DynamicSceneEnvConfig
from lerobot_ahead.scripts.drivers import ExpertDriver


@dataclass
class ExpertDemoConfig:
    """Attributes:
    env: the scene (``--env.type=dyn_conveyor`` and its fields).
    episodes: number of episodes.
    seed: env seed of the first episode.
    output_dir: where eval_info.json and the videos go.
    max_videos: videos to write (the first episodes).
    """

    env: EnvConfig
    episodes: int = 5
    seed: int = 100_000
    output_dir: str = "outputs/expert_demo"
    max_videos: int = 2

    def __post_init__(self) -> None:
        if not isinstance(self.env, DynamicSceneEnvConfig):
            raise ValueError(f"--env.type={self.env.type} is not a dynamic scene of this package")
        if self.episodes <= 0:
            raise ValueError(f"--episodes={self.episodes} must be positive")


def run_demo(cfg: ExpertDemoConfig) -> dict:
    out = Path(cfg.output_dir)
    (out / "videos").mkdir(parents=True, exist_ok=True)
    driver = ExpertDriver(cfg.env)
    episodes = []
    for i in tqdm(range(cfg.episodes), desc=f"expert in {cfg.env.type}", unit="episode"):
        observation, info = driver.reset(cfg.seed + i)
        speed = info["speed_cm_s"]
        frames, done, steps = [observation["pixels"][CAMERA_KEY]], False, 0
        while not done:
            observation, _, terminated, truncated, info = driver.step(driver.act(observation))
            frames.append(observation["pixels"][CAMERA_KEY])
            done, steps = terminated or truncated, steps + 1
        video = None
        if i < cfg.max_videos:
            video = str(out / "videos" / f"episode_{i}.mp4")
            write_video(video, frames, fps=cfg.env.fps)
        episodes.append(
            {
                "seed": cfg.seed + i,
                "speed_cm_s": speed,
                "success": bool(info["is_success"]),
                "steps": steps,
                "video": video,
            }
        )
    driver.close()
    n, k = len(episodes), sum(e["success"] for e in episodes)
    rate = k / n
    result = {
        "env": cfg.env.type,
        "regime": cfg.env.regime,
        "latency_ms": cfg.env.latency_ms,
        "n_episodes": n,
        "pc_success": 100 * rate,
        "pc_success_stderr": 100 * math.sqrt(rate * (1 - rate) / n),
        "episodes": episodes,
    }
    (out / "eval_info.json").write_text(json.dumps(result, indent=2))
    print(
        f"{cfg.env.type}: expert success {k}/{n} = {result['pc_success']:.1f}% "
        f"(± {result['pc_success_stderr']:.1f}); videos and eval_info.json in {out}"
    )
    return result


@parser.wrap()
def demo_main(cfg: ExpertDemoConfig) -> dict:
    return run_demo(cfg)


def main() -> None:
    init_logging()
    register_third_party_plugins()
    logging.getLogger("lerobot").setLevel(logging.WARNING)
    demo_main()


if __name__ == "__main__":
    main()
