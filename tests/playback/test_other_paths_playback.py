"""A participant's decoder in the loop on another dataset of the same participant (issue 20, item 3)."""

import json

import pytest

from hhi_ml.config import compose, to_primitive
from hhi_ml.errors import HhiError

HOOK = {"hook": [["line", 2.0], ["arc", 1.5, 120], ["line", 2.0]]}  # a turn beyond 90°, never trained on


def _cohort(directory, seed: int, paths=None):
    """One participant, one block of ``paths`` (one trial each; the study's four if None), written and
    labelled at ``directory``."""
    from cohorts import write_labelled
    from hhi_ml.sim.cohort import simulate_cohort

    manifest, frames = simulate_cohort(participants=1, blocks=1, seed=seed, **({"paths": paths} if paths else {}))
    return write_labelled(directory, manifest, frames)


@pytest.fixture(scope="module")
def decoder(labelled_dataset):
    """A ridge decoder of P01 (seed 7, the study's paths), prepared as ``hhi-ml train`` prepares it
    (its provenance: participant, dataset, split, truth), fitted without a tracking run."""
    from hhi_ml.training import prepare_job

    job = prepare_job(compose("train", [f"dataset.dir={labelled_dataset}", "data.participant=P01", "model=ridge",
                                        "data.window=false", "trainer.threads=1"]))
    return job.decoder.fit(job.dm.train, job.dm.val)


@pytest.fixture(scope="module")
def hook(tmp_path_factory):
    """P01 of seed 7, as the decoder's, walking the hook."""
    return _cohort(tmp_path_factory.mktemp("hook") / "ds", 7, HOOK)


def play(decoder, dataset, trials="test", references=("human",), mode="closed_loop"):
    """``hhi-ml playback``'s science (playback.json's content) on P01 of ``dataset``."""
    from hhi_ml.dataset.io import read_manifest, read_participant
    from hhi_ml.playback.participant import play_participant, setup_from

    manifest = read_manifest(dataset)
    cfg = to_primitive(compose("playback", ["model_uri=x", "data.participant=P01"]))
    frame = read_participant(dataset, "P01", labelled=manifest.labelled, manifest=manifest)
    result, _ = play_participant(decoder, dataset_dir=dataset, manifest=manifest, frame=frame, participant="P01",
                                 mode=mode, trials=trials, setup=setup_from(cfg, manifest.sample_rate_hz,
                                                                            manifest.provenance),
                                 references=references, admittance=cfg["admittance"], n_figures=0,
                                 summary_figure=False)
    return result


def test_a_decoder_follows_its_participant_on_paths_it_never_walked(decoder, hook):
    result = play(decoder, hook)
    # every trial of another dataset is unseen: trials=test plays them all (here the one hook trial)
    assert result["unseen_dataset"] is True and result["trials_played"] == ["1-1"]
    (row,) = result["trials"]
    assert row["path"] == "hook" and isinstance(row["completed"], bool) and row["progress"] > 0
    human = result["summary"]["references"]["human"]
    # the simulated human walks the hook behind the leader (the leader's path rebuilt from dataset.json)
    assert human["completed_fraction"] == 1.0 and human["progress"] == 1.0
    # lateral deviation is measured from the hook itself: the human stays within centimetres of it
    assert human["lateral_mean_m"] < 0.15


def test_the_admittance_on_another_dataset_is_fitted_on_the_decoders_trials(decoder, hook):
    result = play(decoder, hook, references=("admittance",))
    assert result["admittance"] is not None
    assert "completed_fraction" in result["summary"]["references"]["admittance"]


def test_another_person_under_the_same_id_is_refused(decoder, tmp_path):
    other = _cohort(tmp_path / "seed8", 8)  # P01 of seed 8 (the study's paths): other parameters
    with pytest.raises(HhiError, match="P01 here is not the participant the decoder was trained on"):
        play(decoder, other, trials=1)


def test_the_same_walks_keep_the_decoders_own_split(decoder, labelled_dataset, tmp_path):
    import shutil

    copy = shutil.copytree(labelled_dataset, tmp_path / "copy")  # the same dataset elsewhere: the same walks
    result = play(decoder, copy, mode="open_loop")
    own = play(decoder, labelled_dataset, mode="open_loop")
    assert result["unseen_dataset"] is False
    assert result["trials_played"] == own["trials_played"] and len(own["trials_played"]) < 4
