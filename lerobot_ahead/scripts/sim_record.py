"""`lerobot-ahead-sim-record`: record episodes of a dynamic scene into a LeRobotDataset v3.

Paper: Appendix B (the simulated scenes) and Appendix A "Training Protocol" (the in-domain sim data
the world model is fine-tuned on; the static expert demonstrations the frozen VLA is trained on).

    lerobot-ahead-sim-record --env.type=dyn_conveyor --env.speed_cm_s=0 --episodes=200 \\
        --dataset.repo_id=local/dyn_conveyor_static_expert --dataset.root=data/dyn_conveyor_static_expert

The driver is the privileged scripted expert (default) or any LeRobot policy (``--policy.path=...``).
Episode ``i`` of the recording uses env seed ``seed + i`` (attempts, counting discarded ones), so a
recording is reproducible. ``--resume=true`` continues an interrupted recording from the state
file it keeps in the dataset's ``meta/`` folder. The dataset is finalized every ``--checkpoint_every``
episodes (and on Ctrl-C, SIGTERM or SIGHUP), so a recording killed outright resumes from its last
checkpoint (:mod:`lerobot_ahead.scripts.recording_checkpoint`).

Features written: ``observation.images.front`` (video; PNG frames with ``--dataset.video=false``),
``observation.state`` (12), ``action`` (5), ``next.success``/``next.done``, and privileged ground truth under
``privileged.*`` (object position and velocity, the episode's speed, and with ``--env.ground_truth_flow=true``
the true optical flow pooled per 16x16 patch, flat (392,) = (14*14, 2) in px per frame from the previous
frame, x right, y down). LeRobot's training batches keep only ``observation.*``/``action`` keys, so privileged
features never reach a policy.
"""

import json
import logging
import shutil
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from lerobot.utils.import_utils import register_third_party_plugins
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_ahead.envs.configs import CAMERA_KEY, DynamicSceneEnvConfig
from lerobot_ahead.scripts.drivers import EpisodeDriver, make_driver
from lerobot_ahead.scripts.execution_noise import ExecutionNoise, NoiseSettings
from lerobot_ahead.scripts.recording_checkpoint import roll_back, take_checkpoint

STATE_FILE = "meta/lerobot_ahead_recording.json"
CARD_TEMPLATE = Path(__file__).resolve().parents[2] / "datasets_cards" / "sim_expert.md"
STATE_NAMES = ["tcp_x", "tcp_y", "tcp_z", "tcp_yaw", "gripper_width"] + [f"joint_{i}" for i in range(1, 8)]
ACTION_NAMES = ["target_x", "target_y", "target_z", "target_yaw", "gripper"]


@dataclass
class SimDatasetConfig:
    """Where and how to write: ``repo_id`` (required), local ``root``, video or image frames."""

    repo_id: str = ""
    root: str | None = None
    video: bool = True
    push_to_hub: bool = False


@dataclass
class SimRecordConfig:
    """Attributes:
    env: the scene (``--env.type=dyn_conveyor`` and its fields).
    dataset: output dataset.
    policy: a LeRobot policy to drive instead of the expert (``--policy.path=...``).
    episodes: number of episodes the dataset should hold when the run ends.
    seed: env seed of the first attempt; attempt ``k`` uses ``seed + k``.
    keep_failed: keep episodes that did not succeed (default: only successes, as demonstrations).
    max_attempts: stop after this many attempts even if fewer episodes were kept (0: 3x episodes).
    resume: continue an existing recording.
    action_noise_m: DART (Laskey et al. 2017, "Noise injection for robust imitation learning"): the std
        (m) of a slowly varying offset added to the x, y, z target the env *executes*, while the
        dataset keeps the driver's clean action as the label. The expert reads the true state every
        step, so the demonstrations then show how it recovers from a hand that is off its path, which
        a policy trained on clean demonstrations never sees (measured for minivla: docs/minivla.md).
        The offset fades out as the hand reaches grasp height and is off while closing and lifting,
        so the grasp itself is executed cleanly. 0: no noise.
    action_noise_tau_s: correlation time of that offset (an Ornstein-Uhlenbeck process, reseeded per
        episode from the episode's seed).
    action_noise_reach_s: the offset acts only for the episode's first this many seconds (then fades to 0
        over 0.5 s): the hand wanders off the object during the reach and the expert re-centres before it
        descends. None: the whole episode.
    label_with_expert: DAgger (Ross et al. 2011): the ``--policy.path`` checkpoint drives and the scene's
        privileged expert labels every step (the recorded ``action`` is the expert's, the executed one the
        policy's), so the data covers the states the policy itself reaches. Every episode is kept (the
        labels are the expert's whatever the policy does), as with ``--keep_failed=true``.
    expert_execute_prob: with ``label_with_expert``, the share of steps on which the env executes the
        expert's action instead of the policy's (DAgger's beta; 0: the policy alone drives).
    expert_hold_after_s: ``[low, high]``: the expert drives until a time drawn uniformly from that range per
        episode, then the arm holds its last command for the rest of the episode (futures of the moving object
        with the hand held, for AHEAD's world model: ``HoldingExpertDriver``). None: the expert throughout.
    checkpoint_every: kept episodes between durable checkpoints (the dataset finalized and reopened):
        a recording killed outright loses at most these many episodes, recorded again on resume.
    """

    env: EnvConfig
    dataset: SimDatasetConfig = field(default_factory=SimDatasetConfig)
    policy: PreTrainedConfig | None = None
    episodes: int = 50
    seed: int = 0
    keep_failed: bool = False
    max_attempts: int = 0
    resume: bool = False
    action_noise_m: float = 0.0
    action_noise_tau_s: float = 0.5
    action_noise_reach_s: float | None = None
    label_with_expert: bool = False
    expert_execute_prob: float = 0.0
    expert_hold_after_s: list[float] | None = None
    checkpoint_every: int = 10

    def __post_init__(self) -> None:
        if not isinstance(self.env, DynamicSceneEnvConfig):
            raise ValueError(
                f"--env.type={self.env.type} is not one of this package's dynamic scenes; use one of "
                "dyn_conveyor, dyn_beam, dyn_pole_push, dyn_rolling_ball"
            )
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            self.policy.pretrained_path = Path(policy_path)
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required, e.g. --dataset.repo_id=local/dyn_conveyor_expert")
        if self.episodes <= 0:
            raise ValueError(f"--episodes={self.episodes} must be a positive number of episodes")
        if self.action_noise_m < 0 or self.action_noise_tau_s <= 0:
            raise ValueError(
                f"--action_noise_m={self.action_noise_m} must be >= 0 and --action_noise_tau_s="
                f"{self.action_noise_tau_s} > 0"
            )
        if self.label_with_expert and self.policy is None:
            raise ValueError(
                "--label_with_expert=true labels a policy's own episodes with the expert: give the policy "
                "with --policy.path=<checkpoint>"
            )
        if not 0.0 <= self.expert_execute_prob <= 1.0:
            raise ValueError(f"--expert_execute_prob={self.expert_execute_prob} must be in [0, 1]")
        if self.label_with_expert:
            self.keep_failed = True
        if self.expert_hold_after_s is not None:
            hold = list(self.expert_hold_after_s)
            if len(hold) != 2 or not 0.0 <= hold[0] <= hold[1]:
                raise ValueError(
                    f"--expert_hold_after_s={hold} must be [low, high] seconds with 0 <= low <= high, e.g. "
                    "'[0.3, 2.0]' (omit it: the expert drives the whole episode)"
                )
            if self.policy is not None:
                raise ValueError("--expert_hold_after_s holds the expert's arm: it cannot be used with --policy.path")
        if self.action_noise_reach_s is not None and self.action_noise_reach_s < 0:
            raise ValueError(
                f"--action_noise_reach_s={self.action_noise_reach_s} must be >= 0 (omit it: whole episode)"
            )

    @property
    def noise(self) -> NoiseSettings:
        """The --action_noise_* flags as one value (validated above with the flags' names)."""
        return NoiseSettings(self.action_noise_m, self.action_noise_tau_s, self.action_noise_reach_s)
        if self.checkpoint_every <= 0:
            raise ValueError(f"--checkpoint_every={self.checkpoint_every} must be a positive number of episodes")
        if self.max_attempts < 0:
            raise ValueError(f"--max_attempts={self.max_attempts} must be >= 0 (0 means 3x --episodes)")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def dataset_features(cfg: DynamicSceneEnvConfig, video: bool = True) -> dict:
    """The recording's features; the camera is a video stream, or with ``video=False`` PNG frames in the parquet
    (the exact pixels the driver saw; on this machine no faster to train from, docs/minivla.md)."""
    size = cfg.image_size
    features = {
        f"{OBS_IMAGES}.{CAMERA_KEY}": {
            "dtype": "video" if video else "image",
            "shape": (size, size, 3),
            "names": ["height", "width", "channels"],
        },
        OBS_STATE: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        ACTION: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "privileged.object_position": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        "privileged.object_velocity": {"dtype": "float32", "shape": (3,), "names": ["vx", "vy", "vz"]},
        "privileged.speed_cm_s": {"dtype": "float32", "shape": (1,), "names": None},
    }
    if cfg.ground_truth_flow:
        n = (size // 16) ** 2 * 2
        features["privileged.patch_flow"] = {"dtype": "float32", "shape": (n,), "names": None}
    return features


class RecordingState:
    """Progress of a recording at its last checkpoint, saved next to the dataset's metadata.

    ``checkpoint`` lists the dataset's files and metadata at that moment
    (:func:`~lerobot_ahead.scripts.recording_checkpoint.take_checkpoint`); ``None`` in state files
    written before checkpoints existed.
    """

    def __init__(self, root: Path, cfg: SimRecordConfig) -> None:
        self.path = root / STATE_FILE
        self.env = {k: v for k, v in asdict(cfg.env).items() if k not in ("features", "features_map")}
        self.env["type"] = cfg.env.type
        self._env_defaults = {f.name: f.default for f in fields(cfg.env) if f.default is not MISSING}
        self.action_noise = cfg.noise.as_record()
        self.labelling = None  # the driver's own actions; DAgger: the expert's labels
        if cfg.label_with_expert:
            self.labelling = {"label_with_expert": True, "expert_execute_prob": cfg.expert_execute_prob}
        if cfg.expert_hold_after_s is not None:
            self.labelling = {"expert_hold_after_s": [float(v) for v in cfg.expert_hold_after_s]}
        self.next_attempt = 0
        self.kept = 0
        self.checkpoint: dict | None = None

    def load(self) -> None:
        if not self.path.exists():
            raise FileNotFoundError(
                f"{self.path} not found: this dataset was not recorded by lerobot-ahead-sim-record, or no "
                "episode finished yet. Start a new recording without --resume."
            )
        saved = json.loads(self.path.read_text())
        # A field added to the env config after the recording started is read as its default there.
        added_later = {k: v for k, v in self._env_defaults.items() if k in self.env and k not in saved["env"]}
        saved["env"] = {**added_later, **saved["env"]}
        if saved["env"] != self.env:
            raise ValueError(
                f"--resume with a different env config than the recording's: recorded {saved['env']}, "
                f"requested {self.env}. Pass the same --env.* flags, or record into a new dataset."
            )
        recorded_noise = saved.get("action_noise", {"std_m": 0.0, "tau_s": 0.5})
        if recorded_noise["std_m"] != self.action_noise["std_m"] or (
            self.action_noise["std_m"] > 0
            and (
                recorded_noise["tau_s"] != self.action_noise["tau_s"]
                or recorded_noise.get("reach_s") != self.action_noise.get("reach_s")
            )
        ):
            raise ValueError(
                f"--resume with other execution noise than the recording's: recorded {recorded_noise}, requested "
                f"{self.action_noise}. Pass the same --action_noise_m/--action_noise_tau_s/--action_noise_reach_s, or "
                "record a new dataset."
            )
        if saved.get("labelling") != self.labelling:
            raise ValueError(
                f"--resume with other labelling than the recording's: recorded {saved.get('labelling')}, requested "
                f"{self.labelling} (None: the driver's own actions). Pass the same --label_with_expert/"
                "--expert_execute_prob/--expert_hold_after_s, or record a new dataset."
            )
        self.next_attempt, self.kept = saved["next_attempt"], saved["kept"]
        self.checkpoint = saved.get("checkpoint")

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        saved = {
            "env": self.env,
            "action_noise": self.action_noise,
            "labelling": self.labelling,
            "next_attempt": self.next_attempt,
            "kept": self.kept,
            "checkpoint": self.checkpoint,
        }
        tmp.write_text(json.dumps(saved, indent=2))
        tmp.replace(self.path)  # atomic: a crash never leaves a half-written state file

    def commit(self, dataset: LeRobotDataset) -> None:
        """Record a checkpoint of ``dataset``, which must be finalized and hold ``kept`` episodes."""
        self.checkpoint = take_checkpoint(Path(dataset.root))
        self.save()


def open_dataset(cfg: SimRecordConfig) -> tuple[LeRobotDataset, RecordingState]:
    root = Path(cfg.dataset.root) if cfg.dataset.root else None
    if cfg.resume:
        if root is None:
            raise ValueError("--resume=true needs --dataset.root (the folder of the recording to continue)")
        state = RecordingState(root, cfg)
        state.load()
        if state.checkpoint is not None and state.kept == 0:
            # Killed before its first checkpoint: nothing durable to keep; start the recording again.
            logging.warning("%s has no finished checkpoint yet: recording it again from the start", root)
            shutil.rmtree(root)
            return create_dataset(cfg, root)
        if state.checkpoint is not None:
            removed = roll_back(root, state.checkpoint)
            if removed:
                logging.warning(
                    "%s: removed %d files written after the last checkpoint (%d episodes kept, attempt %d); "
                    "those episodes are recorded again",
                    root,
                    len(removed),
                    state.kept,
                    state.next_attempt,
                )
        elif not (root / "meta" / "episodes").exists():
            raise RuntimeError(
                f"{root} was stopped before LeRobot wrote its episode metadata (recorded before checkpoints "
                "existed, and killed rather than stopped), so it cannot be resumed; delete it and record again."
            )
        dataset = LeRobotDataset.resume(cfg.dataset.repo_id, root=root)
        if dataset.meta.total_episodes != state.kept:
            raise RuntimeError(
                f"{dataset.root}: the dataset holds {dataset.meta.total_episodes} episodes but the recording "
                f"state says {state.kept}; refusing to resume into an inconsistent dataset."
            )
        return dataset, state
    if root is not None and root.exists():
        raise FileExistsError(
            f"{root} already exists: pass --resume=true to continue it, or choose a new --dataset.root"
        )
    return create_dataset(cfg, root)


def create_dataset(cfg: SimRecordConfig, root: Path | None) -> tuple[LeRobotDataset, RecordingState]:
    dataset = LeRobotDataset.create(
        cfg.dataset.repo_id,
        fps=cfg.env.fps,
        features=dataset_features(cfg.env, video=cfg.dataset.video),
        root=root,
        robot_type="franka_panda_sim",
        use_videos=cfg.dataset.video,
    )
    state = RecordingState(dataset.root, cfg)
    state.commit(dataset)  # the empty dataset: a recording killed before its first checkpoint starts over
    return dataset, state


@contextmanager
def stop_signals_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP (``kill``, a closed terminal) stop the recording like Ctrl-C: finalized, resumable."""

    def interrupt(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"stopped by {signal.Signals(signum).name}")

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def record_episode(
    driver: EpisodeDriver,
    dataset: LeRobotDataset,
    seed: int,
    with_flow: bool,
    noise: NoiseSettings | None = None,
) -> bool:
    """Run one episode, buffer its frames into ``dataset``; returns whether it succeeded.

    With ``noise.std_m > 0`` the env executes the action plus an Ornstein-Uhlenbeck offset on x, y, z
    (faded by the driver near the grasp: :mod:`lerobot_ahead.scripts.execution_noise`); the recorded label
    is the clean action.
    """
    observation, info = driver.reset(seed)
    env = driver.env
    offsets = ExecutionNoise(noise or NoiseSettings(), env.control_dt, seed)  # reproducible, resumable
    speed = np.array([info["speed_cm_s"]], np.float32)
    done, success = False, False
    while not done:
        state = env.privileged_state()
        frame = {
            f"{OBS_IMAGES}.{CAMERA_KEY}": observation["pixels"][CAMERA_KEY],
            OBS_STATE: observation["agent_pos"],
            "privileged.object_position": state.object_position.astype(np.float32),
            "privileged.object_velocity": state.object_velocity.astype(np.float32),
            "privileged.speed_cm_s": speed,
        }
        if with_flow:
            frame["privileged.patch_flow"] = env.ground_truth_patch_flow().reshape(-1).astype(np.float32)
        action = driver.act(observation)
        executed = offsets.perturb(driver.executed(action), driver.execution_noise_scale)
        observation, _, terminated, truncated, info = driver.step(executed)
        success = bool(info["is_success"])
        done = terminated or truncated
        frame[ACTION] = action.astype(np.float32)
        frame["next.success"] = np.array([success])
        frame["next.done"] = np.array([done])
        dataset.add_frame({**frame, "task": env.task_description})
    return success


def record(cfg: SimRecordConfig) -> Path:
    with stop_signals_interrupt():
        return _record(cfg)


def _record(cfg: SimRecordConfig) -> Path:
    dataset, state = open_dataset(cfg)
    hold = None if cfg.expert_hold_after_s is None else tuple(cfg.expert_hold_after_s)
    driver = make_driver(cfg.env, cfg.policy, cfg.label_with_expert, cfg.expert_execute_prob, hold)
    max_attempts = cfg.max_attempts or 3 * cfg.episodes
    progress = tqdm(total=cfg.episodes, initial=state.kept, desc=f"recording {cfg.env.type}", unit="episode")
    since_checkpoint = 0
    try:
        while state.kept < cfg.episodes and state.next_attempt < max_attempts:
            success = record_episode(
                driver,
                dataset,
                cfg.seed + state.next_attempt,
                cfg.env.ground_truth_flow,
                cfg.noise,
            )
            state.next_attempt += 1
            if success or cfg.keep_failed:
                dataset.save_episode()
                state.kept += 1
                since_checkpoint += 1
                progress.update(1)
            else:
                dataset.clear_episode_buffer()
            progress.set_postfix(attempts=state.next_attempt, kept=state.kept)
            if since_checkpoint >= cfg.checkpoint_every and state.kept < cfg.episodes:
                dataset.finalize()
                state.commit(dataset)
                dataset = LeRobotDataset.resume(cfg.dataset.repo_id, root=dataset.root)
                since_checkpoint = 0
    finally:
        progress.close()
        driver.close()
        dataset.finalize()
        if dataset.meta.total_episodes == state.kept:  # not when stopped inside save_episode
            state.commit(dataset)
    if state.kept < cfg.episodes:
        logging.warning(
            "Stopped after %d attempts with %d of %d episodes kept (raise --max_attempts or use --keep_failed)",
            state.next_attempt,
            state.kept,
            cfg.episodes,
        )
    card = dataset_card(cfg, state)
    (Path(dataset.root) / "README.md").write_text(card)
    logging.info("Wrote %d episodes to %s", state.kept, dataset.root)
    if cfg.dataset.push_to_hub:
        dataset.push_to_hub(tags=["lerobot_ahead", "dynamic-manipulation", "mujoco"], dataset_description=card)
    return Path(dataset.root)


def dataset_card(cfg: SimRecordConfig, state: RecordingState) -> str:
    """The dataset card body from the repository's ``datasets_cards/sim_expert.md``."""
    import lerobot_ahead

    template = CARD_TEMPLATE.read_text()
    driver = "the privileged scripted expert" if cfg.policy is None else f"the policy at {cfg.policy.pretrained_path}"
    return template.format(
        env_type=cfg.env.type,
        driver=driver,
        version=lerobot_ahead.__version__,
        task=cfg.env.scene_spec_for_type().task_description,
        env_config=json.dumps(state.env, sort_keys=True),
        command="lerobot-ahead-sim-record " + " ".join(sys.argv[1:]),
        kept=state.kept,
        attempts=state.next_attempt,
        kept_policy="failed episodes kept" if cfg.keep_failed else "only successful episodes kept",
    )


@parser.wrap()
def record_main(cfg: SimRecordConfig) -> Path:
    return record(cfg)


def main() -> None:
    init_logging()
    register_third_party_plugins()
    record_main()


if __name__ == "__main__":
    main()
