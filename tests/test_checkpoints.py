"""agents.checkpoints: training checkpoints have SB3's names and load with SB3; a save that fails
while writing leaves no file under a checkpoint's name.

The runs are a few dozen steps of the abstract double integrator: plumbing, not learning.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common import save_util  # noqa: E402
from stable_baselines3.common.callbacks import CheckpointCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

from agents.checkpoints import AtomicCheckpointCallback  # noqa: E402
from agents.export import load_sb3  # noqa: E402
from agents.train import train  # noqa: E402
from qtoc_envs.sb3 import make_sb3_vec_env  # noqa: E402

DI = "qtoc/DoubleIntegrator-v0"
KW = {"actuation": "continuous"}


def _venv(n_envs: int = 2) -> VecNormalize:
    return VecNormalize(VecMonitor(make_sb3_vec_env(DI, n_envs=n_envs, **KW)))


def _sac(venv) -> SAC:
    return SAC("MlpPolicy", venv, learning_starts=8, batch_size=8, buffer_size=200, train_freq=4, seed=0,
               policy_kwargs={"net_arch": [8]}, device="cpu")


def _names(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


def test_a_training_runs_checkpoints_load_with_sb3(tmp_path):
    """agents.train's checkpoints: every checkpoint_freq timesteps over n_envs = 2, the model and
    its VecNormalize statistics, nothing else in the folder."""
    out = train(DI, "ppo", timesteps=256, n_envs=2, env_kwargs=KW, out=tmp_path / "run", eval_freq=0,
                checkpoint_freq=128, progress_bar=False, tensorboard=False,
                hp={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"})
    ckpt = out / "checkpoints"
    assert _names(ckpt) == ["model_128_steps.zip", "model_256_steps.zip",
                            "model_vecnormalize_128_steps.pkl", "model_vecnormalize_256_steps.pkl"]
    venv = VecMonitor(make_sb3_vec_env(DI, n_envs=1, **KW))
    for n in (128, 256):
        model = PPO.load(ckpt / f"model_{n}_steps.zip", device="cpu")
        assert model.num_timesteps == n
        vn = VecNormalize.load(str(ckpt / f"model_vecnormalize_{n}_steps.pkl"), venv)
        assert vn.obs_rms.mean.shape == model.observation_space.shape
    venv.close()


def test_the_same_files_as_sb3s_callback_and_each_loads(tmp_path):
    """Beside SB3's own CheckpointCallback in one run (SAC, replay buffer and statistics saved):
    the same file names at the same steps, the same pickles, and each file loads."""
    venv = _venv()
    model = _sac(venv)
    ours = AtomicCheckpointCallback(10, str(tmp_path / "ours"), name_prefix="m", save_replay_buffer=True,
                                    save_vecnormalize=True)
    sb3s = CheckpointCallback(10, str(tmp_path / "sb3"), name_prefix="m", save_replay_buffer=True,
                              save_vecnormalize=True)
    model.learn(total_timesteps=40, callback=[ours, sb3s])
    names = _names(tmp_path / "ours")
    assert names == _names(tmp_path / "sb3") and len(names) == 6       # at 20 and 40 timesteps
    for name in names:
        if name.endswith(".pkl"):
            assert (tmp_path / "ours" / name).read_bytes() == (tmp_path / "sb3" / name).read_bytes(), name
    for n in (20, 40):
        loaded = SAC.load(tmp_path / "ours" / f"m_{n}_steps.zip", device="cpu")
        assert loaded.num_timesteps == n
        loaded.load_replay_buffer(tmp_path / "ours" / f"m_replay_buffer_{n}_steps.pkl")
        assert loaded.replay_buffer.size() == n // 2 - 1      # the callback runs before a step is stored
        vn = VecNormalize.load(str(tmp_path / "ours" / f"m_vecnormalize_{n}_steps.pkl"), venv)
        assert vn.obs_rms.count > 1
    venv.close()


def _fail_midway(monkeypatch, model, at: int) -> None:
    """torch.save in SB3's zip writer writes part of its bytes, then raises (a full disk), in the
    saves of ``model`` from ``at`` timesteps on."""
    real = save_util.th.save

    def save(obj, f, *args, **kwargs):
        if model.num_timesteps < at:
            return real(obj, f, *args, **kwargs)
        f.write(b"\0" * 100)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(save_util.th, "save", save)


@pytest.mark.parametrize("cls", [AtomicCheckpointCallback, CheckpointCallback])
def test_a_save_that_fails_while_writing_leaves_no_file_under_its_name(tmp_path, monkeypatch, cls):
    """The first checkpoint is written whole; the second model write fails halfway: ours leaves
    no model_40_steps.zip and no temporary file, the first checkpoint as it was, and the error
    goes up through learn. SB3's own callback leaves the half-written file under the name (what
    this callback is for)."""
    venv = _venv()
    model = _sac(venv)
    folder = tmp_path / "ckpt"
    cb = cls(10, str(folder), name_prefix="m", save_replay_buffer=True, save_vecnormalize=True)
    _fail_midway(monkeypatch, model, 40)
    with pytest.raises(OSError, match="No space left"):
        model.learn(total_timesteps=40, callback=cb)
    venv.close()
    monkeypatch.undo()
    first = SAC.load(folder / "m_20_steps.zip", device="cpu")
    assert first.num_timesteps == 20
    if cls is CheckpointCallback:
        assert (folder / "m_40_steps.zip").is_file()
        with pytest.raises(ValueError, match=r"m_40_steps.zip"):        # the reader names the damaged file
            load_sb3(folder / "m_40_steps.zip", "sac")
        return
    # the replay buffer and statistics of step 40 are written before its model, each whole
    assert _names(folder) == ["m_20_steps.zip", "m_replay_buffer_20_steps.pkl", "m_replay_buffer_40_steps.pkl",
                              "m_vecnormalize_20_steps.pkl", "m_vecnormalize_40_steps.pkl"]


def test_an_interrupted_statistics_write_leaves_neither_it_nor_its_model(tmp_path, monkeypatch):
    """The statistics are written before the model: a KeyboardInterrupt while pickling them leaves
    the step's checkpoint absent, not a model without its statistics."""
    import agents.run_folder as rf

    venv = _venv()
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, policy_kwargs={"net_arch": [8]},
                device="cpu")

    def dump(obj, f, *args, **kwargs):
        f.write(b"\x80\x04partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(rf.pickle, "dump", dump)
    with pytest.raises(KeyboardInterrupt):
        model.learn(total_timesteps=16, callback=AtomicCheckpointCallback(4, str(tmp_path), save_vecnormalize=True))
    venv.close()
    assert _names(tmp_path) == []
