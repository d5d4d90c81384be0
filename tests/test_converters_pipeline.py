"""The conversion pipeline (paper Appendix A: the one-time corpus preparation before Phase 1): episode
selection, resumable staging shards, atomic publication, the CLI, and the in-lab xArm 7 check."""

import json
import sys

import pytest
from fixtures_corpora import SSV2_CLIPS, episode_rows, make_ssv2, make_xarm7_lab, read_back

from lerobot_ahead.datasets.converters import (
    EpisodeReadError,
    EpisodeSpec,
    OutputExistsError,
    OutputSettings,
    SourceSettings,
    StagingMismatchError,
    convert_corpus,
    validate_xarm7_lab,
)
from lerobot_ahead.datasets.converters.cli import ConvertCorpusConfig, main, run
from lerobot_ahead.datasets.converters.pipeline import select_episodes
from lerobot_ahead.datasets.converters.ssv2 import SSv2Converter


class CountingSSv2(SSv2Converter):
    """SSv2 converter that counts the clips it reads and can fail on one of them (an interruption)."""

    def __init__(self, settings, fail_on: str | None = None):
        super().__init__(settings)
        self.fail_on, self.read = fail_on, []

    def iter_frames(self, episode):
        self.read.append(episode.episode_id)
        if episode.episode_id == self.fail_on:
            raise EpisodeReadError(f"simulated failure reading clip {episode.episode_id}")
        yield from super().iter_frames(episode)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_ssv2(tmp_path_factory.mktemp("ssv2") / "ssv2")


def settings(corpus, **kwargs):
    return SourceSettings(input=str(corpus), split="train,validation", **kwargs)


def test_interrupted_run_resumes_from_finished_shards(corpus, tmp_path):
    out = OutputSettings(repo_id="local/ssv2", root=str(tmp_path / "ssv2"), episodes_per_shard=1)
    failing = CountingSSv2(settings(corpus), fail_on="3694")
    with pytest.raises(EpisodeReadError, match="3694"):
        convert_corpus(failing, out, "first run")
    assert not (tmp_path / "ssv2").exists()  # never a half-written output
    assert sorted(p.name for p in (tmp_path / "ssv2.staging" / "shards").iterdir())[:2] == [
        "shard-00000",
        "shard-00001",
    ]
    resumed = CountingSSv2(settings(corpus))
    root = convert_corpus(resumed, out, "second run")
    assert resumed.read == ["3694"]  # the two finished shards were not rewritten
    dataset = read_back(root)
    assert [episode_rows(dataset, e)[0]["source.episode_id"] for e in range(3)] == [c[0] for c in SSV2_CLIPS]
    assert not (tmp_path / "ssv2.staging").exists()


def test_resume_with_other_settings_is_refused_and_on_error_may_change(corpus, tmp_path):
    out = OutputSettings(repo_id="local/ssv2", root=str(tmp_path / "ssv2"), episodes_per_shard=1)
    with pytest.raises(EpisodeReadError):
        convert_corpus(CountingSSv2(settings(corpus), fail_on="42326"), out, "first")
    with pytest.raises(StagingMismatchError, match="image_size"):
        convert_corpus(CountingSSv2(settings(corpus, image_size=112)), out, "other size")
    out.on_error = "skip"
    root = convert_corpus(CountingSSv2(settings(corpus), fail_on="42326"), out, "skip it")
    assert json.loads((root / "meta" / "ahead_source.json").read_text())["skipped"][0]["episode_id"] == "42326"


def test_existing_output_is_refused(corpus, tmp_path):
    (tmp_path / "ssv2").mkdir()
    with pytest.raises(OutputExistsError, match="--output_root"):
        convert_corpus(SSv2Converter(settings(corpus)), OutputSettings(repo_id="a/b", root=str(tmp_path / "ssv2")), "")


def test_selection_is_first_or_a_seeded_uniform_sample_in_source_order():
    episodes = [EpisodeSpec(str(i), "t") for i in range(100)]
    assert [e.episode_id for e in select_episodes(episodes, 3, None)] == ["0", "1", "2"]
    sample = [int(e.episode_id) for e in select_episodes(episodes, 10, seed=7)]
    assert sample == sorted(sample) and sample == [int(e.episode_id) for e in select_episodes(episodes, 10, seed=7)]
    assert sample != list(range(10)) and len(select_episodes(episodes, None, 7)) == 100


def test_short_episodes_are_skipped_with_the_reason(corpus, tmp_path):
    out = OutputSettings(repo_id="local/ssv2", root=str(tmp_path / "ssv2"))
    root = convert_corpus(SSv2Converter(settings(corpus, min_frames=20)), out, "")
    skipped = json.loads((root / "meta" / "ahead_source.json").read_text())["skipped"]
    assert [s["episode_id"] for s in skipped] == ["42326"] and "--min_frames=20" in skipped[0]["reason"]


def test_cli_converts_and_prints_the_enrichment_command(corpus, tmp_path, monkeypatch, capsys):
    argv = ["lerobot-ahead-convert-corpus", "--source=ssv2", f"--input={corpus}", "--output_repo_id=me/ssv2",
            f"--output_root={tmp_path / 'cli'}", "--max_episodes=1", "--fps=6"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    main()
    assert capsys.readouterr().out.strip().endswith("--ego_motion=true")
    card = (tmp_path / "cli" / "README.md").read_text()
    assert "lerobot-ahead-convert-corpus --source=ssv2" in card and "--max_episodes=1" in card


def test_cli_errors_exit_with_the_message(tmp_path, monkeypatch, capfd):
    monkeypatch.setattr(sys, "argv", ["x", "--source=ssv2", f"--input={tmp_path}", f"--output_root={tmp_path / 'o'}"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    printed = "".join(capfd.readouterr())
    assert exit_info.value.code == 1 and "MissingInputError" in printed and "--annotations" in printed
    with pytest.raises(ValueError, match=r"use one of"):
        ConvertCorpusConfig(source="kinetics")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return make_xarm7_lab(tmp_path_factory.mktemp("lab") / "xarm7_lab")


def test_xarm7_lab_recording_passes_and_gets_its_card(lab):
    problems, warnings, info = validate_xarm7_lab(lab)
    assert problems == [] and info["cameras"] == ["observation.images.front"]
    assert any("about 200" in w for w in warnings)  # 2 episodes here
    run(ConvertCorpusConfig(source="xarm7_lab", input=str(lab), output_repo_id="me/xarm7_lab", write_card=True))
    card = (lab / "README.md").read_text()
    assert card.startswith("---\nlicense: apache-2.0") and "`observation.images.front`" in card and "{{" not in card


def test_xarm7_lab_problems_name_the_feature(tmp_path):
    root = make_xarm7_lab(tmp_path / "bad", state_names=[f"q{i}" for i in range(7)], episodes=1)
    problems, _, _ = validate_xarm7_lab(root)
    assert len(problems) == 1 and "observation.state" in problems[0] and "joint_1.pos" in problems[0]


def test_converted_corpus_enriches_with_the_ego_motion_flag_it_records(corpus, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_ahead.datasets.motion_enrichment import (
        EnrichMotionConfig,
        OutputDatasetConfig,
        SourceDatasetConfig,
        enrich_motion,
    )

    out = convert_corpus(
        SSv2Converter(settings(corpus)),
        OutputSettings(repo_id="local/ssv2", root=str(tmp_path / "ssv2"), max_episodes=1),
        "",
    )
    ego = json.loads((out / "meta" / "ahead_source.json").read_text())["ego_motion"]
    cfg = EnrichMotionConfig(
        dataset=SourceDatasetConfig(repo_id="local/ssv2", root=str(out)),
        output=OutputDatasetConfig(root=str(tmp_path / "ssv2_motion")),
        ego_motion=ego,
    )
    enriched = LeRobotDataset("local/ssv2_motion", root=enrich_motion(cfg))
    item = enriched[5]
    assert ego is True and item["observation.motion.front.velocity"].shape == (392,)
    assert item["source.episode_id"] == SSV2_CLIPS[0][0] and item["task"] == SSV2_CLIPS[0][1]
