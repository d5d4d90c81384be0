"""The pretraining and fine-tuning sources of the paper's data table (Appendix A, "Training Protocol",
Table "pretraining-data") with what the converters, cards and weighting need to know about each.

- ``egocentric``: Phase 1 subtracts the dominant homography before pooling the flow for these
  (EPIC-Kitchens, Something-Something V2), i.e. ``lerobot-ahead-enrich-motion --ego_motion=true``;
- ``source_factor``: Phase 2's source-type sampling factor (1 egocentric, 3 fixed-camera);
- ``curriculum_stage``: the first curriculum stage that uses the source (Stage 1: SSv2 and Bridge V2;
  Stage 2 adds EPIC-Kitchens and DROID; Stage 3 mixes all);
- ``hub_repos``: LeRobot-format copies on the Hugging Face Hub, each marked ``known`` (its name and
  feature keys were seen in LeRobot's own code or in several public projects) or ``guess`` (to check
  before use); see ``docs/corpora.md``;
- ``camera_candidates``: the fixed third-person camera's feature key in those copies, first match wins.

Licenses are Hub license identifiers; where the source's terms are custom the card says so.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HubRepo:
    """A LeRobot-format copy of a source on the Hub: ``status`` is ``known`` or ``guess``."""

    repo_id: str
    status: str
    note: str


@dataclass(frozen=True)
class SourceInfo:
    """One row of the paper's data table, plus provenance (see the module docstring)."""

    name: str
    title: str
    content: str
    paper_sequences: str
    usage: str
    egocentric: bool
    curriculum_stage: int
    license: str
    license_note: str
    homepage: str
    citation: str
    card: str
    hub_repos: tuple[HubRepo, ...] = ()
    camera_candidates: tuple[str, ...] = ()

    @property
    def source_factor(self) -> int:
        return 1 if self.egocentric else 3

    def enrich_motion_flags(self) -> str:
        """The flags ``lerobot-ahead-enrich-motion`` needs for this source (Phase 1)."""
        return f"--ego_motion={'true' if self.egocentric else 'false'}"


_SSV2_BIB = """@inproceedings{Goyal2017SSv2,
  title     = {The "Something Something" Video Database for Learning and Evaluating Visual Common Sense},
  author    = {Goyal, Raghav and Kahou, Samira Ebrahimi and Michalski, Vincent and others},
  booktitle = {IEEE International Conference on Computer Vision (ICCV)},
  year      = {2017}
}"""
_EPIC_BIB = """@article{Damen2022EPIC,
  title   = {Rescaling Egocentric Vision: Collection, Pipeline and Challenges for EPIC-KITCHENS-100},
  author  = {Damen, Dima and Doughty, Hazel and Farinella, Giovanni Maria and others},
  journal = {International Journal of Computer Vision (IJCV)},
  volume  = {130},
  pages   = {33--55},
  year    = {2022}
}"""
_DROID_BIB = """@inproceedings{DROID2024,
  title     = {DROID: A Large-Scale In-The-Wild Robot Manipulation Dataset},
  author    = {Khazatsky, Alexander and Pertsch, Karl and Nair, Suraj and others},
  booktitle = {Robotics: Science and Systems (RSS)},
  year      = {2024}
}"""
_BRIDGE_BIB = """@inproceedings{Walke2023BridgeV2,
  title     = {BridgeData V2: A Dataset for Robot Learning at Scale},
  author    = {Walke, Homer and Black, Kevin and Lee, Abraham and others},
  booktitle = {Conference on Robot Learning (CoRL)},
  year      = {2023}
}"""
_CALVIN_BIB = """@article{Mees2022CALVIN,
  title   = {CALVIN: A Benchmark for Language-Conditioned Policy Learning for Long-Horizon Robot Manipulation Tasks},
  author  = {Mees, Oier and Hermann, Lukas and Rosete-Beas, Erick and Burgard, Wolfram},
  journal = {IEEE Robotics and Automation Letters (RA-L)},
  volume  = {7},
  number  = {3},
  pages   = {7327--7334},
  year    = {2022}
}"""
_OXE_BIB = """@inproceedings{OpenXEmbodiment2024,
  title     = {Open X-Embodiment: Robotic Learning Datasets and RT-X Models},
  author    = {{Open X-Embodiment Collaboration}},
  booktitle = {IEEE International Conference on Robotics and Automation (ICRA)},
  year      = {2024}
}"""
_AHEAD_NOTE = "The AHEAD paper (see the lerobot_ahead repository's paper/ahead-paper.tex)."

_OXE_XARM_REPOS = tuple(
    HubRepo(f"lerobot/{name}", "known", note)
    for name, note in (
        ("utokyo_xarm_pick_and_place", "xArm 7, cameras image, image2, hand_image"),
        ("utokyo_xarm_bimanual", "two xArm 7"),
        ("ucsd_kitchen_dataset", "xArm 7, 2 Hz"),
        ("ucsd_pick_and_place_dataset", "xArm"),
        ("nyu_rot_dataset", "xArm"),
        ("berkeley_mvp", "xArm 7, wrist camera only: has no fixed camera, skipped by the camera choice"),
    )
)

SOURCES: dict[str, SourceInfo] = {
    info.name: info
    for info in (
        SourceInfo(
            name="epic_kitchens",
            title="EPIC-KITCHENS-100",
            content="First-person kitchen manipulation",
            paper_sequences="≈50K",
            usage="Pretrain",
            egocentric=True,
            curriculum_stage=2,
            license="cc-by-nc-4.0",
            license_note="CC BY-NC 4.0 (non-commercial), as EPIC-KITCHENS-100 itself.",
            homepage="https://epic-kitchens.github.io/",
            citation=_EPIC_BIB,
            card="epic_kitchens.md",
        ),
        SourceInfo(
            name="ssv2",
            title="Something-Something V2",
            content="Hand-object interactions (174 actions)",
            paper_sequences="≈220K",
            usage="Pretrain",
            egocentric=True,
            curriculum_stage=1,
            license="other",
            license_note=(
                "The Something-Something V2 license of Qualcomm Technologies (formerly TwentyBN): free for "
                "academic research, commercial use needs a separate license. Redistribute only where it allows."
            ),
            homepage="https://www.qualcomm.com/developer/software/something-something-v-2-dataset",
            citation=_SSV2_BIB,
            card="ssv2.md",
        ),
        SourceInfo(
            name="droid",
            title="DROID",
            content="Diverse robot manipulation (86 tasks)",
            paper_sequences="≈76K",
            usage="Pretrain",
            egocentric=False,
            curriculum_stage=2,
            license="cc-by-4.0",
            license_note="CC BY 4.0, as DROID itself.",
            homepage="https://droid-dataset.github.io/",
            citation=_DROID_BIB,
            card="droid.md",
            hub_repos=(
                HubRepo("lerobot/droid_1.0.1", "known", "LeRobot's v3 port (examples/port_datasets/port_droid.py)"),
                HubRepo("lerobot/droid_100", "known", "100-episode sample of the same schema"),
                HubRepo("IPEC-COMMUNITY/droid_lerobot", "guess", "community port; other camera keys, v2.x format"),
            ),
            camera_candidates=(
                "observation.images.exterior_1_left",
                "observation.images.exterior_2_left",
                "observation.images.exterior_image_1_left",
            ),
        ),
        SourceInfo(
            name="bridge_v2",
            title="BridgeData V2",
            content="WidowX tabletop manipulation",
            paper_sequences="≈60K",
            usage="Pretrain",
            egocentric=False,
            curriculum_stage=1,
            license="cc-by-4.0",
            license_note="CC BY 4.0, as BridgeData V2 itself.",
            homepage="https://rail-berkeley.github.io/bridgedata/",
            citation=_BRIDGE_BIB,
            card="bridge_v2.md",
            hub_repos=(
                HubRepo(
                    "IPEC-COMMUNITY/bridge_orig_lerobot",
                    "known",
                    "community port of bridge_orig (53,192 episodes), LeRobot v2.x format: convert to v3.0 first",
                ),
                HubRepo("lerobot/bridge", "guess", "no official LeRobot port of Bridge V2 was found"),
            ),
            camera_candidates=("observation.images.image_0", "observation.images.image"),
        ),
        SourceInfo(
            name="calvin",
            title="CALVIN",
            content="Simulated Franka manipulation",
            paper_sequences="≈100K",
            usage="Pretrain",
            egocentric=False,
            curriculum_stage=3,
            license="mit",
            license_note="MIT, the license of the CALVIN repository the data is distributed from.",
            homepage="http://calvin.cs.uni-freiburg.de/",
            citation=_CALVIN_BIB,
            card="calvin.md",
            hub_repos=(
                HubRepo("<user>/calvin_lerobot", "guess", "only community ports exist, keys vary: pass --camera"),
            ),
            camera_candidates=(
                "observation.images.rgb_static",
                "observation.images.static",
                "observation.images.image",
                "observation.images.top",
            ),
        ),
        SourceInfo(
            name="oxe_xarm",
            title="Open X-Embodiment, xArm subset",
            content="xArm 5/6/7 from OXE",
            paper_sequences="≈150K",
            usage="Pretrain",
            egocentric=False,
            curriculum_stage=3,
            license="cc-by-4.0",
            license_note=(
                "Open X-Embodiment is released under CC BY 4.0; some of its datasets state their own terms: "
                "check the page of the sub-dataset you convert."
            ),
            homepage="https://robotics-transformer-x.github.io/",
            citation=_OXE_BIB,
            card="oxe_xarm.md",
            hub_repos=_OXE_XARM_REPOS,
            camera_candidates=("observation.images.image", "observation.images.image_0", "observation.images.front"),
        ),
        SourceInfo(
            name="xarm7_lab",
            title="xArm 7 (in-lab)",
            content="Physical deployment",
            paper_sequences="≈200",
            usage="Real fine-tuning",
            egocentric=False,
            curriculum_stage=0,
            license="apache-2.0",
            license_note="Apache-2.0, as this repository, unless the recording's owner decides otherwise.",
            homepage="",
            citation=_AHEAD_NOTE,
            card="xarm7_lab.md",
        ),
    )
}

CONVERTIBLE = ("ssv2", "epic_kitchens", "droid", "bridge_v2", "calvin", "oxe_xarm")
HUB_SOURCES = ("droid", "bridge_v2", "calvin", "oxe_xarm")


def source_info(name: str) -> SourceInfo:
    """The catalog entry of ``name``; the error lists the valid names."""
    if name not in SOURCES:
        raise ValueError(f"unknown source {name!r}; valid sources: {', '.join(SOURCES)}")
    return SOURCES[name]
